"""All metric families at once: :func:`score`."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from mapbench.errors import InvalidInputError
from mapbench.grid import OccupancyGrid
from mapbench.metrics.align import Alignment, align_to
from mapbench.metrics.cellwise import DETECT_RANGE_M, MapScore, correlate, score_against
from mapbench.metrics.common import (
    ROBOT_RADIUS_M,
    _check_grid,
    check_ideal,
    check_length,
    on_ideal_grid,
)
from mapbench.metrics.paths import DEFAULT_MIN_BRANCH_M, PathAnalysis, generated_side
from mapbench.metrics.prepared import (
    MAX_PATH_SOURCES,
    IdealAnalysis,
    _analyse,
    _settings,
)

#: At most this many failed pairs are listed (:func:`mapbench.metrics.path_analysis`).
MAX_FAILED_LISTED = 100_000

__all__ = ["ScoreResult", "score"]


def _json_float(x: float) -> float | None:
    return None if math.isnan(x) else x


@dataclass(frozen=True)
class ScoreResult:
    """Every metric of a generated map against the ideal, and the settings used.

    Attributes
    ----------
    cross_correlation : float
    map_score, occupied_map_score : MapScore
    path_analysis : PathAnalysis
    settings : dict
        The resolved settings (robot radius, detect range, ...).
    alignment : Alignment or None
        The SE(2) transform applied to the generated map, when aligned.
    generated : OccupancyGrid
        The generated map as scored: aligned and on the ideal grid.
    """

    cross_correlation: float
    map_score: MapScore
    occupied_map_score: MapScore
    path_analysis: PathAnalysis
    settings: dict[str, Any]
    alignment: Alignment | None = None
    generated: OccupancyGrid | None = field(default=None, repr=False)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON values; NaN becomes ``None``."""
        out: dict[str, Any] = {
            "cross_correlation": _json_float(self.cross_correlation),
            "map_score": self.map_score.raw,
            "map_score_worst": self.map_score.worst,
            "map_score_normalised": _json_float(self.map_score.normalised),
            "map_score_blank": self.map_score.blank,
            "map_score_skill": _json_float(self.map_score.skill),
            "occupied_map_score": self.occupied_map_score.raw,
            "occupied_map_score_worst": self.occupied_map_score.worst,
            "occupied_map_score_normalised": _json_float(self.occupied_map_score.normalised),
            "occupied_map_score_blank": self.occupied_map_score.blank,
            "occupied_map_score_skill": _json_float(self.occupied_map_score.skill),
            "path_analysis": self.path_analysis.to_dict(),
            "settings": dict(self.settings),
        }
        if self.alignment is not None:
            out["alignment"] = self.alignment.to_dict()
        return out


