"""Precision and recall of linear feature prediction's specular judgement:
``python -m benchmarks.lfp_specular [--seeds 1,2] [--duration-s 120] > benchmarks/lfp_specular.md``.

The filter (:class:`mapbench.builders.LfpFilter`, default settings) runs over simulated logs
with the true poses; its judgement of each reading is compared with the log's ground-truth
reading kinds (:class:`mapbench.logs.ReadingKind`). A reading is *mirrored* (a positive) when
the beam went off by the mirror law before it came back: a ``MULTIPATH`` echo, or a ``NONE``
reading (no echo) whose transducer axis meets a surface within the maximum range (the log's
``true_ranges_m``): a wall was there and the sound did not return from it. Every other reading
(``DIRECT`` echoes, and no-echo readings with nothing within range) is a negative.

Two judgements are scored:

- the *flag* (``LfpAssessment.specular``, what ``action="discard"`` and ``"clip"`` act on) with
  its threshold ``min_confidence`` on the range agreement varied;
- the *confidence* (``LfpAssessment.confidence``, what ``action="weaken"`` weighs a reading
  by) thresholded: a reading counts as judged mirrored when its confidence is below the
  threshold.

Each is reported on echo readings alone (``MULTIPATH`` against ``DIRECT``: the readings that
would add a false wall) and on all readings (adding the no-echo ones, which would clear space
behind a wall). Precision = judged-and-mirrored / judged, recall = judged-and-mirrored /
mirrored.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

import mapbench
from mapbench.builders import LfpFilter
from mapbench.logs import ReadingKind, SensorLog
from mapbench.sim import simulate

THRESHOLDS = (0.1, 0.3, 0.5, 0.7, 0.9)


def assess(log: SensorLog, **params: object) -> tuple[np.ndarray, np.ndarray]:
    """The filter's flags and confidences for every reading of ``log`` (true poses)."""
    lfp = LfpFilter(log.rig, **params)
    flags = np.zeros(log.ranges_m.shape, bool)
    confidence = np.ones(log.ranges_m.shape)
    assert log.true_poses is not None
    for k in range(log.steps):
        _, keep = lfp.filter(tuple(log.true_poses[k]), log.ranges_m[k])
        assert lfp.last is not None
        flags[k] = ~keep
        confidence[k] = lfp.last.confidence
    return flags, confidence


def truth(log: SensorLog) -> tuple[np.ndarray, np.ndarray]:
    """``(mirrored, echo)`` masks of every reading of ``log``."""
    kinds = np.asarray(log.kinds)
    echo = ~np.asarray(log.no_echo)
    assert log.true_ranges_m is not None
    wall_in_range = np.asarray(log.true_ranges_m) < log.rig.max_range_m
    mirrored = (kinds == ReadingKind.MULTIPATH) | ((kinds == ReadingKind.NONE) & wall_in_range)
    return mirrored, echo


def rates(judged: np.ndarray, mirrored: np.ndarray) -> tuple[float, float, int]:
    hits = int((judged & mirrored).sum())
    n = int(judged.sum())
    return (hits / n if n else float("nan")), hits / max(int(mirrored.sum()), 1), n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worlds", default="star,office,cluttered")
    ap.add_argument("--seeds", default="1,2")
    ap.add_argument("--duration-s", type=float, default=120.0)
    args = ap.parse_args()
    worlds = args.worlds.split(",")
    seeds = [int(s) for s in args.seeds.split(",")]
    print("# LFP: precision and recall of the specular judgement\n")
    load = os.getloadavg()[0]
    print(
        f"- mapbench {mapbench.__version__}; worlds {', '.join(worlds)}; seeds "
        f"{', '.join(map(str, seeds))}; {args.duration_s:g} s each at 10 Hz, default sonar "
        f"(30-degree beam, critical angle 22.5 degrees, 2 bounces), true poses; "
        f"load average {load:.1f} at the start"
    )
    logs = [simulate(w, seed=s, duration_s=args.duration_s) for w in worlds for s in seeds]
    mirrored = np.concatenate([truth(log)[0].ravel() for log in logs])
    echo = np.concatenate([truth(log)[1].ravel() for log in logs])
    print(
        f"- {mirrored.size} readings: {int((mirrored & echo).sum())} multipath echoes, "
        f"{int((echo & ~mirrored).sum())} direct echoes, {int((mirrored & ~echo).sum())} "
        f"no-echo readings with a wall in range, {int((~echo & ~mirrored).sum())} without\n"
    )
    t = time.perf_counter()
    rows = []
    for threshold in THRESHOLDS:
        flags = np.concatenate([assess(log, min_confidence=threshold)[0].ravel() for log in logs])
        rows.append((f"flag, min_confidence {threshold:g}", flags))
    confidence = np.concatenate([assess(log)[1].ravel() for log in logs])
    for threshold in THRESHOLDS:
        rows.append((f"confidence < {threshold:g}", confidence < threshold))
    print(
        "| judgement | echoes: precision | recall | judged | all readings: precision "
        "| recall | judged |"
    )
    print("|---|---|---|---|---|---|---|")
    for label, judged in rows:
        pe, re, ne = rates(judged & echo, mirrored & echo)
        pa, ra, na = rates(judged, mirrored)
        print(f"| {label} | {pe:.3f} | {re:.3f} | {ne} | {pa:.3f} | {ra:.3f} | {na} |")
    print(
        f"\nThe default is `min_confidence = 0.5`. Filtering took {time.perf_counter() - t:.0f} s; "
        f"load average {os.getloadavg()[0]:.1f} at the end."
    )


if __name__ == "__main__":
    main()
