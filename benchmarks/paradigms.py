"""Map-building throughput, side by side with MRPT: ``python -m benchmarks.paradigms``.

The readings: a simulated 10-minute Pioneer run in ``office`` (16 sonars at 10 Hz, 30 degree
beams, 0.1 to 5 m) on a 0.05 m grid, and a 2-minute run of a 180-beam laser (1 degree apart,
5 m) for the laser log-odds builder. The peer: MRPT's
``COccupancyGridMap2D::insertObservation`` (one ``CObservationRange`` of 16 readings or one
``CObservation2DRangeScan`` of 180 beams per step, on the same grid (the log's, widened by
the maximum range on every side), the same beam, ranges and maximum range), through our own harness
``benchmarks/peers/mrpt_insert.cpp``, compiled here with g++ against MRPT's headers and
libraries (found with pkg-config, else Debian's ``libmrpt-dev`` layout) into a scratch folder.
The benchmark skips MRPT, and says so, when g++ or MRPT is absent.

Ours is timed through the builders' batch path (``integrate_steps``, the whole run in one
kernel call: what ``build_map`` does less its progress blocks), and end to end through
``build_map`` (the +lfp presets only that way: their filter is in the build loop), and on the
reference kernel (the kernels before the fast path, kept for the tests). Peer and ours run
interleaved, ``REPEATS`` times each; medians.

Cells updated per second: equal work is the same readings, so both sides are credited with
the same count per reading, the cells of the sonar's cone to the reading (``beam / 2 (R /
resolution)^2``, ``R`` the range, the maximum range for no echo) and, for the laser, the cells
along each beam (``R / resolution``). The ratios are those of readings per second.
"""

from __future__ import annotations

import math
import os
import shutil
import statistics
import struct
import subprocess
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

import mapbench
import mapbench.sim
from mapbench import _core
from mapbench.builders import build_map, make, names
from mapbench.builders.build import grid_for
from mapbench.grid import GridSpec
from mapbench.logs import SensorLog, SensorRig, Transducer

REPEATS = 3
HARNESS = Path(__file__).parent / "peers" / "mrpt_insert.cpp"
MRPT_MODULES = (
    "maps", "obs", "poses", "math", "config", "core", "system", "serialization", "rtti",
)  # fmt: skip


def _laser_rig() -> SensorRig:
    beams = tuple(Transducer(0.0, 0.0, math.radians(a)) for a in range(-90, 90))
    return SensorRig("laser180", "laser", beams, 0.0, 0.05, 5.0)


def bench_grid(log: SensorLog) -> GridSpec:
    """The grid of both sides: :func:`grid_for` the log at 0.05 m, widened by the maximum range
    and a metre on every side, so that every cone lies inside it (MRPT 2.5.8's sonar insertion
    crashed, a segmentation fault, on cones leaving the grid of the log)."""
    g = grid_for(log, np.asarray(log.true_poses, np.float64), 0.05)
    pad = round((log.rig.max_range_m + 1.0) / g.resolution_m)
    x0, y0 = g.origin_x_m - pad * g.resolution_m, g.origin_y_m - pad * g.resolution_m
    return GridSpec(g.resolution_m, x0, y0, 0.0, rows=g.rows + 2 * pad, cols=g.cols + 2 * pad)


def _mrpt_flags() -> list[str] | None:
    """Compiler flags for MRPT: pkg-config's, else Debian's layout (its ``libmrpt-dev`` ships
    CMake files but no ``.pc`` files); ``None`` when MRPT is absent."""
    mods = [f"mrpt-{m}" for m in MRPT_MODULES]
    if shutil.which("pkg-config"):
        got = subprocess.run(
            ["pkg-config", "--cflags", "--libs", *mods], capture_output=True, text=True
        )
        if got.returncode == 0:
            return got.stdout.split()
    incs = sorted(Path("/usr/include/mrpt").glob("*/include"))
    if not (Path("/usr/include/mrpt/maps/include/mrpt/maps/COccupancyGridMap2D.h")).exists():
        return None
    return [f"-I{p}" for p in incs] + [f"-l{m}" for m in mods]


