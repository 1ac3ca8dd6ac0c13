"""The EDT beside its peers in interleaved rounds: ``python -m benchmarks.edt_interleaved``.

``python -m benchmarks --only edt`` times each function's runs one after another, so on a shared
machine a burst of load can fall on one row alone. Here each round times
``mapbench.distance_transform(obstacles)``, ``scipy.ndimage.distance_transform_edt(free)`` and
``cv2.distanceTransform(free, DIST_L2, DIST_MASK_PRECISE)`` (OpenCV's exact transform, one
thread) in turn, the order rotated from round to round, and the best of the rounds is kept, so
that load hits every row alike. The map is the benchmark harness's (``willow-full.yaml`` tiled
to N x N, see ``benchmarks/README.md``). Ours must equal scipy bit for bit; the largest
difference from OpenCV's float32 output is shown. Goals (issue 13, DESIGN section 10): at
least 15x scipy and 2x OpenCV at every side from 1024 to 8192.

Options: ``--sizes 1024,2048,4096,8192`` (the default), ``--rounds N`` (default 5; 3 at sides
of 8192 and more, where scipy takes tens of seconds a call), ``--no-scipy`` (OpenCV only).
"""

from __future__ import annotations

import argparse
import gc
import os
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import cv2
import numpy as np
import scipy
import scipy.ndimage

import mapbench

from .__main__ import EDT_VS_OPENCV_GOAL, EDT_VS_SCIPY_GOAL, _cpu_model, load_source

#: Rounds at sides of 8192 and more, unless --rounds is given.
LARGE_SIDE, LARGE_ROUNDS = 8192, 3


def _rounds(
    calls: dict[str, Callable[[], Any]], rounds: int
) -> tuple[dict[str, float], dict[str, Any]]:
    """The best time of each call over ``rounds`` interleaved rounds, and its first result."""
    best = dict.fromkeys(calls, float("inf"))
    first: dict[str, Any] = {}
    names = list(calls)
    for i in range(rounds):
        for name in names[i % len(names) :] + names[: i % len(names)]:
            gc.collect()
            t0 = time.perf_counter()
            out = calls[name]()
            best[name] = min(best[name], time.perf_counter() - t0)
            first.setdefault(name, out)
            del out
    return best, first


def measure(side: int, rounds: int, with_scipy: bool) -> dict[str, Any]:
    """One side's row: best times [s], ratios and the value checks."""
    source, _ = load_source()
    obstacles = ~source.tiled(side).free
    free = ~obstacles
    free_u8 = free.astype(np.uint8)
    calls: dict[str, Callable[[], Any]] = {
        "ours": lambda: mapbench.distance_transform(obstacles),
        "opencv": lambda: cv2.distanceTransform(free_u8, cv2.DIST_L2, cv2.DIST_MASK_PRECISE),
    }
    if with_scipy:
        calls["scipy"] = lambda: scipy.ndimage.distance_transform_edt(free)
    crop = obstacles[:512, :512]
    mapbench.distance_transform(crop)  # warm-up: first calls load code and fill caches
    cv2.distanceTransform((~crop).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    best, first = _rounds(calls, rounds)
    row: dict[str, Any] = {"side": side, "rounds": rounds, **best}
    row["opencv_diff"] = float(np.abs(first["opencv"] - first["ours"]).max())
    if with_scipy:
        row["identical"] = bool(np.array_equal(first["ours"], first["scipy"]))
    return row


def report(rows: Sequence[dict[str, Any]], load: tuple[float, float]) -> str:
    """The Markdown table and the machine it ran on."""
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    lines = [
        f"- machine: {_cpu_model()}, {os.cpu_count()} cores ({usable} usable); "
        f"1-minute load average {load[0]:.2f} at the start, {load[1]:.2f} at the end",
        f"- numpy {np.__version__}, scipy {scipy.__version__}, opencv {cv2.__version__} "
        f"(cv2.setNumThreads(1)); mapbench single-threaded",
        "- one round: ours, scipy and OpenCV in turn (order rotated per round); best of the rounds",
        "",
        "| side | rounds | ours [s] | scipy [s] | OpenCV precise [s] | scipy/ours | OpenCV/ours "
        "| ours == scipy | max abs diff to OpenCV | goals (15x, 2x) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        ours = r["ours"]
        vs_cv = r["opencv"] / ours
        if "scipy" in r:
            vs_scipy = r["scipy"] / ours
            scipy_cells = [f"{r['scipy']:.4f}", f"{vs_scipy:.1f}x", str(r["identical"])]
            met = vs_scipy >= EDT_VS_SCIPY_GOAL and vs_cv >= EDT_VS_OPENCV_GOAL and r["identical"]
        else:
            scipy_cells = ["not run", "-", "-"]
            met = None
        verdict = {True: "met", False: "not met", None: "-"}[met]
        lines.append(
            f"| {r['side']} | {r['rounds']} | {ours:.4f} | {scipy_cells[0]} | {r['opencv']:.4f} "
            f"| {scipy_cells[1]} | {vs_cv:.1f}x | {scipy_cells[2]} | {r['opencv_diff']:.1e} "
            f"| {verdict} |"
        )
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.edt_interleaved")
    parser.add_argument("--sizes", default="1024,2048,4096,8192")
    parser.add_argument("--rounds", type=int, default=None)
    parser.add_argument("--no-scipy", action="store_true")
    args = parser.parse_args(argv)
    cv2.setNumThreads(1)
    load_start = os.getloadavg()[0]
    rows = []
    for side in (int(s) for s in args.sizes.split(",")):
        rounds = args.rounds or (LARGE_ROUNDS if side >= LARGE_SIDE else 5)
        rows.append(measure(side, rounds, not args.no_scipy))
        print(f"{side}: done", file=sys.stderr)
    print(report(rows, (load_start, os.getloadavg()[0])))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
