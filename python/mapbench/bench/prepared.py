"""The ideal map's analysis (:func:`mapbench.metrics.prepare`), cached per world and metric
settings for the runs of a suite: in memory in each child process, and on disk beside the ideal
map, so that every child and every later run of the suite reads it instead of recomputing it.

The file is ``worlds/<world>-<resolution>-analysis-<key>.npz``, ``key`` a hash of the settings
that affect the analysis and of its format version
(:func:`~mapbench.metrics.prepared.analysis_key`). It is written under a temporary name and
renamed, so it is whole or absent; on reading it is checked against the ideal map, the
settings and the SHA-256 of its arrays (:func:`~mapbench.metrics.prepared.read_analysis`), and
a file that fails any check is recomputed and replaced, never trusted. While one process
computes it, the others wait on a lock file beside it (``flock``) and then read it.
"""

from __future__ import annotations

from collections import OrderedDict
from pathlib import Path
from typing import Any

from mapbench.filecache import read_or_compute
from mapbench.grid import OccupancyGrid
from mapbench.metrics.prepared import (
    IDEAL_SETTINGS,
    IdealAnalysis,
    analysis_key,
    prepare,
    read_analysis,
    write_analysis,
)

__all__ = ["analysis_path", "cached_analysis"]

#: Analyses a process keeps in memory (the most recently used).
_KEEP = 4
_memory: OrderedDict[tuple[str, str], IdealAnalysis] = OrderedDict()


def _settings(metrics: dict[str, Any]) -> dict[str, Any]:
    """The :data:`IDEAL_SETTINGS` of a run's metric settings, as an analysis records them."""
    out = {k: metrics.get(k) for k in IDEAL_SETTINGS}
    for k in ("robot_radius_m", "detect_range_m", "min_branch_m"):
        if out[k] is not None:
            out[k] = float(out[k])
    if out["start"] is not None:
        out["start"] = [float(v) for v in out["start"]]
    return out


def analysis_path(ideal_file: Path, metrics: dict[str, Any]) -> Path:
    """Where the analysis of the ideal map in ``ideal_file`` for ``metrics`` is cached."""
    key = analysis_key(_settings(metrics))
    return ideal_file.with_name(f"{ideal_file.stem}-analysis-{key}.npz")


def cached_analysis(
    ideal: OccupancyGrid, ideal_file: Path, metrics: dict[str, Any]
) -> tuple[IdealAnalysis, str]:
    """The analysis of ``ideal`` for the metric settings ``metrics``, and where it came from:
    ``"memory"``, ``"file"``, or ``"computed"`` (then written beside ``ideal_file``; a file
    there that fails its checks is replaced)."""
    settings = _settings(metrics)
    path = analysis_path(ideal_file, metrics)
    key = (str(path), _tag(ideal))
    held = _memory.get(key)
    if held is not None and held.ideal is ideal:
        _memory.move_to_end(key)
        return held, "memory"
    given = {k: v for k, v in settings.items() if v is not None}
    # One process computes, the others wait for its file (the first runs of a world start
    # together in every child).
    analysis, source = read_or_compute(
        path,
        lambda p: read_analysis(p, ideal, settings),
        lambda: prepare(ideal, **given),
        write_analysis,
    )
    _memory[key] = analysis
    while len(_memory) > _KEEP:
        _memory.popitem(last=False)
    return analysis, source


def _tag(ideal: OccupancyGrid) -> str:
    # The same object for the runs of one world in a process (the runner keeps the ideal maps);
    # another object (another world built at this path) is looked up on disk and checked.
    return str(id(ideal))