def build_peer(scratch: Path, harness: Path = HARNESS) -> tuple[Path | None, str]:
    """Compiles an MRPT harness of ``benchmarks/peers`` (default ``mrpt_insert.cpp``) into
    ``scratch``: (the program, MRPT's version) or (None, why not)."""
    if shutil.which("g++") is None:
        return None, "g++ is absent"
    flags = _mrpt_flags()
    if flags is None:
        return None, "MRPT is absent (apt-get install libmrpt-dev)"
    exe = scratch / harness.stem
    cmd = ["g++", "-O2", "-std=c++17", str(harness), "-o", str(exe), *flags]
    got = subprocess.run(cmd, capture_output=True, text=True)
    if got.returncode != 0:
        return None, "the MRPT harness did not compile: " + got.stderr.strip()[-300:]
    version = subprocess.run(
        ["dpkg-query", "-W", "-f", "${Version}", "libmrpt-dev"], capture_output=True, text=True
    )
    return exe, version.stdout.strip() if version.returncode == 0 else "version unknown"


def write_readings(path: Path, log: SensorLog, kind: int, aperture: float) -> None:
    """The binary readings file of ``benchmarks/peers/mrpt_insert.cpp`` (see its header)."""
    poses = np.asarray(log.true_poses, np.float64)
    grid = bench_grid(log)
    rig = log.rig
    mount = rig.poses()
    ranges = np.asarray(log.ranges_m, np.float64)
    if kind == 1:
        # MRPT's scan spans its aperture symmetrically about the sensor's heading: the fan of
        # beams at -90..89 degrees is that about -0.5 degrees.
        poses = poses + np.array([0.0, 0.0, float(mount[:, 2].mean())])
    if np.isnan(ranges).any():
        raise ValueError("the benchmark's logs have a reading per sensor and step")
    head = struct.pack(
        "<iii8d",
        kind,
        log.steps,
        rig.n,
        grid.origin_x_m,
        grid.origin_x_m + grid.cols * grid.resolution_m,
        grid.origin_y_m,
        grid.origin_y_m + grid.rows * grid.resolution_m,
        grid.resolution_m,
        aperture,
        rig.min_range_m,
        rig.max_range_m,
    )
    r = np.where(ranges >= rig.max_range_m, -1.0, ranges)
    per = np.concatenate([np.broadcast_to(mount, (log.steps, rig.n, 3)), r[:, :, None]], axis=2)
    body = np.concatenate([poses, per.reshape(log.steps, -1)], axis=1)
    path.write_bytes(head + np.ascontiguousarray(body, "<f8").tobytes())


def time_peer(exe: Path, readings: Path) -> float:
    """Seconds MRPT takes to insert every step (one fresh grid)."""
    got = subprocess.run([str(exe), str(readings), "1"], capture_output=True, text=True)
    if got.returncode != 0:
        raise RuntimeError(f"mrpt_insert failed: {got.stderr.strip()}")
    return float(got.stdout.split()[1])


def time_ours(log: SensorLog, paradigm: str, reference: bool = False) -> float:
    """Seconds our builder takes for the whole run in one batch call (a fresh grid); with
    ``reference``, on the reference kernel (``_core.GridBuilder(reference=True)``, the kernels
    before the fast path: libm's ``atan2`` and the closed-form models for every cell)."""
    poses = np.asarray(log.true_poses, np.float64)
    builder = make(paradigm, bench_grid(log), log.rig)
    if reference:
        kernel = builder._kernel
        builder._kernel = _core.GridBuilder(
            kernel.kind, builder.grid.rows, builder.grid.cols, builder.params(), reference=True
        )
    ranges = np.asarray(log.ranges_m, np.float64)
    t = time.perf_counter()
    builder.integrate_steps(poses, ranges)
    return time.perf_counter() - t


def time_build(log: SensorLog, paradigm: str) -> float:
    """Seconds of ``build_map`` end to end."""
    t = time.perf_counter()
    build_map(log, paradigm, spec=bench_grid(log))
    return time.perf_counter() - t


def cells(log: SensorLog, beam: float | None) -> float:
    """The cells credited to the run: the sonar cones' (``beam`` given) or the laser beams'."""
    r = np.minimum(np.asarray(log.ranges_m, np.float64), log.rig.max_range_m) / 0.05
    return float((beam / 2 * r * r).sum() if beam is not None else r.sum())


