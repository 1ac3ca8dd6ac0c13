"""The ``mapbench pursue`` subcommand: pursuit-evasion on a map and on its world's ideal
map; tag rate, time to tag, entropy, bumps and the gap."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

from mapbench.errors import MapbenchError

__all__ = ["add_parser", "cmd_pursue"]

_ROWS = [
    ("tag_rate", "tag rate"),
    ("tag_rate_ci_low", "  95 % low"),
    ("tag_rate_ci_high", "  95 % high"),
    ("median_time_to_tag_s", "median time to tag [s] (Kaplan-Meier)"),
    ("restricted_mean_time_to_tag_s", "mean time to tag, censored at the end [s]"),
    ("mean_time_to_tag_s", "mean time to tag, tagged only [s]"),
    ("mean_entropy_bits", "mean belief entropy [bits]"),
    ("entropy_half_life_s", "entropy half-life [s]"),
    ("bumps_per_episode", "bumps per episode"),
    ("seen_share", "time in sight"),
]


def _fmt(v: Any) -> str:
    if v is None or v == "":
        return ""
    if isinstance(v, float):
        return "n/a" if math.isnan(v) else f"{v:.3f}"
    return str(v)


def cmd_pursue(args: argparse.Namespace) -> int:
    """Runs ``mapbench pursue``."""
    from mapbench import worlds
    from mapbench.mapfiles import read_map
    from mapbench.pursuit import PursuitSettings, evaluate_map, trace

    plot = args.plot
    if plot is not None:
        from matplotlib.backend_bases import FigureCanvasBase

        suffix = plot.suffix.lower().lstrip(".")
        if suffix != "gif" and suffix not in FigureCanvasBase.get_supported_filetypes():
            raise MapbenchError(f"--plot {plot}: unknown figure format {suffix!r}")
    grid = read_map(args.map)
    ideal = worlds.ideal_map(args.world, resolution_m=grid.resolution_m)
    base = PursuitSettings()
    settings = PursuitSettings(
        duration_s=args.duration if args.duration is not None else base.duration_s,
        rate_hz=args.rate if args.rate is not None else base.rate_hz,
        robot_radius_m=args.radius if args.radius is not None else base.robot_radius_m,
        sensor_range_m=args.range if args.range is not None else base.sensor_range_m,
    )
    r = evaluate_map(
        grid,
        ideal,
        pursuer=args.pursuer,
        evader=args.evader,
        episodes=args.episodes,
        seed=args.seed,
        settings=settings,
    )
    out = r.to_dict()
    out["map"] = str(args.map)
    out["world"] = args.world
    if plot is not None:
        from mapbench.pursuit.figures import animate_trace, trace_figure

        tr = trace(
            grid, ideal, pursuer=args.pursuer, evader=args.evader, seed=args.seed, settings=settings
        )
        if plot.suffix.lower() == ".gif":
            animate_trace(grid, tr, plot)
        else:
            trace_figure(grid, tr, plot)
    if args.json:
        print(json.dumps(out, indent=2, sort_keys=True, allow_nan=True))
        return 0
    print(
        f"{r.built.pursuer} pursuer vs {r.built.evader} evader, {r.built.count} episodes of "
        f"{settings.duration_s:g} s at {settings.rate_hz:g} Hz, seed {args.seed}, world "
        f"{args.world}"
    )
    width = max(len(t) for _, t in _ROWS)
    print(f"{'':<{width}}  {'map':>8}  {'ideal':>8}  {'gap':>8}")
    for key, text in _ROWS:
        gap = out["gap"].get(key, "")
        print(
            f"{text:<{width}}  {_fmt(out['built'][key]):>8}  {_fmt(out['ideal'][key]):>8}  "
            f"{_fmt(gap):>8}"
        )
    if plot is not None:
        print(f"figure  {plot}")
    return 0


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Adds the ``pursue`` subcommand to a ``parser.add_subparsers()`` object."""
    p = subparsers.add_parser(
        "pursue", help="pursuit-evasion on a map and on the ideal map; tag rate and the gap"
    )
    p.add_argument(
        "map", type=Path, metavar="MAP", help="map file (.yaml/.npz) the pursuer plans on"
    )
    p.add_argument(
        "--world", required=True, metavar="NAME|FILE", help="the world the map is of (the truth)"
    )
    p.add_argument(
        "--pursuer",
        default="greedy",
        metavar="NAME",
        help="random, greedy, information or module:Class (default greedy)",
    )
    p.add_argument(
        "--evader",
        default="flee",
        metavar="NAME",
        help="static, random, flee or module:Class (default flee)",
    )
    p.add_argument("--episodes", type=int, default=100, metavar="N", help="default 100")
    p.add_argument("--seed", type=int, default=0, help="default 0")
    p.add_argument("--duration", type=float, metavar="S", help="episode length [s] (default 120)")
    p.add_argument("--rate", type=float, metavar="HZ", help="time steps per second (default 10)")
    p.add_argument("--radius", type=float, metavar="M", help="robot radius [m] (default 0.26)")
    p.add_argument("--range", type=float, metavar="M", help="sensor range [m] (default 5)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument(
        "--plot",
        type=Path,
        metavar="OUT.png|OUT.gif",
        help="the first episode: paths and belief snapshots (png, ...) or an animation (gif)",
    )
    p.set_defaults(func=cmd_pursue)
    return p
