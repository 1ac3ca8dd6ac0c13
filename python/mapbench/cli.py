"""The ``mapbench`` command: thin subcommands over the library functions.

Every user error (a :class:`~mapbench.errors.MapbenchError`) is printed as one line on stderr
with exit code 1, never a traceback; ``argparse`` usage errors exit 2 as usual.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from mapbench import __version__
from mapbench.errors import MapbenchError

__all__ = ["main"]


def _rasterise(world, resolution_m: float | None):  # type: ignore[no-untyped-def]
    return world.rasterise() if resolution_m is None else world.rasterise(resolution_m)


def _cmd_worlds(args: argparse.Namespace) -> int:
    from mapbench import worlds

    if args.save is not None:
        if args.output is None:
            raise MapbenchError("worlds --save needs -o/--output FILE.yaml (or .npz)")
        grid = _rasterise(worlds.load(args.save), args.resolution)
        grid.write(args.output)
        print(f"wrote {args.output}: {grid.spec.rows} x {grid.spec.cols} cells of {grid.resolution_m:g} m")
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
            ("free area", f"{grid.free_area_m2:.2f} m² (grid), "
             f"{float(info['free_area_m2']):.2f} m² (geometry)"),
            ("occupied cells", f"{int(grid.occupied.sum())}"),
            ("unknown cells", f"{int(grid.unknown_cells.sum())}"),
            ("start pose", "x {:.2f} m, y {:.2f} m, theta {:.3f} rad".format(*info["start"])),
        ]
        width = max(len(k) for k, _ in rows)
        for key, value in rows:
            print(f"{key:<{width}}  {value}")
        return 0
    for name in worlds.names():
        print(f"{name:<10}  {worlds.get(name).description}")
    return 0


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="mapbench",
        description="Benchmark occupancy-grid map building: worlds, simulation, paradigms, scores.",
    )
    p.add_argument("--version", action="version", version=f"mapbench {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    w = sub.add_parser("worlds", help="list, describe or save the built-in worlds")
    g = w.add_mutually_exclusive_group()
    g.add_argument("--describe", metavar="NAME|FILE", help="print size, resolution, free area")
    g.add_argument("--save", metavar="NAME|FILE", help="write the ideal map (with -o)")
    w.add_argument("-o", "--output", type=Path, help="output map file (.yaml or .npz)")
    w.add_argument(
        "--resolution", type=float, default=None, metavar="M",
        help="cell size [m] (default: 0.05 for built-in worlds, the file's own for map files)",
    )
    w.set_defaults(func=_cmd_worlds)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the process exit code."""
    args = _parser().parse_args(argv)
    try:
        return int(args.func(args))
    except MapbenchError as e:
        print(f"mapbench: error: {e}", file=sys.stderr)
        return 1
    except OSError as e:
        # Files that cannot be opened or written: the OS message names the file.
        print(f"mapbench: error: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
