"""Worlds: the built-in vector worlds, map files used as worlds, and their ideal maps.

>>> from mapbench import worlds
>>> worlds.names()
['cluttered', 'corridor', 'loop', 'maze', 'office', 'star']
>>> grid = worlds.ideal_map("star", 0.1)
>>> grid.is_trinary, grid.shape
(True, (123, 128))
"""

from __future__ import annotations

import os

from mapbench import checks
from mapbench.errors import InvalidInputError
from mapbench.grid import OccupancyGrid
from mapbench.worlds.builtin import BUILTIN
from mapbench.worlds.geometry import DEFAULT_RESOLUTION_M, Corner, MapWorld, World

__all__ = [
    "DEFAULT_RESOLUTION_M",
    "MAP_SUFFIXES",
    "Corner",
    "MapWorld",
    "World",
    "get",
    "ideal_map",
    "load",
    "names",
]

#: File name endings that :func:`load` reads as a map file rather than a world's name.
MAP_SUFFIXES = (".yaml", ".yml", ".npz")


def names() -> list[str]:
    """The built-in worlds' names, sorted."""
    return sorted(BUILTIN)


def get(name: str) -> World:
    """The built-in world called ``name``.

    Raises
    ------
    InvalidInputError
        For an unknown name; the message lists the known ones.
    """
    try:
        make = BUILTIN[name]
    except (KeyError, TypeError):
        raise InvalidInputError(
            f"unknown world {checks.short(name)}; the built-in worlds are {', '.join(names())} "
            f"(or give a map file ending in {', '.join(MAP_SUFFIXES)})"
        ) from None
    return make()


def load(name_or_path: str | os.PathLike[str]) -> World | MapWorld:
    """A built-in world by name, or a map file (``.yaml``, ``.yml``, ``.npz``) as a world."""
    text = os.fspath(name_or_path)
    if text.lower().endswith(MAP_SUFFIXES):
        return MapWorld.from_file(name_or_path)
    if not isinstance(name_or_path, str):
        raise InvalidInputError(
            f"{text}: not a map file (expected a name ending in {', '.join(MAP_SUFFIXES)})"
        )
    return get(text)


def ideal_map(
    name_or_path: str | os.PathLike[str], resolution_m: float | None = None
) -> OccupancyGrid:
    """The ideal map of a built-in world or a map file: only 0 (free), 0.5 (unknown) and 1
    (occupied), as the metrics require (:func:`mapbench.metrics.check_ideal`).

    A map file is read (:func:`mapbench.read_map`) and thresholded at 0.5
    (:meth:`OccupancyGrid.trinary() <mapbench.grid.OccupancyGrid.trinary>`): its walls are the
    cells above 0.5, its free space the cells below. This is the conversion ``mapbench score
    IDEAL GENERATED`` makes of IDEAL, so ``score(ideal_map(IDEAL), read_map(GENERATED))`` gives
    the figures it prints.

    ``resolution_m`` [m] defaults to :data:`DEFAULT_RESOLUTION_M` (0.05) for a built-in world
    and to the file's own resolution for a map file (which accepts only whole multiples of it).
    """
    world = load(name_or_path)
    if resolution_m is None:
        return world.rasterise()
    return world.rasterise(resolution_m)
