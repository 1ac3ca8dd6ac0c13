"""``python -m benchmarks``: mapbench's kernels against their peers, in one run, on one map.

The test map is a real floor plan (``willow-full.yaml`` from the shared data folder, or the
built-in office world when that folder is absent) tiled to N x N cells. Every function is
timed with :func:`time.perf_counter` as the best of ``--repeat`` runs after one warm-up call
on a small crop, single-threaded; memory is measured in a fresh process per size. The output is
Markdown: one table per measurement with the peer, ours, the ratio and DESIGN's goal.
"""

from __future__ import annotations

import argparse
import dataclasses
import gc
import json
import math
import os
import platform
import resource
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property, partial
from pathlib import Path
from typing import Any

import numpy as np

import mapbench
from benchmarks.profiling import WORKLOADS, profile
from mapbench import kernels, metrics, worlds
from mapbench.distort import distort
from mapbench.errors import MapbenchError

try:
    import cv2
    import scipy
    import scipy.ndimage
    import skimage
    from skimage.morphology import medial_axis, skeletonize
except ImportError as exc:
    raise SystemExit(
        f"benchmarks: {exc.name} is missing; install the extras: pip install -e '.[bench]'"
    ) from None

SECTIONS = ("edt", "skeleton", "score", "scaling", "memory")
DEFAULT_SIZES = (1024, 2048, 4096, 8192)
QUICK_SIZES = (512, 1024, 2048)
#: Side of the crop every function is called on once before it is timed [cells].
WARMUP_SIDE = 512
#: Side of the map a memory child scores once before it measures [cells]; small, so that what
#: the allocator keeps of it is negligible.
MEMORY_WARMUP_SIDE = 128
#: Repeats stop once one measurement has taken this long, after at least one run [s].
REPEAT_BUDGET_S = 30.0
#: Without an explicit ``--sizes``, a run whose time, extrapolated from the smaller sizes, is
#: longer than this is skipped [s].
SKIP_ESTIMATE_S = 120.0

MAP_NAME = "willow-full.yaml"
DEFAULT_SHARED_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
FALLBACK_WORLD = "office"
FALLBACK_RESOLUTION_M = 0.05
DISTORTION = ("salt_and_pepper", 0.2)
DISTORTION_SEED = 1

# DESIGN section 10.
EDT_VS_SCIPY_GOAL = 15.0
SKELETON_VS_SKIMAGE_GOAL = 3.0
SKELETON_VS_MEDIAL_AXIS_GOAL = 10.0
EDT_VS_OPENCV_GOAL = 2.0
MAX_BYTES_PER_CELL = 16.0
#: A cold score costs less than this many scipy EDTs of the map.
COLD_SCORE_EDTS = 3.0
#: Cost grows linearly: the log-log slope of time against cells may not exceed this.
MAX_LINEAR_EXPONENT = 1.15
MAP_BYTES_PER_CELL = 4  # float32


