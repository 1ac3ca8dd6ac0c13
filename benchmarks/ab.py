"""Two builds of the Rust kernels, timed in turns in one process: ``python -m benchmarks.ab``.

A change to a kernel is judged by timing it against the build before it; on a shared machine
the speed of a core drifts by up to 2x over minutes, so two runs a minute apart, or even two
processes side by side, differ by more than most changes do. This script loads both builds'
extension modules (``mapbench/_core.abi3.so`` files) into one process, runs each workload on
build A, then B, then B, then A, ... for ``--rounds`` rounds, and reports per workload each
build's best time and the median and range over the rounds of the round's ratio A/B (the two
timings of a round are taken within seconds of each other, so a drift hits both alike). It
also checks that both builds make the same map: the SHA-256 of the float32 occupancy, and when
they differ, the largest difference in probability and the number of cells that differ.

    # the build before the change, then the change
    git stash && .venv/bin/pip install -e . && cp python/mapbench/_core.abi3.so /tmp/before.so
    git stash pop && .venv/bin/pip install -e . && cp python/mapbench/_core.abi3.so /tmp/after.so
    .venv/bin/python -m benchmarks.ab /tmp/before.so /tmp/after.so --workloads konolige,laser

Give the same file twice for an A/A run, which shows the noise floor of the method on this
machine. Workloads (``--workloads``, comma-separated): the sonar presets' kernels
(``konolige``, ``matthies-elfes``, ``moravec-elfes``, ``log-odds``) on a simulated office run
of the Pioneer ring at 10 Hz (``--duration`` seconds, default 600), each the builders' batch
path (``integrate_steps`` of the whole run, one kernel call); ``laser``, the log-odds
laser kernel on a 2-minute run of a 180-beam laser, as in ``benchmarks.paradigms``; and
``edt`` and ``voronoi``, :func:`mapbench.distance_transform` and
:func:`mapbench.kernels.voronoi_graph` (radius 0, no pruning) on ``python -m benchmarks``' map
tiled to ``--side`` (default 2048; these need the peers of ``pip install -e '.[bench]'``, as
that harness does), compared by their distances and skeletons. Times are the process's CPU
time of the call (``time.process_time``), so run it pinned to one core (``taskset -c 1``);
nothing else of mapbench is swapped, only the kernel's class or module.
"""

from __future__ import annotations

import argparse
import hashlib
import importlib.machinery
import importlib.util
import os
import shutil
import statistics
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

import mapbench.builders.presets as presets
import mapbench.sim
from benchmarks.paradigms import _laser_rig, bench_grid
from mapbench.builders import make
from mapbench.logs import SensorLog

SONAR = ("konolige", "matthies-elfes", "moravec-elfes", "log-odds")
GRIDS = ("edt", "voronoi")
WORKLOADS = (*SONAR, "laser", *GRIDS)


def load_core(path: Path, scratch: Path, tag: str) -> ModuleType:
    """The extension module in ``path`` as a module object of its own, loaded from a copy in
    ``scratch`` (a file loaded once already, by this process or under another name, would be
    the same library: the dynamic loader hands out one copy per file, whose module can be
    initialised only once)."""
    copy = scratch / f"core_{tag}.abi3.so"
    shutil.copyfile(path, copy)
    name = "mapbench._core"  # the name its initialisation function is registered under
    loader = importlib.machinery.ExtensionFileLoader(name, str(copy))
    spec = importlib.util.spec_from_file_location(name, str(copy), loader=loader)
    if spec is None:
        raise SystemExit(f"{path}: not a loadable extension module")
    module = importlib.util.module_from_spec(spec)
    loader.exec_module(module)
    if not hasattr(module, "GridBuilder"):
        raise SystemExit(f"{path}: this build of mapbench._core has no GridBuilder")
    return module


def _digest(p: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(p, "<f4").tobytes()).hexdigest()


def workload(
    name: str, duration_s: float, laser_s: float = 120.0, side: int = 2048
) -> Callable[[ModuleType], tuple[float, np.ndarray]]:
    """``run(core) -> (seconds, result)`` for the workload ``name`` on the module ``core``: a
    map builder's kernel class on a sonar run of ``duration_s`` seconds or a laser run of
    ``laser_s`` (the result its occupancy), or the distance transform or the Voronoi graph of
    the benchmarks' map tiled to ``side`` x ``side`` (the distances; the skeleton)."""
    if name in GRIDS:
        return _grid_workload(name, side)
    log: SensorLog
    if name == "laser":
        log = mapbench.sim.simulate("office", rig=_laser_rig(), duration_s=laser_s, seed=0)
        paradigm = "log-odds"
    else:
        log = mapbench.sim.simulate("office", duration_s=duration_s, rate_hz=10.0, seed=0)
        paradigm = name
    poses = np.asarray(log.true_poses, np.float64)
    ranges = np.asarray(log.ranges_m, np.float64)
    grid = bench_grid(log)

    def run(core: ModuleType) -> tuple[float, np.ndarray]:
        original = presets._kernel_class
        presets._kernel_class = lambda: core.GridBuilder
        try:
            builder = make(paradigm, grid, log.rig)
        finally:
            presets._kernel_class = original
        t = time.process_time()
        builder.integrate_steps(poses, ranges)
        seconds = time.process_time() - t
        return seconds, np.asarray(builder.occupancy(), np.float64)

    return run


