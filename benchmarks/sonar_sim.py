"""Sonar simulation throughput, side by side with MRPT: ``python -m benchmarks.sonar_sim``.

The work: the 16 transducers of the Pioneer ring at every step of a simulated 2-minute
``office`` run (10 Hz, 30 degree beams, 0.1 to 5 m), on the world's ideal map at 0.05 m. The
peer: MRPT's ``COccupancyGridMap2D::sonarSimulator`` (one ``CObservationRange`` of 16
transducers per step, the same map, poses, beam and ranges) through our own harness
``benchmarks/peers/mrpt_sonar.cpp``, compiled here with g++ against MRPT (found as
``benchmarks.paradigms`` finds it); skipped, with a sentence, when g++ or MRPT is absent.

Ours is ``_core.sonar_scan`` on the transducers' grid-local poses (what ``mapbench.sim``
calls), pinned to one core like the peer (``os.sched_setaffinity``), with the default sonar
model (31 rays a cone, specular reflection beyond 22.5 degrees, up to 2 bounces, surface
normals from the grid) and without reflections (a critical angle of 90 degrees: every first
hit echoes; the nearest first hit of 31 rays, as MRPT's model is the nearest hit of its rays).
The two sides run in turns, ``REPEATS`` rounds, best of each. The check: without reflections,
the share of readings on which ours and MRPT's ranges agree within 0.1 m.
"""

from __future__ import annotations

import math
import os
import struct
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

import mapbench
import mapbench.sim
from mapbench import _core, worlds
from mapbench.sim.simulate import SonarModel, transducer_poses

from .paradigms import build_peer

REPEATS = 3
HARNESS = Path(__file__).parent / "peers" / "mrpt_sonar.cpp"


def main() -> None:
    print("# Sonar simulation throughput, side by side with MRPT\n")
    print(f"- {os.cpu_count()} cores, one used by each side; mapbench {mapbench.__version__}")
    print(f"- load average at the start: {', '.join(f'{x:.2f}' for x in os.getloadavg())}")
    log = mapbench.sim.simulate("office", duration_s=120.0, seed=0)
    ideal = worlds.ideal_map("office", resolution_m=0.05)
    spec, rig = ideal.spec, log.rig
    if spec.origin_yaw_rad != 0.0:
        raise SystemExit("the benchmark's map has a yaw; the harness assumes none")
    res = spec.resolution_m
    occ = np.ascontiguousarray(ideal.occupied, np.uint8)
    poses = np.asarray(log.true_poses, np.float64)
    world = transducer_poses(poses, rig)
    u, v = spec.world_to_local(world[..., 0].ravel(), world[..., 1].ravel())
    local = np.ascontiguousarray(np.stack([u, v, world[..., 2].ravel()], axis=1))
    model = SonarModel()
    n = len(local)
    print(f"- office, {log.steps} steps x {rig.n} transducers = {n} readings, 0.05 m map")

    def ours(critical: float) -> np.ndarray:
        r, _, _ = _core.sonar_scan(
            occ, None, local, rig.beam_width_rad, model.ray_step_rad, critical,
            model.max_bounces, rig.min_range_m / res, rig.max_range_m / res,
            model.normal_radius_cells, 0.0, None, None, None,
        )  # fmt: skip
        return np.asarray(r) * res

    with tempfile.TemporaryDirectory(prefix="mapbench-mrpt-sonar-") as tmp:
        scratch = Path(tmp)
        exe, why = build_peer(scratch, HARNESS)
        if exe is None:
            print(f"- MRPT: skipped, {why}")
        else:
            print(f"- MRPT {why}, harness benchmarks/peers/mrpt_sonar.cpp (g++ -O2)")
            head = struct.pack(
                "<iiii6d", spec.rows, spec.cols, log.steps, rig.n, res, spec.origin_x_m,
                spec.origin_y_m, rig.beam_width_rad, rig.min_range_m, rig.max_range_m,
            )  # fmt: skip
            body = occ.tobytes() + poses.astype("<f8").tobytes()
            body += np.ascontiguousarray(rig.poses(), "<f8").tobytes()
            (scratch / "in.bin").write_bytes(head + body)
        print(f"- {REPEATS} rounds in turns, best of each\n")
        best = {"default": math.inf, "none": math.inf, "mrpt": math.inf}
        ranges: dict[str, np.ndarray] = {}
        affinity = os.sched_getaffinity(0)
        for _ in range(REPEATS):
            os.sched_setaffinity(0, {min(affinity)})
            try:
                for key, critical in (("default", model.critical_angle_rad), ("none", math.pi / 2)):
                    t = time.perf_counter()
                    ranges[key] = ours(critical)
                    best[key] = min(best[key], time.perf_counter() - t)
            finally:
                os.sched_setaffinity(0, affinity)
            if exe is not None:
                got = subprocess.run(
                    [str(exe), str(scratch / "in.bin"), "1", str(scratch / "out.bin")],
                    capture_output=True, text=True, check=True,
                )  # fmt: skip
                best["mrpt"] = min(best["mrpt"], float(got.stdout.split()[1]))
                ranges["mrpt"] = np.fromfile(scratch / "out.bin", "<f4").astype(np.float64)
    print("| simulator | seconds | readings/s | speed / MRPT's |")
    print("|---|---|---|---|")
    rows = [
        ("mapbench, default model (31 rays, reflections, normals)", "default"),
        ("mapbench, no reflections (31 rays, every first hit echoes)", "none"),
        ("MRPT sonarSimulator", "mrpt"),
    ]
    for label, key in rows:
        if math.isfinite(best[key]):
            ratio = best["mrpt"] / best[key] if math.isfinite(best["mrpt"]) else math.nan
            print(f"| {label} | {best[key]:.3f} | {n / best[key]:,.0f} | {ratio:.2f}x |")
    if "mrpt" in ranges:
        diff = np.abs(ranges["none"] - ranges["mrpt"])
        print(
            f"\nWithout reflections, ours and MRPT's ranges agree within 0.1 m on "
            f"{(diff <= 0.1).mean():.1%} of the readings "
            f"(median difference {np.median(diff):.3f} m)."
        )
    print(f"\n- load average at the end: {', '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
