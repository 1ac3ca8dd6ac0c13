"""The ``mapbench localise`` subcommand: localise on a map with a fresh run of its world and
report the errors on it, on the ideal map, and the gap."""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from mapbench.errors import MapbenchError

__all__ = ["add_parser", "cmd_localise"]


def _fmt(v: Any, digits: int = 3) -> str:
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return "nan" if v != v else f"{v:.{digits}f}"
    return str(v)


def _surface(text: str) -> str | float:
    """A ``--surface`` or ``--material`` value: a number when it reads as one, else a name
    (both checked by the sonar model or the world)."""
    try:
        return float(text)
    except ValueError:
        return text


def _materials_text(materials: Any) -> str:
    if not materials:
        return "none (every wall has the sonar's surface)"
    return ", ".join(f"{k}={v}" for k, v in sorted(materials.items()))


def _fresh_sonar(log: Any, args: argparse.Namespace) -> tuple[Any, dict[str, Any], dict[str, Any]]:
    """The sonar model and world materials the fresh run is simulated with: those ``log``
    records (:func:`~mapbench.localise.stage.recorded_sonar`), with the options' values over
    them, and where they came from (for the output)."""
    from mapbench.localise.stage import recorded_materials, recorded_sonar
    from mapbench.sim import SonarModel

    recorded = recorded_sonar(log)
    sonar = recorded or SonarModel()
    changes: dict[str, Any] = {}
    if args.surface is not None:
        changes["surface"] = _surface(args.surface)
    if args.critical_angle_deg is not None:
        changes["critical_angle_rad"] = math.radians(args.critical_angle_deg)
    if changes:
        sonar = dataclasses.replace(sonar, **changes)
    opts = " and ".join(
        o for o, k in (("--surface", "surface"), ("--critical-angle-deg", "critical_angle_rad"))
        if k in changes
    )  # fmt: skip
    base = "as the log records" if recorded is not None else "the model's defaults"
    if recorded is None and not changes:
        base += ": the log records no sonar settings"
    sonar_from = f"{opts} over {base}" if opts else base
    materials: dict[str, Any] = {}
    for item in args.material or ():
        obj, sep, value = item.partition("=")
        if not sep or not obj:
            raise MapbenchError(f"--material {item!r}: expected OBJECT=MATERIAL")
        materials[obj] = _surface(value)
    rec_m = recorded_materials(log)
    if materials:
        materials_from = "--material over " + ("the log's" if rec_m else "none recorded")
    else:
        materials_from = "as the log records" if rec_m else "the log records none"
    used = {"sonar_from": sonar_from, "materials_from": materials_from}
    return sonar, materials, used


