"""Small sweeps of the map-building paradigms, printed as Markdown tables.

``python -m benchmarks.paradigm_sweeps ideal [--beam-deg 4] [--seeds 0]``
    The ideal-sensor table: every sonar preset, true poses, a whole tour of ``office`` and
    ``maze`` at 10 Hz and 0.05 m, with a perfect sonar (critical angle 90 degrees, no mirror
    bounces, no range noise) of the given beam width: path analysis's FN and FP rates and the
    phantom share (below), per world and seed.

``python -m benchmarks.paradigm_sweeps credit [--seeds 0] [--rate-hz 2]``
    The ablation of Konolige's ``hit_credit`` (``"arc"``, the default, against ``"cell"``) on
    the default suite's worlds with the default sonar and true poses, at the default suite's
    sensor rate: FN (failed pairs of pairs), FP and the phantom share, for ``konolige`` and
    ``konolige+lfp``.

The *phantom share* is the share of the ideal free cells that the map has seen (``p != 0.5``)
and holds as occupied (``p > 0.5``): one phantom cell in a corridor closes a disc of about 85
cells to a 0.26 m robot, so a few per cent of them cut most paths.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import time

import mapbench
from mapbench import worlds
from mapbench.builders import build_map
from mapbench.grid import OccupancyGrid
from mapbench.logs import PIONEER_3DX
from mapbench.metrics import score
from mapbench.sim import SonarModel, simulate

SONAR_PRESETS = (
    "moravec-elfes",
    "moravec-elfes+lfp",
    "matthies-elfes",
    "matthies-elfes+lfp",
    "konolige",
    "konolige+lfp",
    "log-odds",
)
DEFAULT_SUITE_WORLDS = ("star", "cluttered", "corridor", "loop", "maze", "office")


def phantom_share(ideal: OccupancyGrid, grid: OccupancyGrid) -> float:
    """Share of the ideal free cells seen by the map that it holds as occupied."""
    seen = ideal.free & (grid.data != 0.5)
    return float((grid.data[seen] > 0.5).mean()) if seen.any() else float("nan")


def row(ideal: OccupancyGrid, grid: OccupancyGrid) -> str:
    pa = score(ideal, grid).path_analysis
    return (
        f"{pa.false_negative_rate:.3f} ({pa.failed_pair_count}/{pa.pairs}) | "
        f"{pa.false_positive_rate:.3f} | {phantom_share(ideal, grid):.4f}"
    )


def ideal_table(beam_deg: float, seeds: list[int]) -> None:
    rig = dataclasses.replace(PIONEER_3DX, beam_width_rad=math.radians(beam_deg))
    sonar = SonarModel(
        critical_angle_rad=math.pi / 2, max_bounces=0, noise_base_m=0.0, noise_per_m=0.0
    )
    print(f"# Ideal sensor, {beam_deg:g}-degree beam\n")
    print("| world | seed | preset | FN (failed/pairs) | FP | phantom share |")
    print("|---|---|---|---|---|---|")
    for world in ("office", "maze"):
        ideal = worlds.ideal_map(world)
        for seed in seeds:
            log = simulate(world, rig=rig, seed=seed, sonar=sonar)
            for name in SONAR_PRESETS:
                grid = build_map(log, name, spec=ideal.spec)
                print(f"| {world} | {seed} | {name} | {row(ideal, grid)} |", flush=True)


def credit_table(seeds: list[int], rate_hz: float) -> None:
    print(f"# Konolige's hit credit, default sonar, true poses, {rate_hz:g} Hz\n")
    print("| world | seed | preset | hit_credit | FN (failed/pairs) | FP | phantom share |")
    print("|---|---|---|---|---|---|---|")
    for world in DEFAULT_SUITE_WORLDS:
        ideal = worlds.ideal_map(world)
        for seed in seeds:
            log = simulate(world, seed=seed, rate_hz=rate_hz)
            for name in ("konolige", "konolige+lfp"):
                for credit in ("arc", "cell"):
                    grid = build_map(log, name, spec=ideal.spec, params={"hit_credit": credit})
                    print(
                        f"| {world} | {seed} | {name} | {credit} | {row(ideal, grid)} |",
                        flush=True,
                    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="sweep", required=True)
    ideal = sub.add_parser("ideal")
    ideal.add_argument("--beam-deg", type=float, default=4.0)
    ideal.add_argument("--seeds", default="0")
    credit = sub.add_parser("credit")
    credit.add_argument("--seeds", default="0")
    credit.add_argument("--rate-hz", type=float, default=2.0)
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    start, t = os.getloadavg()[0], time.perf_counter()
    if args.sweep == "ideal":
        ideal_table(args.beam_deg, seeds)
    else:
        credit_table(seeds, args.rate_hz)
    print(
        f"\nmapbench {mapbench.__version__}; {time.perf_counter() - t:.0f} s; load average "
        f"{start:.1f} at the start, {os.getloadavg()[0]:.1f} at the end."
    )


if __name__ == "__main__":
    main()
