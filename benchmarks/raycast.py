"""Ray casting and sonar simulation throughput: ``python -m benchmarks.raycast``.

Rays per second per core of :func:`mapbench.cast_rays`'s kernel (exact traversal and the
distance-field variant) on a real floor plan tiled to 1200 x 1200 and 4096 x 4096 cells, for
100-cell rays (5 m at 0.05 m) from random free cells at random angles, in batches small enough to
stay on one thread; and the time to simulate a 10-minute Pioneer run (16 sonars at 10 Hz, 31 rays
per cone). The peer figure is range_libc's published ray-marching throughput (about 6 million
rays/s/core on a 3.3 GHz desktop, Walsh & Karaman 2018); range_libc was not built here, so the
ratio is against that figure, not a side-by-side run.
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path

import numpy as np

import mapbench
import mapbench.sim
import mapbench.worlds
from mapbench import _core
from mapbench.kernels import distance_transform

RANGE_LIBC_RAYS_PER_S = 6.0e6
GOAL_RAYS_PER_S = 12.0e6
BATCH = 4096  # below the kernel's per-thread batch, so one thread does the work


def _floor_plan(side: int) -> np.ndarray:
    shared = Path(
        os.environ.get(
            "MAPBENCH_SHARED_DATA", Path(__file__).resolve().parents[2] / "shared" / "data"
        )
    )
    path = shared / "maps" / "willow-full.yaml"
    if path.is_file():
        occ = mapbench.read_map(path).occupied
    else:
        occ = mapbench.worlds.ideal_map("office", resolution_m=0.05).occupied
    reps = (side // occ.shape[0] + 1, side // occ.shape[1] + 1)
    return np.ascontiguousarray(np.tile(occ, reps)[:side, :side], np.uint8)


def _rays_per_second(occ: np.ndarray, dist: np.ndarray | None, n: int, seed: int) -> float:
    rng = np.random.default_rng(seed)
    free = np.flatnonzero(occ.ravel() == 0)
    cells = free[rng.integers(0, len(free), n)]
    rows, cols = np.divmod(cells, occ.shape[1])
    poses = np.stack([cols + 0.5, rows + 0.5, rng.uniform(-math.pi, math.pi, n)], axis=1)
    best = math.inf
    for _ in range(3):
        t = time.perf_counter()
        for lo in range(0, n, BATCH):
            _core.cast_rays(occ, dist, np.ascontiguousarray(poses[lo : lo + BATCH]), 100.0)
        best = min(best, time.perf_counter() - t)
    return n / best


def main() -> None:
    print("# Ray casting and sonar simulation\n")
    print(f"- {os.cpu_count()} cores; single-thread figures; mapbench {mapbench.__version__}")
    print(
        "- rays of 100 cells (5 m at 0.05 m) from random free cells at random angles, best of 3\n"
    )
    print("| grid | variant | rays/s/core | vs range_libc (6 M, published) | goal >= 12 M |")
    print("|---|---|---|---|---|")
    for side in (1200, 4096):
        occ = _floor_plan(side)
        dist = distance_transform(occ.astype(bool))
        for name, d in (("exact traversal", None), ("distance field", dist)):
            rate = _rays_per_second(occ, d, 400_000, seed=side)
            verdict = "met" if rate >= GOAL_RAYS_PER_S else "not met"
            print(
                f"| {side} x {side} | {name} | {rate / 1e6:.2f} M "
                f"| {rate / RANGE_LIBC_RAYS_PER_S:.2f}x | {verdict} |"
            )
    t = time.perf_counter()
    log = mapbench.sim.simulate("office", duration_s=600.0, seed=0)
    total = time.perf_counter() - t
    print(
        f"\n10-minute Pioneer run in `office` ({log.steps} steps x 16 sonars x 31 rays, "
        f"{os.cpu_count()} cores): {total:.2f} s end to end (tour, sonar, noise, odometry); "
        f"goal: well under a second."
    )


if __name__ == "__main__":
    main()