def score(
    ideal: OccupancyGrid | IdealAnalysis,
    generated: OccupancyGrid,
    *,
    robot_radius_m: float | None = None,
    detect_range_m: float | None = None,
    min_branch_m: float | None = None,
    unknown_traversable: bool = False,
    endpoint_tolerance_m: float | None = None,
    known_only: bool = False,
    start: tuple[float, ...] | None = None,
    align: bool = False,
) -> ScoreResult:
    """Scores a generated map against the ideal with every metric family.

    Parameters
    ----------
    ideal : OccupancyGrid or IdealAnalysis
        The ideal map, holding only 0 (free), 0.5 (unknown) and 1 (occupied), or its analysis
        from :func:`mapbench.metrics.prepare` (the same results, without recomputing what
        depends on the ideal map alone). A map of probabilities is refused: make it an ideal
        map with ``grid.trinary()``, or read a map file with
        :func:`mapbench.worlds.ideal_map`, as ``mapbench score`` does
        (:func:`~mapbench.metrics.check_ideal`).
    generated : OccupancyGrid
        A generated map on another grid is resampled onto the ideal grid (nearest cell).
    robot_radius_m : float, optional
        Robot radius for the reachable space and the Voronoi graphs (default 0.26 m, or the
        analysis's).
    detect_range_m : float, optional
        Sensor range for the worst map (default 5 m, the sonar's maximum range, or the
        analysis's).
    min_branch_m : float, optional
        Voronoi spurs shorter than this are pruned (default 0.5 m, or the analysis's).
    unknown_traversable : bool
        Unknown generated cells count as traversable in the path analysis.
    endpoint_tolerance_m : float, optional
        How far a path endpoint may move onto the generated map's traversable space (default:
        the robot radius; see :func:`mapbench.metrics.path_analysis`).
    known_only : bool
        Cross correlation over the ideal's known cells only.
    start : (x_m, y_m[, theta_rad]), optional
        The robot's start; the reachable space is the component that holds it (default the
        largest component, or the analysis's start).
    align : bool
        Estimate an SE(2) transform of the generated map onto the ideal first
        (:func:`mapbench.metrics.align_to`); refuses when the match is poor.

    Returns
    -------
    ScoreResult

    Raises
    ------
    InvalidInputError
        ``ideal`` is not an ideal map (:func:`~mapbench.metrics.check_ideal`), or a setting
        given with an :class:`IdealAnalysis` differs from the one it was prepared with.

    Examples
    --------
    >>> from mapbench import worlds
    >>> ideal = worlds.ideal_map("corridor", resolution_m=0.1)
    >>> r = score(ideal, ideal)
    >>> r.cross_correlation, r.map_score.normalised, r.map_score.skill
    (1.0, 1.0, 1.0)
    >>> r.path_analysis.false_negative_rate, r.path_analysis.breach_rate
    (0.0, 0.0)
    """
    given = {
        "robot_radius_m": robot_radius_m,
        "detect_range_m": detect_range_m,
        "min_branch_m": min_branch_m,
        "start": start,
    }
    if isinstance(ideal, IdealAnalysis):
        analysis = ideal
        explicit = {k: v for k, v in given.items() if v is not None}
        resolved = _settings(**{**analysis.settings, **explicit})
        differ = analysis.matches(resolved)
        if differ:
            raise InvalidInputError(
                "the ideal analysis was prepared with "
                + ", ".join(f"{k}={analysis.settings[k]!r}" for k in differ)
                + "; got "
                + ", ".join(f"{k}={resolved[k]!r}" for k in differ)
                + " (prepare it with these settings, or leave them out)"
            )
    else:
        resolved = _settings(
            ROBOT_RADIUS_M if robot_radius_m is None else robot_radius_m,
            DETECT_RANGE_M if detect_range_m is None else detect_range_m,
            DEFAULT_MIN_BRANCH_M if min_branch_m is None else min_branch_m,
            start,
        )
        analysis = None
    radius = resolved["robot_radius_m"]
    settings = {
        "robot_radius_m": radius,
        "detect_range_m": resolved["detect_range_m"],
        "min_branch_m": resolved["min_branch_m"],
        "unknown_traversable": bool(unknown_traversable),
        "endpoint_tolerance_m": check_length(
            radius if endpoint_tolerance_m is None else endpoint_tolerance_m,
            "endpoint_tolerance_m",
        ),
        "known_only": bool(known_only),
        "start": resolved["start"],
        "align": bool(align),
    }
    if analysis is not None:
        # prepare() and read_analysis() checked the ideal map, once for all its scores.
        ideal_grid = _check_grid(analysis.ideal, "ideal")
    else:
        ideal_grid = check_ideal(ideal)
    alignment = None
    if align:
        alignment = align_to(ideal_grid, generated)
        generated = alignment.aligned
    gen = on_ideal_grid(ideal_grid, generated)
    # A one-off analysis keeps no path search of the ideal beyond the targets this map asks
    # for, and is handed over, so that R goes before the generated map's Voronoi graph.
    holder = [analysis if analysis is not None else _analyse(ideal_grid, resolved, memo=False)]
    del analysis, ideal
    return _score_prepared(holder, gen, settings, alignment)


def _score_prepared(
    holder: list[IdealAnalysis],
    gen: OccupancyGrid,
    settings: dict[str, Any],
    alignment: Alignment | None,
) -> ScoreResult:
    """Scores ``gen`` (on the ideal grid) against the analysis taken out of ``holder``; when
    nothing else holds the analysis, its R is released before the generated map's Voronoi
    graph, the step that needs the most memory."""
    analysis = holder.pop()
    ideal = analysis.ideal
    known_only = settings["known_only"]
    cc = correlate(ideal, gen, known_only, analysis.statistics[known_only])
    ms = score_against(ideal, gen, False, analysis.map_score_worst, analysis.map_score_blank)
    oms = score_against(ideal, gen, True, analysis.occupied_worst, analysis.occupied_blank)
    side, handed = analysis.paths, [analysis.reachable]
    del analysis
    pa = generated_side(
        side,
        handed,
        gen,
        radius=settings["robot_radius_m"],
        branch=settings["min_branch_m"],
        unknown_traversable=settings["unknown_traversable"],
        tol=settings["endpoint_tolerance_m"],
        max_path_sources=MAX_PATH_SOURCES,
        max_failed_listed=MAX_FAILED_LISTED,
    )
    return ScoreResult(
        cross_correlation=cc,
        map_score=ms,
        occupied_map_score=oms,
        path_analysis=pa,
        settings=settings,
        alignment=alignment,
        generated=gen,
    )
