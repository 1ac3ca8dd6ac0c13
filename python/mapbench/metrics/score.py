"""All metric families at once: :func:`score`."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from mapbench.grid import OccupancyGrid
from mapbench.kernels import voronoi_graph
from mapbench.metrics.align import Alignment, align_to
from mapbench.metrics.cellwise import (
    DETECT_RANGE_M,
    MapScore,
    cross_correlation,
    map_score,
    occupied_map_score,
    worst_map,
)
from mapbench.metrics.common import ROBOT_RADIUS_M, check_length, on_ideal_grid, reachable_space
from mapbench.metrics.paths import DEFAULT_MIN_BRANCH_M, PathAnalysis, path_analysis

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
    ideal: OccupancyGrid,
    generated: OccupancyGrid,
    *,
    robot_radius_m: float = ROBOT_RADIUS_M,
    detect_range_m: float = DETECT_RANGE_M,
    min_branch_m: float = DEFAULT_MIN_BRANCH_M,
    unknown_traversable: bool = False,
    endpoint_tolerance_m: float | None = None,
    known_only: bool = False,
    start: tuple[float, ...] | None = None,
    align: bool = False,
) -> ScoreResult:
    """Scores a generated map against the ideal with every metric family.

    Parameters
    ----------
    ideal, generated : OccupancyGrid
        A generated map on another grid is resampled onto the ideal grid (nearest cell).
    robot_radius_m : float
        Robot radius for the reachable space and the Voronoi graphs (default 0.26 m).
    detect_range_m : float
        Sensor range for the worst map (default 5 m, the sonar's maximum range).
    min_branch_m : float
        Voronoi spurs shorter than this are pruned (default 0.5 m).
    unknown_traversable : bool
        Unknown generated cells count as traversable in the path analysis.
    endpoint_tolerance_m : float, optional
        How far a path endpoint may move onto the generated map's traversable space (default:
        the robot radius; see :func:`mapbench.metrics.path_analysis`).
    known_only : bool
        Cross correlation over the ideal's known cells only.
    start : (x_m, y_m[, theta_rad]), optional
        The robot's start; the reachable space is the component that holds it (default the
        largest component).
    align : bool
        Estimate an SE(2) transform of the generated map onto the ideal first
        (:func:`mapbench.metrics.align_to`); refuses when the match is poor.

    Returns
    -------
    ScoreResult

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
    settings = {
        "robot_radius_m": check_length(robot_radius_m, "robot_radius_m"),
        "detect_range_m": check_length(detect_range_m, "detect_range_m"),
        "min_branch_m": check_length(min_branch_m, "min_branch_m"),
        "unknown_traversable": bool(unknown_traversable),
        "endpoint_tolerance_m": check_length(
            robot_radius_m if endpoint_tolerance_m is None else endpoint_tolerance_m,
            "endpoint_tolerance_m",
        ),
        "known_only": bool(known_only),
        "start": None if start is None else [float(v) for v in start],
        "align": bool(align),
    }
    alignment = None
    if align:
        alignment = align_to(ideal, generated)
        generated = alignment.aligned
    gen = on_ideal_grid(ideal, generated)
    reach = reachable_space(ideal, robot_radius_m=robot_radius_m, start=start)
    worst = worst_map(ideal, detect_range_m=detect_range_m, reachable=reach)
    common = {"reachable": reach, "worst": worst}
    # The cell-by-cell families first, so that the worst map (4 bytes a cell) is gone before
    # the path analysis, the step that needs the most memory.
    cc = cross_correlation(ideal, gen, known_only=known_only)
    ms = map_score(ideal, gen, **common)
    oms = occupied_map_score(ideal, gen, **common)
    del common, worst
    ideal_graph = voronoi_graph(ideal, robot_radius_m=robot_radius_m, min_branch_m=min_branch_m)
    # R is handed over to the path analysis (no reference left here), which drops it before its
    # last and largest step, the generated map's Voronoi graph.
    handed = [reach]
    del reach
    pa = path_analysis(
        ideal,
        gen,
        robot_radius_m=robot_radius_m,
        min_branch_m=min_branch_m,
        unknown_traversable=unknown_traversable,
        endpoint_tolerance_m=settings["endpoint_tolerance_m"],
        reachable=handed.pop(),
        ideal_graph=ideal_graph,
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