def cmd_localise(args: argparse.Namespace) -> int:
    """Runs ``mapbench localise``."""
    from mapbench import worlds
    from mapbench.localise import (
        BeamModel,
        LikelihoodField,
        MclSettings,
        evaluate_map,
        fresh_log,
        localise,
        trajectory_errors,
        write_tum,
    )
    from mapbench.logs.carmen import read_carmen
    from mapbench.mapfiles import read_map

    if args.plot is not None:
        from matplotlib.backend_bases import FigureCanvasBase

        suffix = args.plot.suffix.lower().lstrip(".")
        if suffix not in FigureCanvasBase.get_supported_filetypes():
            raise MapbenchError(f"--plot {args.plot}: unknown figure format {suffix!r}")
    grid = read_map(args.map)
    log = read_carmen(args.log)
    sonar_used = None
    if args.same_log:
        run_log = log
    else:
        sonar, materials, sonar_used = _fresh_sonar(log, args)
        run_log = fresh_log(
            log, seed=args.log_seed, world=args.world, sonar=sonar, materials=materials
        )
    if run_log.true_poses is None:
        raise MapbenchError(f"{args.log}: the log has no true poses to score against")
    settings = MclSettings(
        mode=args.mode, particles=args.particles, min_particles=args.min_particles
    )
    model = LikelihoodField() if args.model == "likelihood-field" else BeamModel()
    if args.sigma_hit is not None:
        model = dataclasses.replace(model, sigma_hit_m=args.sigma_hit)
    snaps = tuple(int(v) for v in np.linspace(0, run_log.steps - 1, 4).round())
    world = args.world or log.meta.get("world")
    ideal = None
    if isinstance(world, str) and not args.no_ideal:
        w = worlds.load(world)
        res = log.meta.get("resolution_m")
        ideal = w.rasterise(float(res)) if isinstance(res, (int, float)) else w.rasterise()
    common = {"settings": settings, "model": model, "seed": args.seed, "snapshot_steps": snaps}
    if ideal is not None:
        stage = evaluate_map(grid, ideal, run_log, **common)
        run, ideal_run = stage.built, stage.ideal
        out = stage.to_dict()
    else:
        run = localise(grid, run_log, **common)
        ideal_run = None
        errors = trajectory_errors(run.times_s, run.estimates, run_log.true_poses)
        out = {"mode": run.mode, "seed": run.seed, "built": errors.to_dict(),
               "settings": run.settings}  # fmt: skip
    out["log"] = {
        "file": str(args.log),
        "localised_with": "the log itself" if args.same_log else "a fresh run",
        "world": run_log.meta.get("world"),
        "seed": run_log.meta.get("seed"),
        "steps": run_log.steps,
        "duration_s": run_log.duration_s,
    }
    if sonar_used is not None:
        # What the fresh run was simulated with (its meta records it) and where that came from.
        out["log"].update(sonar_used)
        out["log"]["sonar"] = run_log.meta.get("sonar")
        out["log"]["materials"] = run_log.meta.get("materials", {})
    if args.tum is not None:
        write_tum(f"{args.tum}-truth.txt", run_log.times_s, run_log.true_poses)
        write_tum(f"{args.tum}-map.txt", run.times_s, run.estimates)
        if ideal_run is not None:
            write_tum(f"{args.tum}-ideal.txt", ideal_run.times_s, ideal_run.estimates)
    if args.plot is not None:
        from mapbench.localise.figures import localisation_figure

        localisation_figure(grid, run, args.plot, ideal_run=ideal_run)
    if args.json:
        print(json.dumps(out, indent=2, sort_keys=True, allow_nan=True))
        return 0
    labels = [
        ("ate_position_m", "ATE position [m]"),
        ("ate_heading_rad", "ATE heading [rad]"),
        ("rpe_position_m", "RPE over 1 m, position [m]"),
        ("rpe_heading_rad", "RPE over 1 m, heading [rad]"),
        ("within_share", "time within 0.3 m, 10 deg"),
        ("converge_time_s", "time to converge [s]"),
        ("converged", "converged"),
    ]
    src = out["log"]
    print(f"{args.mode} localisation, {settings.particles} particles, seed {args.seed}, "
          f"{src['localised_with']} ({src['world']} seed {src['seed']}, "
          f"{src['steps']} steps, {src['duration_s']:.0f} s)")  # fmt: skip
    if sonar_used is not None:
        sonar = run_log.meta["sonar"]
        print(f"sonar: surface {sonar['surface']}, critical angle "
              f"{math.degrees(sonar['critical_angle_rad']):g} deg ({sonar_used['sonar_from']}); "
              f"materials: {_materials_text(run_log.meta.get('materials'))} "
              f"({sonar_used['materials_from']})")  # fmt: skip
    width = max(len(t) for _, t in labels)
    head = f"{'':<{width}}  {'map':>8}"
    if "ideal" in out:
        head += f"  {'ideal':>8}  {'gap':>8}"
    print(head)
    for key, text in labels:
        row = f"{text:<{width}}  {_fmt(out['built'][key]):>8}"
        if "ideal" in out:
            row += f"  {_fmt(out['ideal'][key]):>8}  {_fmt(out['gap'].get(key, '')):>8}"
        print(row)
    if args.plot is not None:
        print(f"figure  {args.plot}")
    return 0


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Adds the ``localise`` subcommand to a ``parser.add_subparsers()`` object."""
    p = subparsers.add_parser(
        "localise", help="localise on a map with Monte Carlo localisation; errors and the gap"
    )
    p.add_argument("map", type=Path, metavar="MAP", help="map file (.yaml/.npz)")
    p.add_argument(
        "log",
        type=Path,
        metavar="LOG",
        help="CARMEN log the map was built from: a fresh run of its world is localised with",
    )
    p.add_argument("--mode", choices=("tracking", "global"), default="tracking")
    p.add_argument(
        "--particles",
        type=int,
        metavar="N",
        help="initial and largest count (default 2000 tracking, 50000 global)",
    )
    p.add_argument(
        "--sigma-hit",
        type=float,
        metavar="M",
        help="spread of a correct reading [m] (default 0.15; 0.3 suits global localisation)",
    )
    p.add_argument(
        "--min-particles", type=int, default=300, metavar="N", help="KLD's floor (default 300)"
    )
    p.add_argument("--model", choices=("likelihood-field", "beam"), default="likelihood-field")
    p.add_argument("--seed", type=int, default=0, help="filter seed (default 0)")
    p.add_argument(
        "--log-seed",
        type=int,
        metavar="S",
        help="seed of the fresh run (default the log's seed + 1000003)",
    )
    p.add_argument(
        "--same-log",
        action="store_true",
        help="localise with LOG itself instead of a fresh run (needs its true poses)",
    )
    p.add_argument("--world", metavar="NAME|FILE", help="the world, when the log does not name it")
    p.add_argument(
        "--surface",
        metavar="NAME|P0",
        help="sonar surface of the fresh run (default the one the log records, else mirror)",
    )
    p.add_argument(
        "--critical-angle-deg",
        type=float,
        metavar="DEG",
        help="sonar critical angle of the fresh run (default the log's, else 22.5)",
    )
    p.add_argument(
        "--material",
        action="append",
        metavar="OBJECT=MATERIAL",
        help="a world object's sonar material in the fresh run, over the log's (repeatable)",
    )
    p.add_argument("--no-ideal", action="store_true", help="skip the run on the ideal map")
    p.add_argument("--tum", metavar="PREFIX", help="write PREFIX-truth.txt, -map.txt, -ideal.txt")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plot", type=Path, metavar="OUT.png", help="write a figure")
    p.set_defaults(func=cmd_localise)
    return p
