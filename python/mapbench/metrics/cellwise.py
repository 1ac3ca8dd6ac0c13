"""Cell-by-cell metrics: Baron's cross correlation and Martin & Moravec's map score."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from mapbench.errors import MapbenchError
from mapbench.grid import UNKNOWN, OccupancyGrid
from mapbench.kernels import seen_from
from mapbench.metrics.common import (
    ROBOT_RADIUS_M,
    Reachable,
    _reachable_space,
    check_ideal,
    check_length,
    on_ideal_grid,
    warn_undefined,
)

if TYPE_CHECKING:
    from collections.abc import Callable

    from numpy.typing import NDArray

__all__ = [
    "MapScore",
    "cross_correlation",
    "map_score",
    "occupied_map_score",
    "worst_map",
]

#: Default detection range [m]: the Pioneer's sonar maximum range.
DETECT_RANGE_M = 5.0


#: Values summed per call of np.sum in :func:`_pairwise_sum` (a multiple of 8, over 128).
_SUM_BLOCK = 1 << 16


def _pairwise_sum(n: int, values: Callable[[int, int], NDArray[np.float64]]) -> float:
    """``np.sum`` of a float64 sequence of ``n`` values, bit for bit, without the sequence:
    ``values(lo, hi)`` gives values ``lo:hi``. numpy sums a contiguous array by pairwise
    summation, splitting ``n`` values at ``n // 2`` rounded down to a multiple of 8 until at
    most 128 remain; splitting here the same way down to blocks of at most ``_SUM_BLOCK``
    values, each summed by np.sum (the same pairwise sum of that block), gives the same
    additions in the same order, with one block in memory at a time."""

    return 0.0 + _pairwise_part(values, 0, n) if n else 0.0


def _pairwise_part(values: Callable[[int, int], NDArray[np.float64]], lo: int, m: int) -> float:
    # A module-level function, not a recursive closure: that would be a reference cycle
    # keeping ``values`` (and the maps it reads) alive until the next garbage collection.
    if m <= _SUM_BLOCK:
        return float(np.sum(values(lo, lo + m)))
    half = m // 2
    half -= half % 8
    return _pairwise_part(values, lo, half) + _pairwise_part(values, lo + half, m - half)


class _Cells:
    """The float64 values of float32 maps over all cells, or over the cells of a mask (in
    raster order), block by block: what ``a.astype(np.float64)[where]`` holds, without it."""

    def __init__(self, arrays: tuple[NDArray[np.float32], ...], where: NDArray[np.bool_] | None):
        self.flat = [np.ascontiguousarray(a).reshape(-1) for a in arrays]
        self.where = None if where is None else np.ascontiguousarray(where).reshape(-1)
        if self.where is None:
            self.n = self.flat[0].size
        else:
            # Where each block of _SUM_BLOCK cells starts in the sequence of masked values.
            # (np.add.reduceat would first cast the whole mask to int64.)
            w = self.where
            counts = [np.count_nonzero(w[k : k + _SUM_BLOCK]) for k in range(0, w.size, _SUM_BLOCK)]
            self.starts = np.concatenate([[0], np.cumsum(counts, dtype=np.int64)])
            self.n = int(self.starts[-1])

    def get(self, lo: int, hi: int) -> tuple[NDArray[np.float64], ...]:
        """Values ``lo:hi`` of each array as float64."""
        if self.where is None:
            return tuple(a[lo:hi].astype(np.float64) for a in self.flat)
        b0 = int(np.searchsorted(self.starts, lo, side="right")) - 1
        b1 = int(np.searchsorted(self.starts, hi, side="left"))
        c0, c1 = b0 * _SUM_BLOCK, b1 * _SUM_BLOCK
        w = self.where[c0:c1]
        skip = lo - int(self.starts[b0])
        return tuple(a[c0:c1][w][skip : skip + hi - lo].astype(np.float64) for a in self.flat)


def _mean_std(cells: _Cells, k: int) -> tuple[float, float]:
    """``x.mean()`` and ``x.std()`` of the ``k``-th array of ``cells``, as numpy computes them
    (std: the mean of the squared deviations from the mean, then its square root)."""
    n = cells.n
    mean = _pairwise_sum(n, lambda lo, hi: cells.get(lo, hi)[k]) / n

    def sq_dev(lo: int, hi: int) -> NDArray[np.float64]:
        x = cells.get(lo, hi)[k] - mean
        return np.multiply(x, x, out=x)

    return mean, math.sqrt(_pairwise_sum(n, sq_dev) / n)


def cross_correlation(
    ideal: OccupancyGrid, generated: OccupancyGrid, *, known_only: bool = False
) -> float:
    """Baron's cross correlation of a generated map with the ideal one.

    ``C = (<I G> - <I><G>) / (s(I) s(G))`` over the cells of the ideal grid, where ``<.>`` is the
    mean and ``s`` the (population) standard deviation: the Pearson correlation of the two
    maps' cell values, 1 for a perfect map.

    Parameters
    ----------
    ideal, generated : OccupancyGrid
        The ideal map holds only 0, 0.5 and 1 (:func:`~mapbench.metrics.check_ideal`); the
        generated map is put on the ideal grid first (:func:`on_ideal_grid`).
    known_only : bool, optional
        Only the cells that are known (not 0.5) in the ideal map.

    Returns
    -------
    float
        In [-1, 1]; NaN, with a :class:`MetricWarning`, when either map is constant over the
        cells compared.

    References
    ----------
    .. [1] R. J. Baron, "Mechanisms of human facial recognition", International Journal of
       Man-Machine Studies 15(2) (1981) 137-178 (cross correlation as a match score).
    .. [2] J. Collins et al., "Developing a Benchmarking Framework for Map Building Paradigms",
       University of Limerick (its use for occupancy maps).

    Examples
    --------
    >>> from mapbench import GridSpec, OccupancyGrid
    >>> ideal = OccupancyGrid([[0.0, 1.0], [0.0, 1.0]], GridSpec(0.1))
    >>> cross_correlation(ideal, ideal)
    1.0
    """
    check_ideal(ideal)
    gen = on_ideal_grid(ideal, generated)
    return correlate(ideal, gen, known_only, ideal_statistics(ideal, known_only=known_only))


def ideal_statistics(ideal: OccupancyGrid, *, known_only: bool) -> tuple[int, float, float]:
    """``(n, mean, std)`` of the ideal map's cells that :func:`cross_correlation` compares, as
    it computes them (what :func:`mapbench.metrics.prepare` keeps)."""
    cells = _Cells((ideal.data,), (ideal.data != 0.5) if known_only else None)
    if cells.n == 0:
        return 0, math.nan, math.nan
    return (cells.n, *_mean_std(cells, 0))


def correlate(
    ideal: OccupancyGrid,
    gen: OccupancyGrid,
    known_only: bool,
    stats: tuple[int, float, float],
) -> float:
    """:func:`cross_correlation` of ``gen`` (on the ideal grid) with the ideal's
    :func:`ideal_statistics` ``stats`` given."""
    # The sums numpy would take over float64 copies of the maps, taken block by block.
    cells = _Cells((ideal.data, gen.data), (ideal.data != 0.5) if known_only else None)
    n, mi, si = stats
    if n == 0:
        return warn_undefined("cross correlation is undefined: no cell to compare")
    mg, sg = _mean_std(cells, 1)
    if si == 0.0 or sg == 0.0:
        which = "ideal" if si == 0.0 else "generated"
        return warn_undefined(f"cross correlation is undefined: the {which} map is constant")

    def product(lo: int, hi: int) -> NDArray[np.float64]:
        i, g = cells.get(lo, hi)
        return np.multiply(i, g, out=i)

    mig = _pairwise_sum(n, product) / n
    c = float((mig - mi * mg) / (si * sg))
    return min(1.0, max(-1.0, c))


def worst_map(
    ideal: OccupancyGrid,
    *,
    robot_radius_m: float = ROBOT_RADIUS_M,
    detect_range_m: float = DETECT_RANGE_M,
    start: tuple[float, ...] | None = None,
    reachable: Reachable | None = None,
) -> OccupancyGrid:
    """The worst map W of Martin & Moravec's map score, for this ideal map.

    A copy of the ideal in which the cells a robot could reach and sense are made as wrong as
    they can be: the cells of the reachable space R and of the free component holding it become
    1; an occupied or unknown cell becomes 0 when it lies within ``detect_range_m`` of a cell of
    R with an unobstructed straight line of sight (blocked only by ideal occupied cells before
    it; see :func:`mapbench.kernels.seen_from`); all other cells keep the ideal value.

    Raises
    ------
    InvalidInputError
        ``ideal`` is not an ideal map (:func:`~mapbench.metrics.check_ideal`).
    """
    check_ideal(ideal)
    reach = reachable or _reachable_space(ideal, robot_radius_m=robot_radius_m, start=start)
    return _worst_map(ideal, reach, detect_range_m)


def _worst_map(ideal: OccupancyGrid, reach: Reachable, detect_range_m: float) -> OccupancyGrid:
    """:func:`worst_map` of an ideal map already checked, with its R."""
    rng = check_length(detect_range_m, "detect_range_m")
    seen = seen_from(reach.mask, ideal.occupied, range_m=rng, resolution_m=ideal.resolution_m)
    w = ideal.data.copy()
    w[seen & ~ideal.free] = 0.0
    w[reach.free_component] = 1.0
    return OccupancyGrid(w, ideal.spec)


def _sum_sq(
    a: NDArray[np.float32], b: NDArray[np.float32] | float, where: NDArray[np.bool_] | None
) -> float:
    """``sum((a - b) ** 2)`` over the cells of ``where`` (all when None), ``b`` a map or one
    value for every cell (the blank map's 0.5, without the map in memory)."""
    # np.sum's pairwise summation does not depend on the number of BLAS threads (np.dot does),
    # so scores are bit-identical on any executor; _pairwise_sum takes the same sum of the
    # squared float64 differences block by block.
    constant = isinstance(b, float)
    cells = _Cells((a,) if constant else (a, b), where)

    def sq_diff(lo: int, hi: int) -> NDArray[np.float64]:
        x, *y = cells.get(lo, hi)
        d = np.subtract(x, b if constant else y[0], out=x)
        return np.multiply(d, d, out=d)

    return _pairwise_sum(cells.n, sq_diff)


@dataclass(frozen=True)
class MapScore:
    """A map score and its normalisation.

    Attributes
    ----------
    raw : float
        ``S(I, G)``, the sum of squared differences.
    worst : float
        ``S(I, W)``, the score of the worst map.
    normalised : float
        ``1 - raw / worst``: 1 perfect, 0 as bad as the worst map, negative where worse than
        it in cells the robot cannot see; NaN (with a warning) when ``worst`` is 0.
    blank : float
        ``S(I, U)``, the score of the blank map U (every cell unknown, 0.5): what a map that
        knows nothing scores.
    skill : float
        ``1 - raw / blank``, the map-score skill: 1 perfect, 0 no better than knowing nothing,
        negative worse than that; NaN (with a warning) when ``blank`` is 0.
    worst_map : OccupancyGrid or None
        W itself, when asked for.

    Notes
    -----
    The paper's normalisation is against the worst map W, every cell the robot could see made
    as wrong as it can be. On that scale a map that knows nothing is far from 0: the blank map
    scores 0.7 on the office, above real maps from a wide sonar cone. The skill score is
    normalised against the blank map instead, the no-skill reference of forecast verification
    (a skill score ``1 - S / S_ref``, Murphy 1988), so that 0 means "no better than not mapping
    at all". Both are kept: the paper's figure for comparison with it, the skill to read.

    References
    ----------
    .. [1] A. H. Murphy, "Skill scores based on the mean square error and their relationships
       to the correlation coefficient", Monthly Weather Review 116 (1988) 2417-2424.
    """

    raw: float
    worst: float
    normalised: float
    blank: float = math.nan
    skill: float = math.nan
    worst_map: OccupancyGrid | None = field(default=None, repr=False)

    def to_dict(self) -> dict[str, Any]:
        """``raw``, ``worst``, ``normalised``, ``blank`` and ``skill`` as floats."""
        return {
            "raw": self.raw,
            "worst": self.worst,
            "normalised": self.normalised,
            "blank": self.blank,
            "skill": self.skill,
        }


def _normalise(raw: float, worst: float, what: str) -> float:
    if worst == 0.0:
        return warn_undefined(f"the normalised {what} is undefined: the worst map equals the ideal")
    return 1.0 - raw / worst


def _score(
    ideal: OccupancyGrid,
    generated: OccupancyGrid,
    *,
    occupied_only: bool,
    robot_radius_m: float,
    detect_range_m: float,
    start: tuple[float, ...] | None,
    return_worst: bool,
    reachable: Reachable | None,
    worst: OccupancyGrid | None,
) -> MapScore:
    check_ideal(ideal)
    gen = on_ideal_grid(ideal, generated)
    if worst is None:
        reach = reachable or _reachable_space(ideal, robot_radius_m=robot_radius_m, start=start)
        worst = _worst_map(ideal, reach, detect_range_m)
    worst_s, blank = ideal_sums(ideal, worst, occupied_only=occupied_only)
    return score_against(
        ideal, gen, occupied_only, worst_s, blank, worst_map=worst if return_worst else None
    )


def ideal_sums(
    ideal: OccupancyGrid, worst: OccupancyGrid, *, occupied_only: bool
) -> tuple[float, float]:
    """``(S(I, W), S(I, U))`` of the map score (``occupied_only``: of the occupied-only score),
    the sums that depend on the ideal map alone (what :func:`mapbench.metrics.prepare`
    keeps)."""
    i = ideal.data
    if occupied_only:
        return _sum_sq(i, worst.data, (i > 0.5) | (worst.data > 0.5)), _sum_sq(i, UNKNOWN, i > 0.5)
    return _sum_sq(i, worst.data, None), _sum_sq(i, UNKNOWN, None)


def score_against(
    ideal: OccupancyGrid,
    gen: OccupancyGrid,
    occupied_only: bool,
    worst_s: float,
    blank: float,
    *,
    worst_map: OccupancyGrid | None = None,
) -> MapScore:
    """The :class:`MapScore` of ``gen`` (on the ideal grid) given the ideal's
    :func:`ideal_sums`."""
    i = ideal.data
    if occupied_only:
        raw = _sum_sq(i, gen.data, (i > 0.5) | (gen.data > 0.5))
        what = "occupied map score"
    else:
        raw = _sum_sq(i, gen.data, None)
        what = "map score"
    if not math.isfinite(raw):
        raise MapbenchError(f"the {what} is not finite")
    if blank == 0.0:
        skill = warn_undefined(f"the {what} skill is undefined: the ideal map is all unknown")
    else:
        skill = 1.0 - raw / blank
    return MapScore(
        raw,
        worst_s,
        _normalise(raw, worst_s, what),
        blank=blank,
        skill=skill,
        worst_map=worst_map,
    )


def map_score(
    ideal: OccupancyGrid,
    generated: OccupancyGrid,
    *,
    robot_radius_m: float = ROBOT_RADIUS_M,
    detect_range_m: float = DETECT_RANGE_M,
    start: tuple[float, ...] | None = None,
    return_worst: bool = False,
    reachable: Reachable | None = None,
    worst: OccupancyGrid | None = None,
) -> MapScore:
    """Martin & Moravec's map score and its normalised form.

    ``S(M, N) = sum over cells of (m - n)^2``; ``NMS = 1 - S(I, G) / S(I, W)`` with W the
    :func:`worst_map`; and the skill ``1 - S(I, G) / S(I, U)`` against the blank map U (all
    unknown), 0 for a map that knows nothing (see :class:`MapScore`).

    Parameters
    ----------
    ideal, generated : OccupancyGrid
        The ideal map holds only 0, 0.5 and 1 (:func:`~mapbench.metrics.check_ideal`); the
        generated map is put on the ideal grid first (:func:`on_ideal_grid`).
    robot_radius_m, detect_range_m, start
        Define R and W (see :func:`worst_map`).
    return_worst : bool
        Keep W in the result.
    reachable, worst : optional
        Precomputed R or W for this ideal map (as :func:`mapbench.metrics.score` passes them).

    References
    ----------
    .. [1] M. C. Martin and H. P. Moravec, "Robot Evidence Grids", CMU-RI-TR-96-06, Carnegie
       Mellon University (1996), section on the map score.

    Examples
    --------
    >>> from mapbench import GridSpec, OccupancyGrid
    >>> ideal = OccupancyGrid([[1, 1, 1, 1], [1, 0, 0, 1], [1, 1, 1, 1]], GridSpec(0.1))
    >>> map_score(ideal, ideal, robot_radius_m=0.0).normalised
    1.0
    """
    return _score(
        ideal,
        generated,
        occupied_only=False,
        robot_radius_m=robot_radius_m,
        detect_range_m=detect_range_m,
        start=start,
        return_worst=return_worst,
        reachable=reachable,
        worst=worst,
    )


def occupied_map_score(
    ideal: OccupancyGrid,
    generated: OccupancyGrid,
    *,
    robot_radius_m: float = ROBOT_RADIUS_M,
    detect_range_m: float = DETECT_RANGE_M,
    start: tuple[float, ...] | None = None,
    return_worst: bool = False,
    reachable: Reachable | None = None,
    worst: OccupancyGrid | None = None,
) -> MapScore:
    """The map score over occupied cells only, and its normalised form.

    ``S_occ(M, N) = sum over cells with m > 0.5 or n > 0.5 of (m - n)^2``;
    normalised ``1 - S_occ(I, G) / S_occ(I, W)``, skill ``1 - S_occ(I, G) / S_occ(I, U)``.
    Arguments as :func:`map_score`.

    References
    ----------
    .. [1] M. C. Martin and H. P. Moravec, "Robot Evidence Grids", CMU-RI-TR-96-06 (1996).
    """
    return _score(
        ideal,
        generated,
        occupied_only=True,
        robot_radius_m=robot_radius_m,
        detect_range_m=detect_range_m,
        start=start,
        return_worst=return_worst,
        reachable=reachable,
        worst=worst,
    )
