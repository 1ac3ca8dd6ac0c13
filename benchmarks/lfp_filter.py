"""The LFP filter's kernel beside the numpy filter it replaced: ``python -m
benchmarks.lfp_filter``.

The work: :class:`mapbench.builders.LfpFilter` (the ``+lfp`` presets' filter, default settings,
``action="discard"``) over every step of the default suite's ``office`` run (seed 0, true
poses), at 2 Hz (the default suite's rate) and at the simulator's 10 Hz. Ours is
``LfpFilter.filter_steps`` (the kernel ``mapbench_core::lfp``, one call); the peer is the numpy
implementation before it, kept as the tests' reference (``tests/lfp_reference.py``, called
step by step as the ``+lfp`` builders did; it calls the kernel's RANSAC,
``_core.fit_segments``, so the ratio is that of the rest of the filter plus the call
overheads); skipped with a sentence when the tests folder is absent. There is no third-party
peer: no library a robotics user would reach for implements O'Sullivan's filter. The two run
in turns, ``REPEATS`` rounds, best of each; the check is that their outputs are equal to the
bit.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

import mapbench.sim
from mapbench.builders import LfpFilter

REPEATS = 3
TESTS = Path(__file__).resolve().parent.parent / "tests"


def main() -> None:
    if not (TESTS / "lfp_reference.py").is_file():
        print(f"the numpy reference filter ({TESTS / 'lfp_reference.py'}) is absent: skipped")
        return
    sys.path.insert(0, str(TESTS))
    from lfp_reference import ReferenceLfpFilter

    print("| rate | steps | kernel [s] | numpy [s] | numpy/kernel | outputs equal |")
    print("|---|---|---|---|---|---|")
    for hz in (2.0, 10.0):
        log = mapbench.sim.simulate("office", seed=0, rate_hz=hz)
        poses = np.asarray(log.true_poses, np.float64)
        ranges = np.asarray(log.ranges_m, np.float64)
        best = {"kernel": float("inf"), "numpy": float("inf")}
        for _ in range(REPEATS):
            t0 = time.perf_counter()
            ours = LfpFilter(log.rig, step_s=1.0 / hz)
            out, keep, _ = ours.filter_steps(poses, ranges)
            best["kernel"] = min(best["kernel"], time.perf_counter() - t0)
            t0 = time.perf_counter()
            ref = ReferenceLfpFilter(log.rig, step_s=1.0 / hz)
            rows = [ref.filter(tuple(p), r) for p, r in zip(poses, ranges, strict=True)]
            best["numpy"] = min(best["numpy"], time.perf_counter() - t0)
        want = np.stack([r for r, _ in rows])
        want_keep = np.stack([k for _, k in rows])
        same = (
            out.tobytes() == want.tobytes()
            and np.array_equal(keep, want_keep)
            and ours.segments == ref.segments
        )
        print(
            f"| {hz:g} Hz | {log.steps} | {best['kernel']:.3f} | {best['numpy']:.3f} | "
            f"{best['numpy'] / best['kernel']:.2f}x | {same} |"
        )


if __name__ == "__main__":
    main()
