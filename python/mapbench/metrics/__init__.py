"""Metrics: how good is a generated map, against the ideal one?

Three families (DESIGN section 8): Baron's cross correlation, Martin & Moravec's map score
(raw, normalised, occupied-only), and path analysis over Voronoi graphs; plus the environment
difficulty of the ideal map alone. :func:`score` computes them all; :func:`prepare` analyses an
ideal map once, for many scores.

An ideal map holds only 0 (free), 0.5 (unknown) and 1 (occupied) (DESIGN section 4); every
function here that takes one refuses any other value (:func:`check_ideal`). A map of
probabilities becomes one with ``grid.trinary()``, a map file with
:func:`mapbench.worlds.ideal_map`: the conversion ``mapbench score`` makes of its first map.
"""

from mapbench.metrics.align import Alignment, align_to, transform_onto
from mapbench.metrics.baselines import BASELINES, baselines, trivial_maps
from mapbench.metrics.cellwise import (
    DETECT_RANGE_M,
    MapScore,
    cross_correlation,
    map_score,
    occupied_map_score,
    worst_map,
)
from mapbench.metrics.common import (
    IDEAL_VALUES,
    ROBOT_RADIUS_M,
    MetricWarning,
    Reachable,
    check_ideal,
    on_ideal_grid,
    reachable_space,
)
from mapbench.metrics.difficulty import Difficulty, environment_difficulty, free_space_geometry
from mapbench.metrics.paths import DEFAULT_MIN_BRANCH_M, PathAnalysis, path_analysis, traversable
from mapbench.metrics.prepared import IdealAnalysis, prepare
from mapbench.metrics.score import ScoreResult, score

__all__ = [
    "BASELINES",
    "DEFAULT_MIN_BRANCH_M",
    "DETECT_RANGE_M",
    "IDEAL_VALUES",
    "ROBOT_RADIUS_M",
    "Alignment",
    "Difficulty",
    "IdealAnalysis",
    "MapScore",
    "MetricWarning",
    "PathAnalysis",
    "Reachable",
    "ScoreResult",
    "align_to",
    "baselines",
    "check_ideal",
    "cross_correlation",
    "environment_difficulty",
    "free_space_geometry",
    "map_score",
    "occupied_map_score",
    "on_ideal_grid",
    "path_analysis",
    "prepare",
    "reachable_space",
    "score",
    "transform_onto",
    "traversable",
    "trivial_maps",
    "worst_map",
]
