"""The Voronoi graph and the prepared score beside their peers, interleaved (issue 13, goals 3-4).

``python -m benchmarks.interleaved [--sizes 1024 4096] [--rounds 3]``: one round times, in
turn, ``voronoi_graph`` (robot radius 0, no pruning), scikit-image's ``skeletonize`` and
``medial_axis``, one scipy EDT and a full score against a prepared ideal, on the benchmarks' map
(``willow-full.yaml`` tiled to N x N, see ``python -m benchmarks``); the table gives each
function's best time over the rounds and the median over the rounds of each round's ratio
(peer / ours), so that a change of the machine's load between functions moves the ratios less
than in the main harness, which runs each function's repeats one after another. Without the
peers (``pip install -e '.[bench]'``) it stops and says which is missing, as the harness does.
"""

from __future__ import annotations

import argparse
import gc
import os
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

# Exits with the install command when a peer is missing, as ``python -m benchmarks`` does.
from benchmarks.__main__ import BENCHES, Inputs, load_source

#: (name in ``benchmarks.__main__.BENCHES``, column label), ours first.
ROW = (
    ("ours.voronoi", "voronoi_graph"),
    ("skimage.skeleton", "skeletonize"),
    ("skimage.medial_axis", "medial_axis"),
    ("scipy.edt", "one scipy EDT"),
    ("ours.score_prepared", "prepared score"),
)
#: (peer, ours, goal): the ratios the table shows.
RATIOS = (
    ("skimage.skeleton", "ours.voronoi", 3.0),
    ("skimage.medial_axis", "ours.voronoi", 10.0),
    ("scipy.edt", "ours.score_prepared", 1.0),
)


def _time(call: Callable[[], Any]) -> float:
    gc.collect()
    t0 = time.perf_counter()
    call()
    return time.perf_counter() - t0


def measure(side: int, rounds: int) -> dict[str, list[float]]:
    """Seconds of each function in each round, at one side."""
    source, _ = load_source()
    x = Inputs(source, side)
    names = [n for n, _ in ROW]
    calls = {n: BENCHES[n][1](x) for n in names}
    for n in names:  # warm-up, and the prepared ideal built before any timing
        BENCHES[n][1](Inputs(source, 512))()
    times: dict[str, list[float]] = {n: [] for n in names}
    for r in range(rounds):
        for n in names:
            times[n].append(_time(calls[n]))
        print(f"[{side}] round {r + 1}: " + ", ".join(f"{n} {times[n][-1]:.3f} s" for n in names),
              file=sys.stderr, flush=True)  # fmt: skip
    return times


def report(results: dict[int, dict[str, list[float]]], load: Sequence[float]) -> str:
    """The Markdown table."""
    head = ["side"] + [f"{label} [s]" for _, label in ROW]
    head += [f"{BENCHES[p][0].split('.')[-1]}/{'ours' if o == 'ours.voronoi' else 'score'}"
             for p, o, _ in RATIOS]  # fmt: skip
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for side, times in results.items():
        cells = [str(side)]
        cells += [f"{min(times[n]):.4f}" for n, _ in ROW]
        for peer, ours, goal in RATIOS:
            ratio = statistics.median(p / o for p, o in zip(times[peer], times[ours], strict=True))
            cells.append(f"{ratio:.2f}x ({'met' if ratio >= goal else 'not met'}: >= {goal:g}x)")
        lines.append("| " + " | ".join(cells) + " |")
    rounds = max(len(t) for times in results.values() for t in times.values())
    note = (
        f"\n\nBest of {rounds} interleaved rounds; ratios: median over the rounds of each "
        f"round's ratio. 1-minute load average {load[0]:.2f} at the start, {load[1]:.2f} at "
        f"the end, on {os.cpu_count()} cores."
    )
    return "\n".join(lines) + note


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.interleaved", description=__doc__)
    parser.add_argument("--sizes", type=int, nargs="+", default=[1024, 4096])
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args(argv)
    start = os.getloadavg()[0]
    results = {side: measure(side, args.rounds) for side in args.sizes}
    print(report(results, (start, os.getloadavg()[0])))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