@dataclass(frozen=True)
class MapSource:
    """The floor plan that is tiled into every test map."""

    data: np.ndarray
    resolution_m: float
    label: str

    def tiled(self, side: int) -> mapbench.OccupancyGrid:
        """The floor plan tiled with ``np.tile`` and cropped to ``side x side`` cells."""
        rows, cols = self.data.shape
        reps = (-(-side // rows), -(-side // cols))
        data = np.tile(self.data, reps)[:side, :side]
        return mapbench.OccupancyGrid(
            data, mapbench.GridSpec(self.resolution_m, rows=side, cols=side)
        )


def load_source() -> tuple[MapSource, str | None]:
    """The real floor plan, or the built-in office world and a note saying why."""
    maps = Path(os.environ.get("MAPBENCH_SHARED_DATA", DEFAULT_SHARED_DATA)) / "maps"
    path = maps / MAP_NAME
    if path.is_file():
        grid = mapbench.read_map(path)
        note = None
        name = path.name
    else:
        grid = worlds.ideal_map(FALLBACK_WORLD, resolution_m=FALLBACK_RESOLUTION_M)
        note = (
            f"{path} not found (set MAPBENCH_SHARED_DATA); "
            f"using the built-in {FALLBACK_WORLD} world instead"
        )
        name = f"built-in world {FALLBACK_WORLD!r}"
    label = f"{name}, {grid.shape[0]} x {grid.shape[1]} cells at {grid.resolution_m:g} m"
    return MapSource(np.array(grid.data), grid.resolution_m, label), note


class Inputs:
    """The inputs of every function at one size, each built on first use."""

    def __init__(self, source: MapSource, side: int) -> None:
        self.source = source
        self.side = side

    @cached_property
    def grid(self) -> mapbench.OccupancyGrid:
        """The tiled map."""
        return self.source.tiled(self.side)

    @cached_property
    def obstacles(self) -> np.ndarray:
        """Non-free cells (occupied and unknown)."""
        return ~self.grid.free

    @cached_property
    def free(self) -> np.ndarray:
        """Free cells, ``~obstacles``."""
        return self.grid.free

    @cached_property
    def free_u8(self) -> np.ndarray:
        """Free cells as OpenCV wants them: non-zero where free."""
        return self.free.astype(np.uint8)

    @cached_property
    def generated(self) -> mapbench.OccupancyGrid:
        """The map with salt and pepper noise: the generated map that is scored."""
        kind, severity = DISTORTION
        return distort(self.grid, kind, severity, seed=DISTORTION_SEED)

    @cached_property
    def prepared(self) -> metrics.IdealAnalysis:
        """The tiled map's analysis (:func:`mapbench.metrics.prepare`), made untimed."""
        return metrics.prepare(self.grid)


#: Each benchmark: its label and a function that builds its inputs (untimed) and returns the
#: call to time.
BENCHES: dict[str, tuple[str, Callable[[Inputs], Callable[[], Any]]]] = {
    "ours.edt": (
        "mapbench.distance_transform",
        lambda x: partial(mapbench.distance_transform, x.obstacles),
    ),
    "scipy.edt": (
        "scipy.ndimage.distance_transform_edt",
        lambda x: partial(scipy.ndimage.distance_transform_edt, x.free),
    ),
    "opencv.edt": (
        "cv2.distanceTransform (DIST_L2, MASK_PRECISE)",
        lambda x: partial(cv2.distanceTransform, x.free_u8, cv2.DIST_L2, cv2.DIST_MASK_PRECISE),
    ),
    "ours.voronoi": (
        "mapbench.kernels.voronoi_graph",
        lambda x: partial(kernels.voronoi_graph, x.free, robot_radius_m=0.0, min_branch_m=0.0),
    ),
    "skimage.skeleton": (
        "skimage.morphology.skeletonize",
        lambda x: partial(skeletonize, x.free),
    ),
    "skimage.medial_axis": (
        "skimage.morphology.medial_axis",
        lambda x: partial(medial_axis, x.free),
    ),
    "ours.score": (
        "mapbench.metrics.score",
        lambda x: partial(metrics.score, x.grid, x.generated),
    ),
    "ours.score_prepared": (
        "mapbench.metrics.score (prepared ideal)",
        lambda x: partial(metrics.score, x.prepared, x.generated),
    ),
    "ours.prepare": (
        "mapbench.metrics.prepare",
        lambda x: partial(metrics.prepare, x.grid),
    ),
}


@dataclass(frozen=True)
class Timing:
    """The best of ``runs`` runs [s]."""

    best_s: float
    runs: int


@dataclass(frozen=True)
class Skipped:
    """A run left out because it would take about ``estimate_s`` seconds."""

    estimate_s: float

    def __str__(self) -> str:
        return f"skipped (~{self.estimate_s:.0f} s est.)"


def _load_average() -> float:
    return os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan


@dataclass
class Runner:
    """Times the benchmarks: warm-up, best of ``repeat``, and skipping of too long runs."""

    source: MapSource
    repeat: int
    skip_long: bool
    started: float = field(default_factory=time.perf_counter)
    #: The 1-minute load average when the runner was made: other work on the machine.
    load_at_start: float = field(default_factory=_load_average)
    #: ``(cells, seconds)`` of each benchmark so far, in increasing size.
    history: dict[str, list[tuple[int, float]]] = field(default_factory=dict)
    warmed: set[str] = field(default_factory=set)

    @cached_property
    def warmup_inputs(self) -> Inputs:
        """The small crop every function is called on once before it is timed."""
        return Inputs(self.source, WARMUP_SIDE)

    def estimate_s(self, name: str, cells: int) -> float | None:
        """The time of ``name`` on ``cells`` cells: measured, or extrapolated along the power
        law through the last two sizes (no faster than linear); None when nothing is known."""
        points = self.history.get(name, [])
        for c, s in points:
            if c == cells:
                return s
        if not points:
            return None
        c1, s1 = points[-1]
        exponent = 1.0
        if len(points) >= 2:
            c0, s0 = points[-2]
            exponent = max(1.0, math.log(s1 / s0) / math.log(c1 / c0))
        return s1 * (cells / c1) ** exponent

    def too_long(self, name: str, cells: int, what: str | None = None) -> Skipped | None:
        """A :class:`Skipped` when ``name`` on ``cells`` cells (or ``what``, which runs it) is
        left out."""
        estimate = self.estimate_s(name, cells)
        if self.skip_long and estimate is not None and estimate > SKIP_ESTIMATE_S:
            side = math.isqrt(cells)
            self.log(f"{what or name} at {side}: skipped, ~{estimate:.0f} s estimated")
            return Skipped(estimate)
        return None

    def record(self, name: str, cells: int, seconds: float) -> None:
        """Adds a measured time to the history the estimates use."""
        self.history.setdefault(name, []).append((cells, seconds))

    def run(self, name: str, inputs: Inputs) -> tuple[Timing | Skipped, Any]:
        """Times benchmark ``name`` on ``inputs``; returns the timing and the first result."""
        cells = inputs.side**2
        skipped = self.too_long(name, cells)
        if skipped is not None:
            return skipped, None
        make = BENCHES[name][1]
        if name not in self.warmed:
            make(self.warmup_inputs)()
            self.warmed.add(name)
        call = make(inputs)
        times: list[float] = []
        result = None
        spent_from = time.perf_counter()
        for i in range(self.repeat):
            gc.collect()
            t0 = time.perf_counter()
            out = call()
            times.append(time.perf_counter() - t0)
            if i == 0:
                result = out
            del out
            if time.perf_counter() - spent_from > REPEAT_BUDGET_S:
                break
        timing = Timing(min(times), len(times))
        self.record(name, cells, timing.best_s)
        self.log(f"{name} at {inputs.side}: {timing.best_s:.3f} s (best of {timing.runs})")
        return timing, result

    def log(self, message: str) -> None:
        """Progress on stderr, so that stdout holds only the report."""
        print(f"[{time.perf_counter() - self.started:6.0f} s] {message}", file=sys.stderr)


@dataclass(frozen=True)
class MemoryResult:
    """What one scoring child measured [bytes]."""

    live_before: int
    peak_after: int
    maxrss_before: int
    maxrss_after: int
    exact: bool
    score_s: float


def _status_bytes(key: str) -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(key + ":"):
                return int(line.split()[1]) * 1024
    raise KeyError(key)


def _maxrss_bytes() -> int:
    # ru_maxrss is in KiB on Linux, in bytes on macOS.
    maxrss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return maxrss if sys.platform == "darwin" else maxrss * 1024


def _reset_peak() -> bool:
    """Resets this process's peak RSS to its current RSS (Linux); False when unsupported."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
    except OSError:
        return False
    return True


def score_memory(source: MapSource, side: int) -> MemoryResult:
    """Peak resident memory around one ``score`` of a ``side x side`` pair (run in a fresh
    process, so that nothing the parent did counts)."""
    kind, severity = DISTORTION
    # One-time costs (code pages, lazy imports, first allocations) are not per cell.
    small = source.tiled(MEMORY_WARMUP_SIDE)
    metrics.score(small, distort(small, kind, severity, seed=DISTORTION_SEED))
    ideal = source.tiled(side)
    generated = distort(ideal, kind, severity, seed=DISTORTION_SEED)
    del small
    gc.collect()
    maxrss_before = _maxrss_bytes()
    # ru_maxrss cannot go down, and a child's starts at its parent's peak (Linux
    # carries it across exec) and includes the tiling and the distortion; so the exact figure
    # is the peak since a reset (VmHWM) over the live memory just before scoring.
    exact = _reset_peak()
    live_before = _status_bytes("VmRSS") if exact else maxrss_before
    t0 = time.perf_counter()
    metrics.score(ideal, generated)
    score_s = time.perf_counter() - t0
    peak_after = _status_bytes("VmHWM") if exact else _maxrss_bytes()
    return MemoryResult(live_before, peak_after, maxrss_before, _maxrss_bytes(), exact, score_s)


#: What a memory child runs: :func:`memory_child` in this module, imported by name.
MEMORY_CHILD = "from benchmarks.__main__ import memory_child; memory_child()"


def memory_child() -> None:
    """Entry point of a memory child: ``python -c MEMORY_CHILD SIDE`` prints a
    :class:`MemoryResult` as JSON."""
    source, _ = load_source()
    result = score_memory(source, int(sys.argv[1]))
    print(json.dumps(dataclasses.asdict(result)))


def run_memory_child(side: int) -> MemoryResult:
    """:func:`score_memory` at ``side`` in a fresh Python process."""
    out = subprocess.run(
        [sys.executable, "-c", MEMORY_CHILD, str(side)],
        capture_output=True,
        text=True,
        check=False,
    )
    if out.returncode != 0:
        raise RuntimeError(f"the memory child at side {side} failed:\n{out.stderr}")
    return MemoryResult(**json.loads(out.stdout.splitlines()[-1]))


@dataclass
class SideResult:
    """Everything measured at one size."""

    side: int
    timings: dict[str, Timing | Skipped] = field(default_factory=dict)
    edt_identical: bool | None = None
    edt_opencv_max_diff: float | None = None
    skeleton_cells: dict[str, int] = field(default_factory=dict)
    memory: MemoryResult | Skipped | None = None

    @property
    def cells(self) -> int:
        """Cells of the map."""
        return self.side**2


def measure_side(runner: Runner, side: int, sections: Sequence[str]) -> SideResult:
    """Runs every benchmark the sections need at one size."""
    x = Inputs(runner.source, side)
    res = SideResult(side)
    ours = None
    if "edt" in sections or "scaling" in sections:
        res.timings["ours.edt"], ours = runner.run("ours.edt", x)
    if "edt" in sections or "score" in sections:
        res.timings["scipy.edt"], exact = runner.run("scipy.edt", x)
        if ours is not None and exact is not None:
            res.edt_identical = bool(np.array_equal(ours, exact))
        del exact
    if "edt" in sections:
        res.timings["opencv.edt"], precise = runner.run("opencv.edt", x)
        if ours is not None and precise is not None:
            res.edt_opencv_max_diff = float(np.abs(precise - ours).max())
        del precise
    del ours
    if "skeleton" in sections or "scaling" in sections:
        res.timings["ours.voronoi"], graph = runner.run("ours.voronoi", x)
        if graph is not None:
            res.skeleton_cells["ours"] = int(np.count_nonzero(graph.skeleton))
        del graph
        if "skeleton" in sections:
            res.timings["skimage.skeleton"], skel = runner.run("skimage.skeleton", x)
            if skel is not None:
                res.skeleton_cells["skimage"] = int(np.count_nonzero(skel))
            del skel
            res.timings["skimage.medial_axis"], skel = runner.run("skimage.medial_axis", x)
            if skel is not None:
                res.skeleton_cells["medial_axis"] = int(np.count_nonzero(skel))
            del skel
    if "score" in sections or "scaling" in sections:
        res.timings["ours.score"], _ = runner.run("ours.score", x)
    if "score" in sections:
        res.timings["ours.prepare"], _ = runner.run("ours.prepare", x)
        res.timings["ours.score_prepared"], _ = runner.run("ours.score_prepared", x)
    del x
    if "memory" in sections:
        res.memory = runner.too_long("ours.score", res.cells, "memory")
        if res.memory is None:
            mem = run_memory_child(side)
            if "ours.score" not in res.timings:
                runner.record("ours.score", res.cells, mem.score_s)
            per_cell = (mem.peak_after - mem.live_before) / res.cells
            runner.log(f"memory at {side}: {per_cell:.1f} bytes/cell")
            res.memory = mem
    return res


# Report.


def _table(headers: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(headers)]

    def line(cells: Sequence[str]) -> str:
        return "| " + " | ".join(c.ljust(w) for c, w in zip(cells, widths, strict=True)) + " |"

    rule = "|" + "|".join("-" * (w + 2) for w in widths) + "|"
    return "\n".join([line(headers), rule, *(line(r) for r in rows)])


def _seconds(t: Timing | Skipped | None) -> str:
    if isinstance(t, Timing):
        return f"{t.best_s:.4f}" if t.best_s < 10 else f"{t.best_s:.1f}"
    return "-" if t is None else str(t)


def _ratio(peer: Timing | Skipped | None, ours: Timing | Skipped | None) -> float | None:
    if isinstance(peer, Timing) and isinstance(ours, Timing):
        return peer.best_s / ours.best_s
    return None


def _runs(*timings: Timing | Skipped | None) -> str:
    return "/".join(str(t.runs) for t in timings if isinstance(t, Timing)) or "-"


def _verdict(ok: bool | None) -> str:
    return "-" if ok is None else ("met" if ok else "not met")


def _x(ratio: float | None) -> str:
    return "-" if ratio is None else f"{ratio:.2f}x"


def edt_report(results: Sequence[SideResult]) -> str:
    """The EDT table: scipy and OpenCV against ours."""
    rows = []
    for r in results:
        ours = r.timings.get("ours.edt")
        for key, goal, values, ok_values in (
            (
                "scipy.edt",
                EDT_VS_SCIPY_GOAL,
                "-" if r.edt_identical is None else ("identical" if r.edt_identical else "DIFFER"),
                r.edt_identical,
            ),
            (
                "opencv.edt",
                EDT_VS_OPENCV_GOAL,
                "-"
                if r.edt_opencv_max_diff is None
                else f"max abs diff {r.edt_opencv_max_diff:.2g} (float32)",
                True,
            ),
        ):
            peer = r.timings.get(key)
            ratio = _ratio(peer, ours)
            met = None if ratio is None else ratio >= goal and ok_values
            rows.append(
                [
                    str(r.side),
                    BENCHES[key][0],
                    _seconds(peer),
                    _seconds(ours),
                    _x(ratio),
                    _runs(peer, ours),
                    values,
                    f">= {goal:g}x, identical" if key == "scipy.edt" else f">= {goal:g}x",
                    _verdict(met),
                ]
            )
    headers = [
        "side",
        "peer",
        "peer [s]",
        "ours [s]",
        "peer/ours",
        "runs (peer/ours)",
        "values",
        "goal",
        "",
    ]
    return (
        "## EDT: `mapbench.distance_transform(obstacles)`\n\n"
        "Obstacles are the non-free cells; scipy gets `~obstacles`, OpenCV the free cells as "
        "uint8. Values: ours against the peer's output.\n\n" + _table(headers, rows)
    )


def skeleton_report(results: Sequence[SideResult]) -> str:
    """The skeleton table: skimage's skeletonize and medial_axis against our Voronoi graph."""
    rows = []
    for r in results:
        ours = r.timings.get("ours.voronoi")
        for key, px, goal in (
            ("skimage.skeleton", "skimage", SKELETON_VS_SKIMAGE_GOAL),
            ("skimage.medial_axis", "medial_axis", SKELETON_VS_MEDIAL_AXIS_GOAL),
        ):
            peer = r.timings.get(key)
            ratio = _ratio(peer, ours)
            rows.append(
                [
                    str(r.side),
                    BENCHES[key][0],
                    _seconds(peer),
                    _seconds(ours),
                    _x(ratio),
                    _runs(peer, ours),
                    str(r.skeleton_cells.get(px, "-")),
                    str(r.skeleton_cells.get("ours", "-")),
                    f">= {goal:g}x",
                    _verdict(None if ratio is None else ratio >= goal),
                ]
            )
    headers = [
        "side",
        "peer",
        "peer [s]",
        "voronoi_graph [s]",
        "peer/ours",
        "runs (peer/ours)",
        "skeleton px (peer)",
        "skeleton px (ours)",
        "goal",
        "",
    ]
    return (
        "## Skeleton: `voronoi_graph(free, robot_radius_m=0, min_branch_m=0)` against "
        "`skimage.morphology.skeletonize(free)` and `medial_axis(free)`\n\n"
        "Ours includes its EDT, the thinning and the graph.\n\n" + _table(headers, rows)
    )


def score_report(results: Sequence[SideResult]) -> str:
    """The score table: one scipy EDT against our full score, cold and against a prepared
    ideal, and the preparation itself."""
    rows = []
    for r in results:
        peer = r.timings.get("scipy.edt")
        cold = r.timings.get("ours.score")
        warm = r.timings.get("ours.score_prepared")
        prep = r.timings.get("ours.prepare")
        cold_ratio, warm_ratio = _ratio(peer, cold), _ratio(peer, warm)
        rows.append(
            [
                str(r.side),
                _seconds(peer),
                _seconds(cold),
                _seconds(warm),
                _seconds(prep),
                _x(cold_ratio),
                _verdict(None if cold_ratio is None else cold_ratio > 1 / COLD_SCORE_EDTS),
                _x(warm_ratio),
                _verdict(None if warm_ratio is None else warm_ratio > 1),
                _runs(peer, cold, warm, prep),
            ]
        )
    headers = [
        "side",
        "one scipy EDT [s]",
        "cold score [s]",
        "prepared score [s]",
        "prepare [s]",
        "EDT/cold",
        f"cold < {COLD_SCORE_EDTS:g} EDTs",
        "EDT/prepared",
        "prepared < 1 EDT",
        "runs (EDT/cold/prepared/prepare)",
    ]
    kind, severity = DISTORTION
    return (
        "## Score: `mapbench.metrics.score(ideal, generated)` against one scipy EDT\n\n"
        f"generated = `distort(ideal, {kind!r}, {severity}, seed={DISTORTION_SEED})` "
        "(not timed). Cold: `score(ideal, generated)`; prepared: `score(prepare(ideal), "
        "generated)` with `prepare(ideal)` made beforehand (its time is the 'prepare' "
        "column), as a suite does once per world. DESIGN's goals: a cold score in less time "
        f"than {COLD_SCORE_EDTS:g} EDTs (EDT/cold > {1 / COLD_SCORE_EDTS:.2f}x), a prepared one "
        "in less than one (EDT/prepared > 1x).\n\n" + _table(headers, rows)
    )


def _fit_exponent(points: Sequence[tuple[int, float]]) -> float | None:
    if len(points) < 2:
        return None
    logs = np.log(np.array(points, dtype=np.float64))
    return float(np.polyfit(logs[:, 0], logs[:, 1], 1)[0])


def scaling_report(results: Sequence[SideResult]) -> str:
    """Time per cell of our kernels over the sizes, and the growth exponent."""
    names = ("ours.edt", "ours.voronoi", "ours.score")
    rows = []
    for r in results:
        row = [str(r.side), f"{r.cells:,}"]
        for name in names:
            t = r.timings.get(name)
            row.append(f"{t.best_s / r.cells * 1e9:.1f}" if isinstance(t, Timing) else _seconds(t))
        rows.append(row)
    headers = ["side", "cells", *(f"{BENCHES[n][0].split('.')[-1]} [ns/cell]" for n in names)]
    fits = []
    for name in names:
        points = [
            (r.cells, t.best_s) for r in results if isinstance(t := r.timings.get(name), Timing)
        ]
        exponent = _fit_exponent(points)
        sides = ", ".join(str(math.isqrt(c)) for c, _ in points)
        growth = (
            "-"
            if len(points) < 2
            else f"{points[-1][1] / points[0][1] * points[0][0] / points[-1][0]:.2f}x"
        )
        fits.append(
            [
                BENCHES[name][0],
                sides or "-",
                "-" if exponent is None else f"{exponent:.2f}",
                growth,
                f"<= {MAX_LINEAR_EXPONENT:g}",
                _verdict(None if exponent is None else exponent <= MAX_LINEAR_EXPONENT),
            ]
        )
    fit_headers = ["function", "sides fitted", "exponent", "ns/cell last/first", "goal", ""]
    return (
        "## Scaling: our time per cell\n\n"
        + _table(headers, rows)
        + "\n\nExponent: slope of log(time) against log(cells) by least squares; 1 is linear.\n\n"
        + _table(fit_headers, fits)
    )


def memory_report(results: Sequence[SideResult]) -> str:
    """Peak memory increase while scoring, per cell."""
    rows = []
    exact = True
    for r in results:
        m = r.memory
        if not isinstance(m, MemoryResult):
            rows.append([str(r.side), _seconds(m), "-", "-", "-", "-", "-"])
            continue
        exact = exact and m.exact
        increase = (m.peak_after - m.live_before) / r.cells
        maxrss = (m.maxrss_after - m.maxrss_before) / r.cells
        rows.append(
            [
                str(r.side),
                f"{m.live_before / 2**20:.0f}",
                f"{increase:.1f}",
                f"{increase + 2 * MAP_BYTES_PER_CELL:.1f}",
                f"{maxrss:.1f}",
                f"<= {MAX_BYTES_PER_CELL:g}",
                _verdict(increase <= MAX_BYTES_PER_CELL),
            ]
        )
    headers = [
        "side",
        "RSS before [MiB]",
        "peak increase [B/cell]",
        "with the maps [B/cell]",
        "ru_maxrss delta [B/cell]",
        "goal",
        "",
    ]
    how = (
        "peak RSS (VmHWM, reset through /proc/self/clear_refs just before `score`) minus the "
        "RSS just before it"
        if exact
        else "ru_maxrss after minus before (this platform cannot reset the peak, so this can "
        "read low)"
    )
    return (
        "## Memory: peak resident increase while scoring an N x N pair\n\n"
        f"Each size in a fresh `python -c` process. Peak increase: {how}. Baseline: the two maps "
        f"themselves, {MAP_BYTES_PER_CELL} bytes/cell each as float32 "
        f"({2 * MAP_BYTES_PER_CELL} for the pair), resident before `score`; 'with the maps' "
        "adds them. The ru_maxrss delta is the plain getrusage figure for comparison: it starts "
        "at the parent's peak and includes the tiling and distortion, so it reads low.\n\n"
        + _table(headers, rows)
    )


REPORTS: dict[str, Callable[[Sequence[SideResult]], str]] = {
    "edt": edt_report,
    "skeleton": skeleton_report,
    "score": score_report,
    "scaling": scaling_report,
    "memory": memory_report,
}


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def header(source: MapSource, note: str | None, runner: Runner, sizes: Sequence[int]) -> str:
    """Machine, library versions and settings."""
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    blas = ", ".join(
        f"{k}={os.environ[k]}"
        for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")
        if k in os.environ
    )
    lines = [
        "# mapbench benchmarks",
        "",
        f"- machine: {platform.system()} {platform.machine()}, {_cpu_model()}, "
        f"{os.cpu_count()} cores ({usable} usable)",
        f"- python {platform.python_version()}, mapbench {mapbench.__version__}, "
        f"numpy {np.__version__}, scipy {scipy.__version__}, scikit-image {skimage.__version__}, "
        f"opencv {cv2.__version__}",
        f"- threads: cv2.setNumThreads(1) (now {cv2.getNumThreads()}); {blas}; "
        "mapbench's kernels are single-threaded",
        f"- test map: {source.label}, tiled with np.tile and cropped to N x N; "
        f"sides {', '.join(map(str, sizes))}",
        f"- timing: time.perf_counter, best of up to {runner.repeat} runs (fewer once a "
        f"measurement has taken {REPEAT_BUDGET_S:g} s; see 'runs'), after one warm-up call of "
        f"each function on a {WARMUP_SIDE} x {WARMUP_SIDE} crop",
        f"- 1-minute load average: {runner.load_at_start:.2f} at the start, "
        f"{_load_average():.2f} at the end (this run keeps one core busy)",
    ]
    if runner.skip_long:
        lines.append(
            f"- runs estimated (from the smaller sides) to take over {SKIP_ESTIMATE_S:g} s are "
            "skipped ('est.': the estimate); pass --sizes to run them anyway"
        )
    if note:
        lines.append(f"- note: {note}")
    return "\n".join(lines)


def _sizes(text: str) -> tuple[int, ...]:
    try:
        sizes = tuple(sorted({int(s) for s in text.split(",") if s.strip()}))
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a list of integers: {text!r}") from None
    if not sizes or sizes[0] < 16:
        raise argparse.ArgumentTypeError(f"sides must be integers >= 16, got {text!r}")
    return sizes


def _sections(text: str) -> tuple[str, ...]:
    names = [s.strip() for s in text.split(",") if s.strip()]
    unknown = [n for n in names if n not in SECTIONS]
    if unknown or not names:
        raise argparse.ArgumentTypeError(
            f"unknown section(s) {', '.join(unknown) or text!r}; known: {', '.join(SECTIONS)}"
        )
    return tuple(s for s in SECTIONS if s in names)


def _positive(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text!r}")
    return n


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    """The command line."""
    p = argparse.ArgumentParser(
        prog="python -m benchmarks",
        description="mapbench's kernels against their peers (DESIGN section 10), as Markdown.",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help=f"small sides ({', '.join(map(str, QUICK_SIZES))}) for a smoke run",
    )
    p.add_argument(
        "--sizes",
        type=_sizes,
        help=f"comma-separated map sides [cells] (default {','.join(map(str, DEFAULT_SIZES))}); "
        "given explicitly, nothing is skipped as too long",
    )
    p.add_argument("--repeat", type=_positive, default=3, help="best of N runs (default 3)")
    p.add_argument(
        "--only",
        type=_sections,
        default=SECTIONS,
        help=f"comma-separated subset of {','.join(SECTIONS)} (default all)",
    )
    p.add_argument(
        "--profile",
        metavar="NAME",
        choices=sorted(WORKLOADS),
        help="instead of the tables, profile one workload and write benchmarks/profiles/NAME.md "
        f"(py-spy or perf when installed, else cProfile): {', '.join(WORKLOADS)}",
    )
    p.add_argument(
        "--profile-side",
        type=_sizes,
        default=(2048,),
        help="the map side of the score and prepare workloads (default 2048)",
    )
    p.add_argument(
        "--profiler",
        choices=("py-spy", "perf", "cProfile"),
        help="the profiler to use (default: the first of these installed)",
    )
    return p.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    """Runs the benchmarks and prints the report; returns the exit code."""
    args = parse_args(argv)
    if args.profile:
        path = profile(args.profile, args.profile_side[0], args.profiler)
        print(path)
        return 0
    sizes = args.sizes or (QUICK_SIZES if args.quick else DEFAULT_SIZES)
    cv2.setNumThreads(1)
    try:
        source, note = load_source()
    except MapbenchError as e:
        print(f"benchmarks: {e}", file=sys.stderr)
        return 1
    if note:
        print(f"note: {note}", file=sys.stderr)
    runner = Runner(source, args.repeat, skip_long=args.sizes is None)
    results = [measure_side(runner, side, args.only) for side in sizes]
    print(header(source, note, runner, sizes))
    for name in args.only:
        print()
        print(REPORTS[name](results))
    runner.log("done")
    return 0


if __name__ == "__main__":
    sys.exit(main())
