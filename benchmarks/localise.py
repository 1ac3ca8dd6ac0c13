"""Monte Carlo localisation speed: ``python -m benchmarks.localise``.

DESIGN section 12 / issue 14's goal: 2000 particles x 16 sonars at the simulator's 10 Hz
faster than real time on one core with the likelihood field. Measured on a simulated 60 s
Pioneer run in ``office`` (0.05 m grid, default sonar), every step a motion and a measurement
update, a fixed count (KLD off), one thread; side by side with the numpy reference of
:mod:`mapbench.localise.reference` (an amcl-like vectorised filter with the same models) on the
first steps of the same run. The beam model is timed too, for information.
"""

from __future__ import annotations

import os
import time

import numpy as np

import mapbench
from mapbench import worlds
from mapbench.localise import BeamModel, LikelihoodField, MclSettings, localise
from mapbench.localise import reference as ref
from mapbench.sim import OdometryNoise, simulate

PARTICLES = 2000
REF_STEPS = 100


def main() -> None:
    print("# Monte Carlo localisation speed\n")
    print(f"- {os.cpu_count()} cores, one used; mapbench {mapbench.__version__}; "
          f"load average {os.getloadavg()[0]:.2f} at the start")  # fmt: skip
    ideal = worlds.ideal_map("office")
    log = simulate("office", seed=0, duration_s=60.0)
    rate_hz = (log.steps - 1) / log.duration_s
    print(f"- log: {log.steps} steps x {log.rig.n} sonars at {rate_hz:.0f} Hz, "
          f"{log.duration_s:.0f} s; {PARTICLES} particles, every step updated\n")  # fmt: skip
    settings = MclSettings(
        particles=PARTICLES, kld=False, resample_threshold=0.5, update_min_m=0.0, update_min_rad=0.0
    )
    print("| implementation | model | steps/s | x real time | vs numpy |")
    print("|---|---|---|---|---|")
    rng = np.random.default_rng(0)
    init = np.asarray(log.true_poses[0]) + rng.normal(size=(PARTICLES, 3)) * [0.1, 0.1, 0.087]
    part = type(log)(
        rig=log.rig, times_s=log.times_s[:REF_STEPS], odom_poses=log.odom_poses[:REF_STEPS],
        ranges_m=log.ranges_m[:REF_STEPS], no_echo=log.no_echo[:REF_STEPS],
        true_poses=log.true_poses[:REF_STEPS], meta=log.meta,
    )  # fmt: skip
    noise = tuple(2 * v for v in OdometryNoise().as_tuple())
    t = time.perf_counter()
    ref.run(ideal, part, init, noise=noise)  # type: ignore[arg-type]
    ref_rate = REF_STEPS / (time.perf_counter() - t)
    print(f"| numpy reference ({REF_STEPS} steps) | likelihood field | {ref_rate:,.0f} | "
          f"{ref_rate / rate_hz:.1f} | 1.0 |")  # fmt: skip
    for model in (LikelihoodField(), BeamModel()):
        localise(ideal, part, settings=settings, model=model, threads=1)  # warm-up
        t = time.perf_counter()
        localise(ideal, log, settings=settings, model=model, threads=1)
        rate = log.steps / (time.perf_counter() - t)
        print(f"| mapbench (Rust, 1 thread) | {model.kind.replace('_', ' ')} | {rate:,.0f} | "
              f"{rate / rate_hz:.1f} | {rate / ref_rate:.1f} |")  # fmt: skip
    print(f"\n- load average {os.getloadavg()[0]:.2f} at the end")


if __name__ == "__main__":
    main()
