"""The ``mapbench`` command: thin subcommands over the library functions.

Every user error (a :class:`~mapbench.errors.MapbenchError`) is printed as one line on stderr
with exit code 1, never a traceback; ``argparse`` usage errors exit 2 as usual.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from mapbench import __version__
from mapbench.errors import MapbenchError

__all__ = ["main"]


def _rasterise(world, resolution_m: float | None):  # type: ignore[no-untyped-def]
    return world.rasterise() if resolution_m is None else world.rasterise(resolution_m)


def _difficulty_rows(world, grid) -> list[tuple[str, str]]:  # type: ignore[no-untyped-def]
    from mapbench.metrics import environment_difficulty
    from mapbench.worlds import World

    d = environment_difficulty(grid, world=world if isinstance(world, World) else None)
    c = d.corners
    return [
        ("reachable area", f"{d.reachable_area_m2:.2f} m² (robot radius 0.26 m)"),
        (
            "voronoi graph",
            f"{d.graph.n_nodes} nodes, {d.graph.n_edges} edges, "
            f"{d.junctions} junctions, {d.dead_ends} dead ends (on the reachable space)",
        ),
        ("cycles", str(d.cycles)),
        ("total path distance", f"{d.total_path_m:.2f} m"),
        (
            "narrowest passage",
            "none (no passage between two junctions)"
            if d.narrowest_passage_m != d.narrowest_passage_m
            else f"{d.narrowest_passage_m:.2f} m",
        ),
        (
            "corners",
            f"{c['acute']} acute, {c['right']} right, {c['obtuse']} obtuse, "
            f"{c['reflex']} reflex (from the {d.corner_source})",
        ),
    ]


def _cmd_worlds(args: argparse.Namespace) -> int:
    from mapbench import worlds

    if args.save is not None:
        if args.output is None:
            raise MapbenchError("worlds --save needs -o/--output FILE.yaml (or .npz)")
        grid = _rasterise(worlds.load(args.save), args.resolution)
        grid.write(args.output)
        print(
            f"wrote {args.output}: {grid.spec.rows} x {grid.spec.cols} cells "
            f"of {grid.resolution_m:g} m"
        )
        return 0
    if args.describe is not None:
        world = worlds.load(args.describe)
        grid = _rasterise(world, args.resolution)
        info = world.describe()
        rows = [
            ("world", str(info["name"])),
            ("description", str(info.get("description", ""))),
            ("size", f"{grid.spec.width_m:.2f} x {grid.spec.height_m:.2f} m"),
            ("grid", f"{grid.spec.cols} x {grid.spec.rows} cells (cols x rows)"),
            ("resolution", f"{grid.resolution_m:g} m"),
            (
                "free area",
                f"{grid.free_area_m2:.2f} m² (grid), "
                f"{float(info['free_area_m2']):.2f} m² (geometry)",
            ),
            ("occupied cells", f"{int(grid.occupied.sum())}"),
            ("unknown cells", f"{int(grid.unknown_cells.sum())}"),
            ("start pose", "x {:.2f} m, y {:.2f} m, theta {:.3f} rad".format(*info["start"])),
        ]
        rows += _difficulty_rows(world, grid)
        width = max(len(k) for k, _ in rows)
        for key, value in rows:
            print(f"{key:<{width}}  {value}")
        return 0
    for name in worlds.names():
        print(f"{name:<10}  {worlds.get(name).description}")
    return 0


def _fmt(value: object, digits: int = 4) -> str:
    if value is None:
        return "n/a"
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def _score_rows(d: dict) -> list[tuple[str, str]]:  # type: ignore[type-arg]
    """The text lines of ``mapbench score`` for one ``ScoreResult.to_dict()``."""
    pa = d["path_analysis"]
    return [
        ("cross correlation", _fmt(d["cross_correlation"])),
        ("map score", f"{_fmt(d['map_score'], 2)} (worst map {_fmt(d['map_score_worst'], 2)})"),
        ("map score, normalised", _fmt(d["map_score_normalised"])),
        (
            "map score skill",
            f"{_fmt(d['map_score_skill'])} (blank map {_fmt(d['map_score_blank'], 2)})",
        ),
        (
            "occupied map score",
            f"{_fmt(d['occupied_map_score'], 2)} "
            f"(worst map {_fmt(d['occupied_map_score_worst'], 2)})",
        ),
        ("occupied map score, normalised", _fmt(d["occupied_map_score_normalised"])),
        ("path endpoints", _fmt(pa["endpoints"])),
        (
            "pairs failed (false negatives)",
            f"{pa['failed_pairs']} of {pa['pairs']} (rate {_fmt(pa['false_negative_rate'], 3)})",
        ),
        ("path length ratio, mean", _fmt(pa["path_length_ratio_mean"], 3)),
        (
            "edges colliding (false positives)",
            f"{pa['colliding_edges']} of {pa['edges']} "
            f"(rate {_fmt(pa['false_positive_rate'], 3)}, by length "
            f"{_fmt(pa['false_positive_length_rate'], 3)})",
        ),
        (
            "cells breaching (false positives)",
            f"{pa['breaching_cells']} of {pa['traversable_cells']} traversable "
            f"(rate {_fmt(pa['breach_rate'], 3)})",
        ),
        (
            "walls crossed",
            f"{pa['crossed_wall_cells']} of {pa['wall_cells']} cells "
            f"(rate {_fmt(pa['wall_crossing_rate'], 3)})",
        ),
    ]


#: The columns of ``mapbench score --baselines``: (heading, key of ScoreResult.to_dict(), or
#: of its path analysis).
_BASELINE_COLUMNS = (
    ("CC", "cross_correlation"),
    ("NMS", "map_score_normalised"),
    ("skill", "map_score_skill"),
    ("FN", "false_negative_rate"),
    ("FP", "false_positive_rate"),
    ("breach", "breach_rate"),
    ("walls crossed", "wall_crossing_rate"),
)


def _baseline_table(named: dict) -> list[str]:  # type: ignore[type-arg]
    """``name -> ScoreResult.to_dict()`` as a text table, one line per map."""
    head = ["map", *(h for h, _ in _BASELINE_COLUMNS)]
    lines = []
    for name, d in named.items():
        pa = d["path_analysis"]
        lines.append([name, *(_fmt(d.get(k, pa.get(k)), 3) for _, k in _BASELINE_COLUMNS)])
    widths = [max(len(x) for x in col) for col in zip(head, *lines, strict=True)]
    out = ["  ".join(h.ljust(w) for h, w in zip(head, widths, strict=True))]
    out += ["  ".join(c.ljust(w) for c, w in zip(cells, widths, strict=True)) for cells in lines]
    return [line.rstrip() for line in out]


def _cmd_score(args: argparse.Namespace) -> int:
    import json
    import warnings

    from mapbench import worlds
    from mapbench.mapfiles import read_map
    from mapbench.metrics import MetricWarning, baselines, score

    if args.plot is not None:
        if args.generated is None:
            raise MapbenchError("--plot needs a GENERATED map")
        from matplotlib.backend_bases import FigureCanvasBase

        suffix = args.plot.suffix.lower().lstrip(".")
        if suffix not in FigureCanvasBase.get_supported_filetypes():
            raise MapbenchError(
                f"--plot {args.plot}: unknown figure format {suffix!r}; use .png, .pdf or .svg"
            )
    # The API's conversion to an ideal map, so that `score(worlds.ideal_map(IDEAL), ...)`
    # gives the figures printed here.
    ideal = worlds.ideal_map(args.ideal)
    settings = {
        "robot_radius_m": args.robot_radius,
        "detect_range_m": args.detect_range,
        "min_branch_m": args.min_branch,
        "unknown_traversable": args.unknown_traversable,
        "start": tuple(args.start) if args.start else None,
    }
    d = None
    notes: list[str] = []
    if args.generated is not None:
        generated = _read_generated_map(args, read_map)
        # An undefined figure (NaN) is said once, as a note beside the figures, not as a
        # Python warning with its source line.
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", MetricWarning)
            result = score(ideal, generated, align=args.align, **settings)
        notes = list(dict.fromkeys(str(w.message) for w in caught))
        if args.plot is not None:
            from mapbench.report.figures import save_score_figure

            save_score_figure(ideal, result, args.plot)
        d = result.to_dict()
        d["undefined"] = notes
    base = None
    if args.baselines:
        base = {k: r.to_dict() for k, r in baselines(ideal, **settings).items()}
    if args.json:
        out = d if d is not None else {}
        if base is not None:
            out["baselines"] = {
                k: {m: v for m, v in b.items() if m != "settings"} for k, b in base.items()
            }
        print(json.dumps(out, indent=2, sort_keys=True, allow_nan=False))
        return 0
    rows = [] if d is None else _score_rows(d)
    if d is not None and "alignment" in d:
        a = d["alignment"]
        rows.append(
            (
                "alignment",
                f"x {a['x_m']:.3f} m, y {a['y_m']:.3f} m, yaw "
                f"{a['yaw_rad']:.4f} rad; residual {a['residual_m']:.3f} m, "
                f"inliers {a['inlier_fraction']:.0%}",
            )
        )
    rows += [("undefined", note) for note in notes]
    if args.plot is not None:
        rows.append(("figure", str(args.plot)))
    width = max((len(k) for k, _ in rows), default=0)
    for key, value in rows:
        print(f"{key:<{width}}  {value}")
    if base is not None:
        if rows:
            print()
        print("what a map that knows nothing scores (mapbench.metrics.baselines):")
        named = ({"this map": d} if d is not None else {}) | base
        for line in _baseline_table(named):
            print(f"  {line}")
    return 0


def _progress(description: str):  # type: ignore[no-untyped-def]
    """A rich progress bar on stderr (silent when stderr is not a terminal)."""
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    return Progress(
        TextColumn(description),
        BarColumn(),
        TextColumn("{task.completed}/{task.total}"),
        TimeRemainingColumn(),
        console=Console(stderr=True),
        transient=True,
    )


def _cmd_simulate(args: argparse.Namespace) -> int:
    from mapbench.logs import PIONEER_3DX
    from mapbench.logs.carmen import write_carmen
    from mapbench.sim import OdometryNoise, simulate

    if args.robot != "pioneer3dx":
        raise MapbenchError(f"unknown robot {args.robot!r}; known: pioneer3dx")
    noise = OdometryNoise.parse(args.odometry_noise) if args.odometry_noise else None
    with _progress("simulating") as bar:
        task = bar.add_task("simulate", total=None)

        def report(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        log = simulate(
            args.world,
            rig=PIONEER_3DX,
            seed=args.seed,
            duration_s=args.duration,
            resolution_m=args.resolution,
            odometry_noise=noise,
            progress=report,
        )
    write_carmen(log, args.output)
    s = log.summary()
    print(
        f"wrote {args.output}: {s['steps']} steps, {s['duration_s']:.1f} s, "
        f"{s['transducers']} {s['sensor_kind']}s, no echo {s['no_echo_share']:.1%}, "
        f"multipath {s['kind_shares']['multipath']:.1%}"
    )
    return 0


def _read_generated_map(args: argparse.Namespace, read_map):  # type: ignore[no-untyped-def]
    """The generated map of ``score``: a map file (``read_map``), or the OccupancyGrid of a
    ROS bag (``--topic``, ``--at``)."""
    from mapbench.logs.bagmap import read_bag_map
    from mapbench.logs.formats import is_bag

    if is_bag(args.generated):
        return read_bag_map(args.generated, topic=args.topic, at_s=args.at)
    if args.topic is not None or args.at is not None:
        raise MapbenchError(
            f"--topic and --at are for ROS bags (.bag, .mcap, .db3, a bag folder), "
            f"not {args.generated}"
        )
    return read_map(args.generated)


def _add_bag_map_arguments(sc: argparse.ArgumentParser) -> None:
    sc.add_argument(
        "--topic",
        metavar="TOPIC",
        help="a bag's nav_msgs/OccupancyGrid topic (default: its only one, or /map)",
    )
    sc.add_argument(
        "--at",
        type=float,
        metavar="TIME",
        help="score the bag's last map stamped at or before TIME [s] (default: its last map)",
    )


def _read_log_args(args: argparse.Namespace, *, strict: bool = False):  # type: ignore[no-untyped-def]
    """The log of ``log info`` and ``build`` with their common options; with ``strict``,
    backward timestamps are refused (unless sorted) and malformed lines raise."""
    from mapbench.logs import read_log

    order = "time" if args.sort else "refuse" if strict else "file"
    return read_log(
        args.log,
        format=args.format,
        strict=strict,
        order=order,
        max_bytes=args.max_bytes,
        poses_path=args.udacity_poses,
    )


_FORMAT_NOTES = {
    "radish-corrected": "true poses: the corrected poses; odometry: rebuilt from ODOM",
    "carmen": "",
    "udacity-sonar": "true poses and odometry: the poses file",
}


def _cmd_log(args: argparse.Namespace) -> int:
    import json

    from mapbench.logs import findings

    log = _read_log_args(args, strict=args.strict)
    found = findings(log)
    if args.strict and found:
        listed = "; ".join(f.text for f in found)
        raise MapbenchError(f"{args.log}: {len(found)} findings (--strict): {listed}")
    s = log.summary()
    fmt = str(log.meta.get("format", "unknown"))
    if args.json:
        s["findings"] = [{"key": f.key, "count": f.count, "text": f.text} for f in found]
        print(json.dumps(s, indent=2, sort_keys=True))
        return 0
    shares = ", ".join(f"{k} {v:.1%}" for k, v in s["kind_shares"].items() if v)
    note = _FORMAT_NOTES.get(fmt, "")
    rows = [
        ("log", str(args.log)),
        ("format", f"{fmt} ({note})" if note else fmt),
        ("steps", str(s["steps"])),
        ("duration", f"{s['duration_s']:.1f} s"),
        ("sensors", f"{s['transducers']} x {s['sensor_kind']} ({s['rig']})"),
        ("true poses", "yes" if s["has_true_poses"] else "no"),
        ("no echo", f"{s['no_echo_share']:.1%} of readings"),
        ("reading kinds", shares or "unknown"),
        ("findings", str(len(found)) if found else "none"),
    ]
    width = max(len(k) for k, _ in rows)
    for key, value in rows:
        print(f"{key:<{width}}  {value}")
    for f in found:
        print(f"  - {f.text}")
    return 0


def _cmd_paradigms(args: argparse.Namespace) -> int:
    from mapbench.builders.build import paradigm_table

    print(paradigm_table())
    return 0


def _cmd_build(args: argparse.Namespace) -> int:
    from mapbench.builders.build import build_map, parse_params
    from mapbench.logs import findings

    params = parse_params(args.param or [])
    log = _read_log_args(args)
    if args.pose == "true" and log.true_poses is None:
        hint = (
            " (a Radish corrected log whose FLASER lines keep the raw odometry: --format radish)"
            if log.meta.get("reading_type") == "FLASER"
            else ""
        )
        raise MapbenchError(
            f"{args.log}: the log has no true poses{hint}; build with --pose odometry"
        )
    with _progress(f"building {args.paradigm}") as bar:
        task = bar.add_task("build", total=log.steps)

        def report(done: int, total: int) -> None:
            bar.update(task, completed=done, total=total)

        grid = build_map(
            log,
            args.paradigm,
            resolution_m=args.resolution,
            pose=args.pose,
            params=params,
            progress=report,
        )
    grid.write(args.output)
    what = args.pose
    if log.meta.get("format") == "radish-corrected":
        what = "corrected" if args.pose == "true" else "raw odometry"
    print(
        f"wrote {args.output}: {grid.spec.rows} x {grid.spec.cols} cells of "
        f"{grid.resolution_m:g} m, {args.paradigm} on {log.steps} steps ({what} poses)"
    )
    for f in findings(log):
        print(f"  note: {f.text}", file=sys.stderr)
    return 0


def _add_log_reading_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``log info`` and ``build`` that say how to read the log."""
    from mapbench.logs import FORMATS
    from mapbench.logs.core import MAX_LOG_BYTES

    p.add_argument(
        "--format",
        choices=FORMATS,
        default="auto",
        help="the log's format (default auto: bags by name, Udacity rows by content, "
        "Radish corrected logs by their FLASER lines, else CARMEN)",
    )
    p.add_argument(
        "--sort",
        action="store_true",
        help="sort readings whose timestamps run backwards by time (default: keep the "
        "file's order, raising each backward timestamp to the one before)",
    )
    p.add_argument(
        "--max-bytes",
        type=int,
        default=MAX_LOG_BYTES,
        metavar="N",
        help=f"most bytes of log text to read, decompressed (default {MAX_LOG_BYTES})",
    )
    p.add_argument(
        "--udacity-poses",
        type=Path,
        metavar="FILE",
        help="the poses file of a Udacity measurement file (default: the name with "
        "'poses' for 'measurement')",
    )


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="mapbench",
        description="Benchmark occupancy-grid map building: worlds, simulation, paradigms, scores.",
    )
    p.add_argument("--version", action="version", version=f"mapbench {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    w = sub.add_parser("worlds", help="list, describe or save the built-in worlds")
    g = w.add_mutually_exclusive_group()
    g.add_argument(
        "--describe",
        metavar="NAME|FILE",
        help="print size, resolution, free area and difficulty figures",
    )
    g.add_argument("--save", metavar="NAME|FILE", help="write the ideal map (with -o)")
    w.add_argument("-o", "--output", type=Path, help="output map file (.yaml or .npz)")
    w.add_argument(
        "--resolution",
        type=float,
        default=None,
        metavar="M",
        help="cell size [m] (default: 0.05 for built-in worlds, the file's own for map files)",
    )
    w.set_defaults(func=_cmd_worlds)

    sc = sub.add_parser("score", help="score a generated map against the ideal map")
    sc.add_argument(
        "ideal",
        metavar="IDEAL",
        help="ideal map file (.yaml/.npz; thresholded at 0.5 into free, unknown and occupied, "
        "as mapbench.worlds.ideal_map reads it) or world name",
    )
    sc.add_argument(
        "generated",
        metavar="GENERATED",
        type=Path,
        nargs="?",
        help="generated map file (.yaml/.npz) or a ROS 1/2 bag with a nav_msgs/OccupancyGrid "
        "(may be left out with --baselines)",
    )
    sc.add_argument("--align", action="store_true", help="estimate an SE(2) alignment first")
    sc.add_argument(
        "--baselines",
        action="store_true",
        help="also score the trivial maps (blank, all free, walls only, ...) of the ideal",
    )
    sc.add_argument(
        "--robot-radius",
        type=float,
        default=0.26,
        metavar="M",
        help="robot radius [m] (default 0.26)",
    )
    sc.add_argument(
        "--detect-range",
        type=float,
        default=5.0,
        metavar="M",
        help="sensor range for the worst map [m] (default 5)",
    )
    sc.add_argument(
        "--min-branch",
        type=float,
        default=0.5,
        metavar="M",
        help="prune Voronoi spurs shorter than this [m] (default 0.5)",
    )
    sc.add_argument(
        "--unknown-traversable",
        action="store_true",
        help="unknown cells of the generated map count as traversable",
    )
    sc.add_argument(
        "--start",
        type=float,
        nargs=2,
        metavar=("X", "Y"),
        help="start position [m]: the reachable space is its component",
    )
    sc.add_argument("--json", action="store_true", help="print one JSON object")
    sc.add_argument("--plot", type=Path, metavar="OUT.png", help="write a figure")
    _add_bag_map_arguments(sc)
    sc.set_defaults(func=_cmd_score)

    sim = sub.add_parser("simulate", help="simulate a sonar robot run in a world")
    sim.add_argument("world", metavar="WORLD", help="world name or map file")
    sim.add_argument("--robot", default="pioneer3dx", help="robot (default pioneer3dx)")
    sim.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    how = sim.add_mutually_exclusive_group()
    how.add_argument(
        "--duration",
        type=float,
        metavar="S",
        help="run length [s] (default: one tour of the Voronoi graph)",
    )
    how.add_argument(
        "--tour", action="store_true", help="drive the Voronoi tour (the default; kept for scripts)"
    )
    sim.add_argument("--resolution", type=float, metavar="M", help="simulation grid [m]")
    sim.add_argument(
        "--odometry-noise",
        metavar="A1,A2,A3,A4",
        help="odometry motion model noise (default 0.002,0.001,0.002,0.0005)",
    )
    sim.add_argument("-o", "--output", type=Path, required=True, help="CARMEN log (.log[.gz])")
    sim.set_defaults(func=_cmd_simulate)

    par = sub.add_parser("paradigms", help="list the map-building paradigms and their parameters")
    par.set_defaults(func=_cmd_paradigms)

    bd = sub.add_parser("build", help="build a map from a sensor log")
    bd.add_argument(
        "paradigm", metavar="PARADIGM", help="a preset (see `mapbench paradigms`) or module:Class"
    )
    bd.add_argument(
        "log",
        type=Path,
        metavar="LOG",
        help="sensor log: CARMEN or Radish (.log[.gz]), Udacity measurements, ROS bag",
    )
    bd.add_argument("-o", "--output", type=Path, required=True, help="map file (.yaml or .npz)")
    bd.add_argument(
        "--pose",
        choices=("true", "odometry"),
        default="true",
        help="which poses to build with (default true: the ground truth, or a Radish log's "
        "corrected poses; odometry: the odometry, a Radish log's raw odometry)",
    )
    bd.add_argument(
        "--resolution", type=float, default=0.05, metavar="M", help="cell size [m] (default 0.05)"
    )
    bd.add_argument(
        "--param", action="append", metavar="KEY=VALUE", help="a paradigm parameter (repeatable)"
    )
    _add_log_reading_arguments(bd)
    bd.set_defaults(func=_cmd_build)

    from mapbench.bench.cli_run import add_parsers as add_run_parsers
    from mapbench.report.page import add_parser as add_report_parser

    add_run_parsers(sub)
    add_report_parser(sub)

    from mapbench.localise.cli import add_parser as add_localise_parser

    add_localise_parser(sub)

    from mapbench.pursuit.cli import add_parser as add_pursue_parser

    add_pursue_parser(sub)

    lg = sub.add_parser("log", help="inspect sensor logs")
    lsub = lg.add_subparsers(dest="log_command", required=True, metavar="ACTION")
    info = lsub.add_parser(
        "info", help="format, steps, duration, sensors, reading kinds, findings (with counts)"
    )
    info.add_argument("log", type=Path, metavar="LOG")
    info.add_argument("--json", action="store_true", help="print one JSON object")
    info.add_argument(
        "--strict",
        action="store_true",
        help="make findings fatal: malformed lines, backward timestamps (unless --sort), "
        "anything skipped",
    )
    _add_log_reading_arguments(info)
    info.set_defaults(func=_cmd_log)
    return p


#: The exit status of a process killed by SIGPIPE (128 + 13), as the shell reports it.
EXIT_PIPE = 141


def _stdout_closed() -> int:
    """The reader of stdout went away (``mapbench suite show | head -1``): end quietly, with
    no message and the status a Unix tool killed by SIGPIPE has, so that ``set -o pipefail``
    sees it as it sees ``cat``. stdout is pointed at the null device first: Python's own
    flush of the unwritten rest at exit would otherwise fail again and print a warning."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(devnull, sys.stdout.fileno())
        finally:
            os.close(devnull)
    except (OSError, ValueError, AttributeError):
        pass  # stdout is not a file descriptor (replaced in-process): nothing is flushed at exit
    return EXIT_PIPE


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the process exit code."""
    parser = _parser()
    args = parser.parse_args(argv)
    if args.func is _cmd_score and args.generated is None and not args.baselines:
        parser.error("score: the following arguments are required: GENERATED (or --baselines)")
    try:
        code = int(args.func(args))
        sys.stdout.flush()  # a closed pipe shows here, not as a warning at interpreter exit
        return code
    except BrokenPipeError:
        return _stdout_closed()
    except MapbenchError as e:
        print(f"mapbench: error: {e}", file=sys.stderr)
        return 1
    except OSError as e:
        # Files that cannot be opened or written: the OS message names the file.
        print(f"mapbench: error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        # Ctrl-C: one line and the shell's code for SIGINT (128 + 2). What was written stays
        # (`run` records each finished run in its own transaction, so it resumes from them).
        print("mapbench: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
