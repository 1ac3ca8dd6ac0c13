"""Shares of direct / multipath / no-echo sonar readings per world and surface material:
``python -m benchmarks.reading_shares [--seed 0] [--rate-hz 2] > benchmarks/reading_shares.md``.

Each built-in world is simulated for one whole Voronoi tour (:func:`mapbench.sim.simulate`,
the Pioneer 3-DX's 16 sonars, default sonar model) with every wall of one material, the
``[sonar] surface`` setting ``mirror``, ``smooth``, ``default`` and ``rough``
(:data:`mapbench.sim.SURFACES`); then the worlds with obstacles once more with the obstacles of
one material and the enclosing walls of another (:meth:`mapbench.worlds.World.with_materials`).
The log records each reading's kind (:class:`mapbench.logs.ReadingKind`; diffuse echoes count
as direct). The tour does not depend on the material, so the columns share every pose.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

import mapbench
from mapbench import worlds
from mapbench.logs import ReadingKind, SensorLog
from mapbench.sim import SURFACES, SonarModel, simulate

#: (label, default surface, obstacles' material): the mixed settings of the worlds with
#: obstacles.
MIXED = (
    ("mirror walls, rough obstacles", "mirror", "rough"),
    ("rough walls, mirror obstacles", "rough", "mirror"),
)


def _shares(log: SensorLog) -> str:
    k = log.kinds
    parts = [np.mean(k == kind) * 100 for kind in (ReadingKind.DIRECT, ReadingKind.MULTIPATH)]
    parts.append(np.mean(k == ReadingKind.NONE) * 100)
    return "/".join(f"{p:.0f}" for p in parts)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--rate-hz", type=float, default=2.0)
    args = ap.parse_args()
    t0 = time.perf_counter()
    load = os.getloadavg()[0]
    print("# Sonar reading shares per world and surface material\n")
    print(
        f"- mapbench {mapbench.__version__}; seed {args.seed}; one whole tour per world at "
        f"{args.rate_hz:g} Hz; {os.cpu_count()} cores, load average {load:.1f} at the start"
    )
    print("- each cell: direct / multipath / no echo, % of the readings\n")
    surfaces = list(SURFACES)
    print("| world | readings | " + " | ".join(surfaces) + " |")
    print("|---|---" + "|---" * len(surfaces) + "|")
    mixed_rows = []
    for name in worlds.names():
        cells = []
        for surface in surfaces:
            log = simulate(
                name, seed=args.seed, rate_hz=args.rate_hz, sonar=SonarModel(surface=surface)
            )
            cells.append(_shares(log))
        print(f"| {name} | {log.kinds.size} | " + " | ".join(cells) + " |")
        world = worlds.get(name)
        if world.surfaces:
            for label, default, obstacles in MIXED:
                w = world.with_materials({s.name: obstacles for s in world.surfaces})
                log = simulate(
                    w, seed=args.seed, rate_hz=args.rate_hz, sonar=SonarModel(surface=default)
                )
                mixed_rows.append(f"| {name} | {label} | {_shares(log)} |")
    print("\n| world | materials | direct/multipath/none % |")
    print("|---|---|---|")
    print("\n".join(mixed_rows))
    print(f"\n{time.perf_counter() - t0:.0f} s; load average {os.getloadavg()[0]:.1f} at the end.")


if __name__ == "__main__":
    main()