def _grid_workload(name: str, side: int) -> Callable[[ModuleType], tuple[float, np.ndarray]]:
    """:func:`workload` for the grid kernels, on ``python -m benchmarks``' map (which needs the
    peers installed: ``pip install -e '.[bench]'``), through :mod:`mapbench.kernels` with its
    module ``_core`` swapped for the call."""
    from benchmarks.__main__ import Inputs, load_source
    from mapbench import kernels

    source, _ = load_source()
    x = Inputs(source, side)
    call: Callable[[], np.ndarray]
    if name == "edt":
        obstacles = x.obstacles
        call = lambda: np.asarray(kernels.distance_transform(obstacles), np.float64)  # noqa: E731
    else:
        free = x.free

        def call() -> np.ndarray:
            graph = kernels.voronoi_graph(free, robot_radius_m=0.0, min_branch_m=0.0)
            return np.asarray(graph.skeleton, np.float64)

    def run(core: ModuleType) -> tuple[float, np.ndarray]:
        original = kernels._core
        kernels._core = core  # type: ignore[attr-defined]
        try:
            t = time.process_time()
            result = call()
            seconds = time.process_time() - t
        finally:
            kernels._core = original  # type: ignore[attr-defined]
        return seconds, result

    return run


def compare(
    run: Callable[[ModuleType], tuple[float, np.ndarray]],
    a: ModuleType,
    b: ModuleType,
    rounds: int,
) -> dict[str, Any]:
    """Times of ``run`` on ``a`` and ``b`` in turns (A B, B A, A B, ...), and the maps'
    agreement."""
    times: dict[str, list[float]] = {"a": [], "b": []}
    maps: dict[str, np.ndarray] = {}
    for k in range(rounds):
        order = (("a", a), ("b", b)) if k % 2 == 0 else (("b", b), ("a", a))
        for key, core in order:
            seconds, occupancy = run(core)
            times[key].append(seconds)
            maps.setdefault(key, occupancy)
    ratios = [ta / tb for ta, tb in zip(times["a"], times["b"], strict=True)]
    diff = np.abs(maps["a"] - maps["b"])
    return {
        "best_a": min(times["a"]),
        "best_b": min(times["b"]),
        "median": statistics.median(ratios),
        "low": min(ratios),
        "high": max(ratios),
        "same": _digest(maps["a"]) == _digest(maps["b"]),
        "max_diff": float(diff.max()),
        "cells": int(np.count_nonzero(diff)),
    }


def report(rows: dict[str, dict[str, Any]], names: tuple[str, str], load: Sequence[float]) -> str:
    lines = [
        f"A = {names[0]}, B = {names[1]}; {os.cpu_count()} cores, this process on "
        f"{len(os.sched_getaffinity(0))}; load average {load[0]:.2f} at the start, "
        f"{os.getloadavg()[0]:.2f} at the end",
        "",
        "| workload | A best [s] | B best [s] | A/B, median of rounds | A/B, range | maps |",
        "|---|---|---|---|---|---|",
    ]
    for name, r in rows.items():
        maps = (
            "identical"
            if r["same"]
            else f"differ: {r['cells']} cells, up to {r['max_diff']:.3g} in probability"
        )
        lines.append(
            f"| {name} | {r['best_a']:.3f} | {r['best_b']:.3f} | {r['median']:.3f} "
            f"| {r['low']:.3f}-{r['high']:.3f} | {maps} |"
        )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.ab", description=__doc__)
    parser.add_argument("a", type=Path, help="build A's mapbench/_core.abi3.so")
    parser.add_argument("b", type=Path, help="build B's mapbench/_core.abi3.so")
    parser.add_argument(
        "--workloads", default="konolige,matthies-elfes,moravec-elfes,laser",
        help=f"comma-separated, of: {', '.join(WORKLOADS)}",
    )  # fmt: skip
    parser.add_argument("--rounds", type=int, default=8, help="rounds of A and B (default 8)")
    parser.add_argument(
        "--duration", type=float, default=600.0, help="the sonar run's seconds (default 600)"
    )
    parser.add_argument(
        "--side", type=int, default=2048, help="the grid workloads' side (default 2048)"
    )
    args = parser.parse_args(argv)
    chosen = [w.strip() for w in args.workloads.split(",") if w.strip()]
    unknown = [w for w in chosen if w not in WORKLOADS]
    if unknown:
        parser.error(f"unknown workload(s) {', '.join(unknown)}; known: {', '.join(WORKLOADS)}")
    if args.rounds < 1:
        parser.error("--rounds must be at least 1")
    for path in (args.a, args.b):
        if not path.is_file():
            parser.error(f"{path}: no such file")
    load = os.getloadavg()
    rows: dict[str, dict[str, Any]] = {}
    with tempfile.TemporaryDirectory(prefix="mapbench-ab-") as tmp:
        a = load_core(args.a, Path(tmp), "a")
        b = load_core(args.b, Path(tmp), "b")
        for name in chosen:
            print(f"- {name} ...", flush=True, file=sys.stderr)
            run = workload(name, args.duration, side=args.side)
            rows[name] = compare(run, a, b, args.rounds)
    print(report(rows, (str(args.a), str(args.b)), load))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
