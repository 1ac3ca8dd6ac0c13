"""Ray casting throughput side by side with range_libc: ``python -m benchmarks.raycast``.

Rays per second on one core on real floor plans tiled to 4096 x 4096 cells (the Willow Garage
office and the Stage hospital section from the shared data; the built-in office when absent), for
100-cell rays (5 m at 0.05 m), in two query sets:

- random: origins at random free cells (uniform within the cell), random headings;
- coherent: scans, 360 headings one degree apart from each of a set of random free origins
  (a laser or sonar ring, a particle filter's expected scans).

Rows, timed in turn in each of three rounds (best of the three kept, so that load on the shared
machine hits every row alike):

- mapbench ``RayCaster`` kernel (``mapbench._core.RayCaster.cast``, one thread, grid-local poses);
- mapbench ``RayCaster`` through the public API (:meth:`mapbench.kernels.RayCaster.cast`, world
  coordinates in and :class:`~mapbench.kernels.RayHits` out), in one call and in calls of 4096;
- the previous exact kernel (``mapbench._core.cast_rays`` without a field, in calls of 8191
  rays so that it stays on one thread), whose hits the new one must reproduce bit for bit;
- range_libc (C. Walsh and S. Karaman, "CDDT: Fast Approximate 2D Ray Casting for Accelerated
  Localization", ICRA 2018), built beside the project (``/work/peers/range_libc`` or
  ``$RANGE_LIBC_PATH``, the folder holding the compiled ``range_libc`` module), single-threaded
  C++: Bresenham's line (``BL``), ray marching on a distance field (``RM``), compressed
  directional distance transform (``CDDT``, 108 headings, unpruned: its ``prune()`` ran for
  more than 15 minutes on one 4096 x 4096 plan here without finishing, in ``std::set``
  inserts, and is not run). None of them is exact in mapbench's
  sense (the cell entered, the distance to its face); their mean and 95th-percentile range errors
  against the exact ranges are shown. Its giant lookup table (``GLT``) would need
  4096^2 x 108 x 2 bytes (3.6 GB) and is not run. When range_libc is absent, its rows say so.
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

import mapbench
import mapbench.worlds
from mapbench import _core
from mapbench.kernels import RayCaster

SIDE = 4096
RANGE_CELLS = 100.0
GOAL_RAYS_PER_S = 12.0e6
N_RANDOM = 200_000
N_SCANS = 600  # x 360 headings
ROUNDS = 3
OLD_BATCH = 8191  # below the old kernel's two-thread threshold (2 x 8192)
API_BATCH = 4096
THETA_DISC = 108  # range_libc's CDDT default


def _shared() -> Path:
    return Path(
        os.environ.get(
            "MAPBENCH_SHARED_DATA", Path(__file__).resolve().parents[2] / "shared" / "data"
        )
    )


def _plans() -> list[tuple[str, np.ndarray]]:
    """Occupied masks tiled to SIDE x SIDE: the real plans when present, else the office."""
    out = []
    for name in ("willow-full", "stage-hospital_section"):
        path = _shared() / "maps" / f"{name}.yaml"
        if path.is_file():
            out.append((name, mapbench.read_map(path).occupied))
    if not out:
        out.append(("office (built-in)", mapbench.worlds.ideal_map("office", 0.05).occupied))
    tiled = []
    for name, occ in out:
        reps = (SIDE // occ.shape[0] + 1, SIDE // occ.shape[1] + 1)
        tiled.append((name, np.ascontiguousarray(np.tile(occ, reps)[:SIDE, :SIDE], np.uint8)))
    return tiled


def _queries(occ: np.ndarray, seed: int) -> dict[str, np.ndarray]:
    """Grid-local (u, v, angle) rows of the two query sets."""
    rng = np.random.default_rng(seed)
    free = np.flatnonzero(occ.ravel() == 0)

    def origins(n: int) -> np.ndarray:
        rows, cols = np.divmod(free[rng.integers(0, len(free), n)], occ.shape[1])
        return np.stack([cols + rng.uniform(0, 1, n), rows + rng.uniform(0, 1, n)], axis=1)

    random = np.concatenate(
        [origins(N_RANDOM), rng.uniform(-math.pi, math.pi, (N_RANDOM, 1))], axis=1
    )
    scan_origins = origins(N_SCANS)
    headings = np.deg2rad(np.arange(360.0)) - math.pi
    coherent = np.concatenate(
        [np.repeat(scan_origins, len(headings), axis=0), np.tile(headings, N_SCANS)[:, None]],
        axis=1,
    )
    return {"random": random, "coherent": coherent}


def _range_libc() -> tuple[object | None, str]:
    path = Path(os.environ.get("RANGE_LIBC_PATH", "/work/peers/range_libc/pywrapper"))
    if not path.is_dir():
        return None, f"range_libc absent (no {path}; set RANGE_LIBC_PATH)"
    sys.path.insert(0, str(path))
    try:
        import range_libc  # type: ignore[import-not-found]
    except ImportError as e:
        return None, f"range_libc not importable from {path}: {e}"
    finally:
        sys.path.remove(str(path))
    return range_libc, f"range_libc from {path}"


def _timed(fn: Callable[[], object], rounds: list[dict[str, float]], key: str) -> object:
    t = time.perf_counter()
    out = fn()
    rounds[-1][key] = time.perf_counter() - t
    return out


def measure(
    name: str, occ: np.ndarray, rlc: object | None
) -> list[tuple[str, str, float, str, str]]:
    """Rows (query set, method, rays/s, exactness, note) for one plan."""
    caster = _core.RayCaster(occ)
    spec = mapbench.GridSpec(1.0, rows=occ.shape[0], cols=occ.shape[1])
    grid = mapbench.OccupancyGrid(occ.astype(np.float32), spec)
    api = RayCaster(grid)
    peers: dict[str, object] = {}
    if rlc is not None:
        omap = rlc.PyOMap(np.ascontiguousarray(occ.T.astype(bool)))  # x = u (column), y = v
        peers["range_libc BL"] = rlc.PyBresenhamsLine(omap, RANGE_CELLS)
        peers["range_libc RM"] = rlc.PyRayMarching(omap, RANGE_CELLS)
        t = time.perf_counter()
        peers["range_libc CDDT"] = rlc.PyCDDTCast(omap, RANGE_CELLS, THETA_DISC)
        print(f"- {name}: range_libc CDDT built in {time.perf_counter() - t:.1f} s", flush=True)
    rows = []
    for qname, poses in _queries(occ, seed=len(name)).items():
        rows += _one_set(qname, poses, occ, caster, api, peers)
    return rows


def _one_set(
    qname: str,
    poses: np.ndarray,
    occ: np.ndarray,
    caster: _core.RayCaster,
    api: RayCaster,
    peers: dict[str, object],
) -> list[tuple[str, str, float, str, str]]:
    """Rows for one query set on one plan."""
    rows = []
    n = len(poses)
    world = poses[:, :2].copy()  # GridSpec(1.0) at the origin: world metres = cells
    angles = poses[:, 2].copy()
    p32 = poses.astype(np.float32)
    rounds: list[dict[str, float]] = []
    results: dict[str, np.ndarray] = {}
    for _ in range(ROUNDS):
        rounds.append({})
        results["kernel"] = _timed(lambda: caster.cast(poses, RANGE_CELLS, 1)[0], rounds, "kernel")
        results["api"] = _timed(
            lambda: api.cast(world, angles, max_range_m=RANGE_CELLS, threads=1).ranges_m,
            rounds,
            "api",
        )
        _timed(
            lambda: [
                api.cast(
                    world[lo : lo + API_BATCH],
                    angles[lo : lo + API_BATCH],
                    max_range_m=RANGE_CELLS,
                    threads=1,
                )
                for lo in range(0, n, API_BATCH)
            ],
            rounds,
            "api4096",
        )
        results["old"] = _timed(
            lambda: np.concatenate(
                [
                    _core.cast_rays(occ, None, poses[lo : lo + OLD_BATCH], RANGE_CELLS)[0]
                    for lo in range(0, n, OLD_BATCH)
                ]
            ),
            rounds,
            "old",
        )
        for peer, obj in peers.items():
            outs = np.zeros(n, np.float32)
            _timed(lambda obj=obj, outs=outs: obj.calc_range_many(p32, outs), rounds, peer)
            results[peer] = outs
    best = {k: min(r[k] for r in rounds) for k in rounds[0]}
    exact = results["old"]
    same = bool(np.array_equal(results["kernel"], exact)) and bool(
        np.array_equal(results["api"], np.minimum(exact, RANGE_CELLS))
    )
    kernel_rate = n / best["kernel"]
    rows.append(
        (
            qname,
            "mapbench RayCaster kernel (1 thread)",
            kernel_rate,
            "exact: identical to the old kernel" if same else "DIFFERS from the old kernel",
            "goal met" if kernel_rate >= GOAL_RAYS_PER_S else "goal (12 M) not met",
        )
    )
    for key, label in (
        ("api", "mapbench RayCaster.cast, one call"),
        ("api4096", f"mapbench RayCaster.cast, calls of {API_BATCH}"),
        ("old", "mapbench old exact kernel (cast_rays)"),
    ):
        rate = n / best[key]
        rows.append((qname, label, rate, "exact", f"kernel/this {kernel_rate / rate:.2f}x"))
    for peer in peers:
        rate = n / best[peer]
        err = np.abs(results[peer].astype(np.float64) - exact)
        rows.append(
            (
                qname,
                peer,
                rate,
                f"approximate: error mean {err.mean():.2f}, p95 {np.percentile(err, 95):.2f} cells",
                f"mapbench kernel/this {kernel_rate / rate:.2f}x",
            )
        )
    return rows


def main() -> None:
    rlc, rlc_note = _range_libc()
    print("# Ray casting: mapbench against range_libc\n")
    print(
        f"- {os.cpu_count()} cores (shared); single-thread figures, best of {ROUNDS} "
        f"interleaved rounds; mapbench {mapbench.__version__}; {rlc_note}"
    )
    print(
        f"- {SIDE} x {SIDE} tiled plans, rays of {RANGE_CELLS:.0f} cells; random: "
        f"{N_RANDOM} rays; coherent: {N_SCANS} scans x 360 headings"
    )
    print(f"- load average before: {os.getloadavg()[0]:.2f}\n")
    print("| plan | queries | method | M rays/s | hits | ratio |")
    print("|---|---|---|---|---|---|")
    for name, occ in _plans():
        for qname, method, rate, exact, note in measure(name, occ, rlc):
            print(f"| {name} | {qname} | {method} | {rate / 1e6:.2f} | {exact} | {note} |")
        if rlc is None:
            print(f"| {name} | - | range_libc | - | skipped: {rlc_note} | - |")
    print(f"\n- load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
