"""Metric validation: how each metric responds as a controlled distortion grows."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from mapbench.distort import KINDS, distort
from mapbench.grid import OccupancyGrid
from mapbench.metrics import score

__all__ = ["METRICS", "metric_response"]

#: The metrics a response curve records, with their labels.
METRICS = {
    "cross_correlation": "cross correlation",
    "map_score_normalised": "normalised map score",
    "map_score_skill": "map-score skill",
    "occupied_map_score_normalised": "normalised occupied map score",
    "false_negative_rate": "path false negative rate",
    "false_positive_rate": "path false positive rate",
    "breach_rate": "breach rate",
}


def metric_response(
    ideal: OccupancyGrid,
    *,
    kinds: Sequence[str] = tuple(KINDS),
    severities: Sequence[float] = (0.0, 0.25, 0.5, 0.75, 1.0),
    seed: int = 0,
    **settings: Any,
) -> dict[str, list[dict[str, float | None]]]:
    """Scores of ``distort(ideal, kind, severity, seed=seed)`` against ``ideal`` for every kind
    and severity: ``{kind: [{"severity": s, metric: value, ...}, ...]}`` with the metrics of
    :data:`METRICS` (None where undefined). ``settings`` go to :func:`mapbench.metrics.score`."""
    out: dict[str, list[dict[str, float | None]]] = {}
    for kind in kinds:
        rows = []
        for s in severities:
            d = score(ideal, distort(ideal, kind, s, seed=seed), **settings).to_dict()
            pa = d["path_analysis"]
            rows.append({"severity": float(s)} | {k: pa[k] if k in pa else d[k] for k in METRICS})
        out[kind] = rows
    return out