def interleaved(runs: dict[str, Callable[[], float]]) -> dict[str, float]:
    """Each timing ``REPEATS`` times, in turns; the medians."""
    got: dict[str, list[float]] = {k: [] for k in runs}
    for _ in range(REPEATS):
        for k, f in runs.items():
            got[k].append(f())
    return {k: statistics.median(v) for k, v in got.items()}


def main() -> None:
    print("# Map building throughput, side by side with MRPT\n")
    print(f"- {os.cpu_count()} cores, one used; mapbench {mapbench.__version__}")
    print(f"- load average at the start: {', '.join(f'{x:.2f}' for x in os.getloadavg())}")
    sonar = mapbench.sim.simulate("office", duration_s=600.0, seed=0)
    laser = mapbench.sim.simulate("office", rig=_laser_rig(), duration_s=120.0, seed=0)
    beam = sonar.rig.beam_width_rad
    with tempfile.TemporaryDirectory(prefix="mapbench-mrpt-") as tmp:
        scratch = Path(tmp)
        exe, why = build_peer(scratch)
        if exe is None:
            print(f"- MRPT: skipped, {why}")
        else:
            print(f"- MRPT {why}, harness benchmarks/peers/mrpt_insert.cpp (g++ -O2)")
            write_readings(scratch / "sonar.bin", sonar, 0, beam)
            write_readings(scratch / "laser.bin", laser, 1, math.radians(179.0))
        n_sonar = sonar.steps * sonar.rig.n
        sonar_cells = cells(sonar, beam)
        print(
            f"- sonar: {sonar.steps} steps x {sonar.rig.n} readings, "
            f"{sonar_cells / n_sonar:,.0f} cells per reading on average"
        )
        print(f"- {REPEATS} interleaved repeats, medians\n")
        print(
            "| preset | ours: batch [s] | ours: M cells/s | build_map [s] | MRPT [s] "
            "| MRPT: M cells/s | ours / MRPT | reference kernel [s] | fast / reference |"
        )
        print("|---|---|---|---|---|---|---|---|---|")
        for name in names():
            runs: dict[str, Callable[[], float]] = {"build": lambda n=name: time_build(sonar, n)}
            if "+lfp" not in name:
                runs["ours"] = lambda n=name: time_ours(sonar, n)
                runs["reference"] = lambda n=name: time_ours(sonar, n, reference=True)
            if exe is not None:
                runs["mrpt"] = lambda: time_peer(exe, scratch / "sonar.bin")
            t = interleaved(runs)
            ours = t.get("ours")
            mrpt = t.get("mrpt")
            col = [
                name,
                "-" if ours is None else f"{ours:.2f}",
                "-" if ours is None else f"{sonar_cells / ours / 1e6:.0f}",
                f"{t['build']:.2f}",
                "-" if mrpt is None else f"{mrpt:.2f}",
                "-" if mrpt is None else f"{sonar_cells / mrpt / 1e6:.0f}",
                "-" if mrpt is None else f"{mrpt / (ours or t['build']):.2f}x",
                "-" if ours is None else f"{t['reference']:.2f}",
                "-" if ours is None else f"{t['reference'] / ours:.2f}x",
            ]
            print("| " + " | ".join(col) + " |")
        runs = {
            "ours": lambda: time_ours(laser, "log-odds"),
            "build": lambda: time_build(laser, "log-odds"),
        }
        if exe is not None:
            runs["mrpt"] = lambda: time_peer(exe, scratch / "laser.bin")
        t = interleaved(runs)
        print(f"\nlog-odds, 180-beam laser, 5 m: {laser.steps} scans\n")
        print("| | seconds | scans/s | M cells/s | ours (batch) / this |")
        print("|---|---|---|---|---|")
        laser_cells = cells(laser, None)
        for k, label in (("ours", "ours, batch"), ("build", "ours, build_map"), ("mrpt", "MRPT")):
            if k in t:
                print(
                    f"| {label} | {t[k]:.3f} | {laser.steps / t[k]:,.0f} | "
                    f"{laser_cells / t[k] / 1e6:.1f} | {t[k] / t['ours']:.2f}x |"
                )
    print(f"\n- load average at the end: {', '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
