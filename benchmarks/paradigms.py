"""Map-building throughput: ``python -m benchmarks.paradigms``.

Sonar readings integrated per second (one core) by every preset on a 0.05 m grid, from a
simulated 10-minute Pioneer run in ``office`` (16 sonars at 10 Hz, 5 m maximum range), through
the public ``build_map`` (so Python's per-step overhead counts); and 180-beam laser scans per
second for the log-odds baseline on a simulated laser run. The peer figure is MRPT's published
occupancy-grid insertion rate (about 5,000 180-beam scans per second on a 2.2 GHz Core 2);
MRPT was not built here, so the ratio is against that figure, not a side-by-side run.
"""

from __future__ import annotations

import math
import os
import time

import mapbench
import mapbench.sim
from mapbench.builders import build_map, names
from mapbench.logs import SensorRig, Transducer

MRPT_SCANS_PER_S = 5000.0


def _laser_rig() -> SensorRig:
    beams = tuple(Transducer(0.0, 0.0, math.radians(a)) for a in range(-90, 90))
    return SensorRig("laser180", "laser", beams, 0.0, 0.05, 8.0)


def main() -> None:
    print("# Map building throughput\n")
    print(f"- {os.cpu_count()} cores, one used; mapbench {mapbench.__version__}")
    t = time.perf_counter()
    sonar = mapbench.sim.simulate("office", duration_s=600.0, seed=0)
    took = time.perf_counter() - t
    print(f"- sonar log: {sonar.steps} steps x 16 sonars (simulated in {took:.1f} s)")
    print("\n| preset | build of the 10-minute run [s] | sonar readings/s | goal: run < 1 s |")
    print("|---|---|---|---|")
    for name in names():
        t = time.perf_counter()
        build_map(sonar, name, resolution_m=0.05)
        dt = time.perf_counter() - t
        rate = sonar.steps * 16 / dt
        print(f"| {name} | {dt:.2f} | {rate:,.0f} | {'met' if dt < 1 else 'not met'} |")
    laser = mapbench.sim.simulate("office", rig=_laser_rig(), duration_s=120.0, seed=0)
    t = time.perf_counter()
    build_map(laser, "log-odds", resolution_m=0.05)
    dt = time.perf_counter() - t
    scans = laser.steps / dt
    print(
        f"\nlog-odds, 180-beam laser, 8 m: {laser.steps} scans in {dt:.2f} s = "
        f"{scans:,.0f} scans/s "
        f"({scans / MRPT_SCANS_PER_S:.2f}x MRPT's published 5,000/s; goal >= 3x: "
        f"{'met' if scans >= 3 * MRPT_SCANS_PER_S else 'not met'})"
    )


if __name__ == "__main__":
    main()
