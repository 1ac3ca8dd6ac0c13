"""What a map that knows nothing scores: the trivial maps of an ideal map and their scores.

A score means little without its floor. These maps take no sensing at all (blank, all free, all
occupied, the walls alone) or are the ideal map off by one cell (dilated, eroded); every real
map should rank above the first four, and a good one near the last two. The report shows them
as rows of every world's table, and ``mapbench score --baselines`` prints them.
"""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING, Any

import numpy as np

from mapbench.grid import UNKNOWN, OccupancyGrid
from mapbench.metrics.common import MetricWarning, check_ideal

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from mapbench.metrics.prepared import IdealAnalysis
    from mapbench.metrics.score import ScoreResult

__all__ = ["BASELINES", "baselines", "trivial_maps"]

#: The trivial maps, by name, with what each is.
BASELINES: dict[str, str] = {
    "blank": "every cell unknown (0.5): no sensing at all",
    "all_free": "every cell free (0): no obstacle anywhere",
    "all_occupied": "every cell occupied (1)",
    "walls_only": "the ideal's occupied cells, every other cell unknown",
    "ideal_dilated": "the ideal with its walls grown by one cell (8-neighbourhood)",
    "ideal_eroded": "the ideal with its walls thinned by one cell where they face free space",
}


def _grow(mask: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """``mask`` dilated by the 3 x 3 square: cells with a True cell among their 8 neighbours
    or themselves (what ``scipy.ndimage.binary_dilation(mask, np.ones((3, 3)))`` gives)."""
    out = mask.copy()
    rows, cols = mask.shape
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            if dr == dc == 0:
                continue
            dst = out[max(dr, 0) : rows + min(dr, 0), max(dc, 0) : cols + min(dc, 0)]
            src = mask[max(-dr, 0) : rows + min(-dr, 0), max(-dc, 0) : cols + min(-dc, 0)]
            np.logical_or(dst, src, out=dst)
    return out


def trivial_maps(ideal: OccupancyGrid) -> dict[str, OccupancyGrid]:
    """The maps of :data:`BASELINES` for this ideal map, on its grid.

    Examples
    --------
    >>> from mapbench import GridSpec, OccupancyGrid
    >>> import numpy as np
    >>> d = np.ones((5, 6), np.float32); d[2, 2:4] = 0     # a 2-cell room in 2-cell-thick walls
    >>> maps = trivial_maps(OccupancyGrid(d, GridSpec(0.1)))
    >>> int(maps["ideal_dilated"].occupied.sum())        # the room is filled
    30
    >>> int(maps["ideal_eroded"].occupied.sum())         # 30 - 2 free - the 10 walls around
    18

    Raises
    ------
    InvalidInputError
        ``ideal`` is not an ideal map (:func:`~mapbench.metrics.check_ideal`).
    """
    return _trivial_maps(check_ideal(ideal))


def _trivial_maps(ideal: OccupancyGrid) -> dict[str, OccupancyGrid]:
    d = ideal.data
    spec = ideal.spec
    occ = ideal.occupied
    walls = np.where(occ, np.float32(1.0), np.float32(UNKNOWN))
    dilated = d.copy()
    dilated[_grow(occ)] = 1.0
    eroded = d.copy()
    eroded[occ & _grow(ideal.free)] = 0.0
    return {
        "blank": OccupancyGrid(np.full(d.shape, UNKNOWN, np.float32), spec),
        "all_free": OccupancyGrid(np.zeros(d.shape, np.float32), spec),
        "all_occupied": OccupancyGrid(np.ones(d.shape, np.float32), spec),
        "walls_only": OccupancyGrid(walls, spec),
        "ideal_dilated": OccupancyGrid(dilated, spec),
        "ideal_eroded": OccupancyGrid(eroded, spec),
    }


def baselines(ideal: OccupancyGrid | IdealAnalysis, **settings: Any) -> dict[str, ScoreResult]:
    """Every trivial map of :func:`trivial_maps` scored against the ideal.

    Parameters
    ----------
    ideal : OccupancyGrid or IdealAnalysis
        The ideal map (only 0, 0.5 and 1: :func:`~mapbench.metrics.check_ideal`), or its
        analysis (:func:`mapbench.metrics.prepare`); a map is analysed once for all the
        trivial maps.
    **settings
        The settings of :func:`mapbench.metrics.score` (``robot_radius_m``,
        ``detect_range_m``, ...), so that the baselines are scored as the maps they are shown
        beside; ``align`` is refused (the trivial maps are in the ideal's frame).

    Returns
    -------
    dict of str to ScoreResult
        In the order of :data:`BASELINES`. Undefined figures are NaN, as :func:`score` makes
        them (the blank map has no Voronoi graph, a constant map no cross correlation); their
        :class:`~mapbench.metrics.MetricWarning` is not repeated here: for these maps it is the
        expected answer.
    """
    from mapbench.errors import InvalidInputError
    from mapbench.metrics.prepared import IDEAL_SETTINGS, IdealAnalysis, prepare
    from mapbench.metrics.score import score

    if settings.get("align"):
        raise InvalidInputError("baselines are in the ideal map's frame: align must be False")
    if not isinstance(ideal, IdealAnalysis):
        ideal = prepare(
            ideal,
            max_path_sources=0,
            **{k: v for k, v in settings.items() if k in IDEAL_SETTINGS and v is not None},
        )
    out = {}
    for name, grid in _trivial_maps(ideal.ideal).items():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", MetricWarning)
            out[name] = score(ideal, grid, **settings)
    return out
