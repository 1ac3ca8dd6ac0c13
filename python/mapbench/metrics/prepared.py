"""The ideal map analysed once: everything :func:`mapbench.metrics.score` computes from the
ideal map alone, kept for scoring many generated maps of the same world, and its file format
(the cache a suite keeps beside the ideal map)."""

from __future__ import annotations

import hashlib
import io
import json
import math
import os
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mapbench.errors import FileFormatError, InvalidInputError
from mapbench.grid import OccupancyGrid
from mapbench.kernels import NODE_KINDS, VoronoiGraph, voronoi_graph
from mapbench.metrics.cellwise import (
    DETECT_RANGE_M,
    _worst_map,
    ideal_statistics,
    ideal_sums,
)
from mapbench.metrics.common import (
    ROBOT_RADIUS_M,
    Reachable,
    _reachable_space,
    check_ideal,
    check_length,
)
from mapbench.metrics.paths import DEFAULT_MIN_BRANCH_M, IdealSide, default_sources, ideal_side

__all__ = [
    "ANALYSIS_FORMAT",
    "IDEAL_SETTINGS",
    "IdealAnalysis",
    "analysis_key",
    "prepare",
    "read_analysis",
    "write_analysis",
]

#: The version of the analysis file format; a file of another version is recomputed.
ANALYSIS_FORMAT = 1

#: The settings of :func:`mapbench.metrics.score` an :class:`IdealAnalysis` depends on.
IDEAL_SETTINGS = ("robot_radius_m", "detect_range_m", "min_branch_m", "start")

#: The default number of path-length sources (:func:`mapbench.metrics.path_analysis`).
MAX_PATH_SOURCES = 16


def _settings(
    robot_radius_m: float, detect_range_m: float, min_branch_m: float, start: Any
) -> dict[str, Any]:
    if start is not None and (
        isinstance(start, (str, bytes)) or not hasattr(start, "__len__") or len(start) not in (2, 3)
    ):
        raise InvalidInputError(f"start must be (x_m, y_m[, theta_rad]), got {start!r}")
    return {
        "robot_radius_m": check_length(robot_radius_m, "robot_radius_m"),
        "detect_range_m": check_length(detect_range_m, "detect_range_m"),
        "min_branch_m": check_length(min_branch_m, "min_branch_m"),
        "start": None if start is None else [float(v) for v in start],
    }


def analysis_key(settings: dict[str, Any]) -> str:
    """A hex digest of the :data:`IDEAL_SETTINGS` in ``settings`` and :data:`ANALYSIS_FORMAT`:
    the name under which a suite caches the analysis of one ideal map."""
    chosen = {k: settings.get(k) for k in IDEAL_SETTINGS}
    text = json.dumps({"format": ANALYSIS_FORMAT, **chosen}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def ideal_digest(ideal: OccupancyGrid) -> str:
    """A hex digest of an ideal map's cells and grid: an analysis belongs to this map only."""
    h = hashlib.sha256(repr(ideal.spec).encode())
    h.update(np.ascontiguousarray(ideal.data).tobytes())
    return h.hexdigest()


@dataclass(frozen=True, eq=False)
class IdealAnalysis:
    """What :func:`mapbench.metrics.score` computes from the ideal map alone (:func:`prepare`).

    Pass it to :func:`~mapbench.metrics.score` in place of the ideal map to score a generated
    map against it without recomputing any of it; the results are those of the plain ideal.

    Attributes
    ----------
    ideal : OccupancyGrid
        The ideal map.
    settings : dict
        The :data:`IDEAL_SETTINGS` it was computed for (``start`` a list or None).
    reachable : Reachable
        The reachable space R.
    map_score_worst, map_score_blank : float
        ``S(I, W)`` and ``S(I, U)`` of the map score (W the :meth:`worst_map`, U the blank
        map).
    occupied_worst, occupied_blank : float
        The same sums of the occupied-only score.
    statistics : dict of bool to (int, float, float)
        ``(n, mean, std)`` of the ideal's cells for the cross correlation, keyed by
        ``known_only``.
    paths : IdealSide
        The ideal's part of the path analysis: the Voronoi graph, endpoints, their components,
        the cells a robot cannot stand on, and the ideal path lengths from each source searched
        so far (kept, so each is searched once).
    """

    ideal: OccupancyGrid
    settings: dict[str, Any]
    reachable: Reachable = field(repr=False)
    map_score_worst: float
    map_score_blank: float
    occupied_worst: float
    occupied_blank: float
    statistics: dict[bool, tuple[int, float, float]]
    paths: IdealSide = field(repr=False)

    @property
    def ideal_graph(self) -> VoronoiGraph:
        """The ideal map's Voronoi graph."""
        return self.paths.graph

    @property
    def endpoints(self) -> np.ndarray:
        """``[row, col]`` of the path analysis endpoints (the ideal graph's nodes on R)."""
        return self.paths.endpoints

    @property
    def pairs(self) -> int:
        """Unordered pairs of endpoints connected in the ideal graph."""
        _, counts = np.unique(self.paths.components, return_counts=True)
        return int((counts * (counts - 1) // 2).sum())

    def worst_map(self) -> OccupancyGrid:
        """The worst map W (recomputed from R on each call: only its sums are kept)."""
        return _worst_map(self.ideal, self.reachable, self.settings["detect_range_m"])

    def matches(self, settings: dict[str, Any]) -> list[str]:
        """The names of the :data:`IDEAL_SETTINGS` of ``settings`` that differ from this
        analysis's (a missing key counts as equal)."""
        return [k for k in IDEAL_SETTINGS if k in settings and settings[k] != self.settings[k]]


def prepare(
    ideal: OccupancyGrid,
    *,
    robot_radius_m: float = ROBOT_RADIUS_M,
    detect_range_m: float = DETECT_RANGE_M,
    min_branch_m: float = DEFAULT_MIN_BRANCH_M,
    start: tuple[float, ...] | None = None,
    max_path_sources: int = MAX_PATH_SOURCES,
) -> IdealAnalysis:
    """Analyses an ideal map once, for :func:`mapbench.metrics.score` to reuse.

    Computes the reachable space R (:func:`~mapbench.metrics.reachable_space`), the worst
    map's sums (:func:`~mapbench.metrics.worst_map`, DESIGN section 8.2, Martin & Moravec), the
    ideal's cross-correlation statistics, its Voronoi graph, endpoints and their components,
    the cells a robot cannot stand on, and the ideal path lengths from the sources the path
    analysis picks when a generated map completes every pair (Collins et al.; see
    :func:`~mapbench.metrics.path_analysis`). Sources a generated map picks beyond those are
    searched when first needed and kept.

    Parameters
    ----------
    ideal : OccupancyGrid
        The ideal map: only 0 (free), 0.5 (unknown) and 1 (occupied); see
        :func:`~mapbench.metrics.check_ideal` for how to make one of a map of probabilities.
    robot_radius_m, detect_range_m, min_branch_m, start
        The settings of :func:`~mapbench.metrics.score` that concern the ideal map.
    max_path_sources : int, optional
        How many sources' ideal path lengths to search now (the path analysis default, 16);
        0 searches none in advance.

    Returns
    -------
    IdealAnalysis

    Raises
    ------
    InvalidInputError
        ``ideal`` is not an ideal map (:func:`~mapbench.metrics.check_ideal`), or a setting
        is out of range.

    Examples
    --------
    >>> from mapbench import worlds
    >>> from mapbench.metrics import prepare, score
    >>> ideal = worlds.ideal_map("corridor", resolution_m=0.1)
    >>> prepared = prepare(ideal)
    >>> score(prepared, ideal).to_dict() == score(ideal, ideal).to_dict()
    True
    """
    if isinstance(max_path_sources, bool) or not isinstance(max_path_sources, int):
        raise InvalidInputError(f"max_path_sources must be an integer, got {max_path_sources!r}")
    if max_path_sources < 0:
        raise InvalidInputError(f"max_path_sources must be >= 0, got {max_path_sources}")
    check_ideal(ideal)
    analysis = _analyse(ideal, _settings(robot_radius_m, detect_range_m, min_branch_m, start))
    side = analysis.paths
    for a in default_sources(side.components, max_path_sources):
        side.ideal_distances(analysis.reachable, int(a), side.members(int(a)))
    return analysis


def _analyse(ideal: OccupancyGrid, settings: dict[str, Any], *, memo: bool = True) -> IdealAnalysis:
    """The analysis without any path search in advance; ``memo=False`` keeps none either (a
    one-off score, whose searches stop at the targets of its one generated map). ``ideal``
    has been checked (:func:`~mapbench.metrics.check_ideal`) by the caller."""
    radius = settings["robot_radius_m"]
    start = settings["start"]
    reach = _reachable_space(ideal, robot_radius_m=radius, start=start)
    w = _worst_map(ideal, reach, settings["detect_range_m"])
    ms = ideal_sums(ideal, w, occupied_only=False)
    oms = ideal_sums(ideal, w, occupied_only=True)
    del w
    stats = {k: ideal_statistics(ideal, known_only=k) for k in (False, True)}
    graph = voronoi_graph(ideal, robot_radius_m=radius, min_branch_m=settings["min_branch_m"])
    side = ideal_side(ideal, reach, graph, radius, memo=memo)
    return IdealAnalysis(
        ideal=ideal,
        settings=dict(settings),
        reachable=reach,
        map_score_worst=ms[0],
        map_score_blank=ms[1],
        occupied_worst=oms[0],
        occupied_blank=oms[1],
        statistics=stats,
        paths=side,
    )


# The file: an uncompressed-member .npz (zip) of arrays and one JSON header with the format,
# the settings, the ideal map's digest and a SHA-256 of every array.

_NPZ_ERRORS = (
    OSError,
    ValueError,
    EOFError,
    KeyError,
    zipfile.BadZipFile,
    zlib.error,
    NotImplementedError,
    RuntimeError,
)


def _bits(mask: np.ndarray) -> np.ndarray:
    return np.packbits(np.ascontiguousarray(mask).reshape(-1))


def _arrays(a: IdealAnalysis) -> dict[str, np.ndarray]:
    r, g, p = a.reachable, a.paths.graph, a.paths
    memo = p.distances or {}
    sources = np.array(sorted(memo), np.int64)
    lengths = np.array([len(memo[int(s)]) for s in sources], np.int64)
    return {
        "reach_mask": _bits(r.mask),
        "reach_component": _bits(r.free_component),
        "reach_free": r.free_bits,
        "reach_clear": np.zeros(0, np.uint8) if r.clear_bits is None else r.clear_bits,
        "graph_skeleton": _bits(g.skeleton),
        "graph_node_cells": g.node_cells.astype(np.int64),
        "graph_node_kinds": np.array([NODE_KINDS.index(k) for k in g.node_kinds], np.uint8),
        "graph_edges": g.edges.astype(np.int64).reshape(-1, 2),
        "graph_lengths": g.edge_lengths_m.astype(np.float64),
        "graph_min_clearance": g.edge_min_clearance_m.astype(np.float64),
        "graph_cells": g.edge_cells_flat.astype(np.int64).reshape(-1, 2),
        "graph_offsets": g.edge_offsets.astype(np.int64),
        "graph_traversable": g.traversable_bits,
        "keep": p.keep.astype(np.int64),
        "components": p.components.astype(np.int64),
        "bad": p.bad_bits,
        "node_clearance": np.zeros(0) if p.clearance is None else p.clearance[0],
        "edge_clearance": np.zeros(0) if p.clearance is None else p.clearance[1],
        "memo_sources": sources,
        "memo_offsets": np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64),
        "memo_values": (
            np.concatenate([memo[int(s)] for s in sources]) if len(sources) else np.zeros(0)
        ).astype(np.float64),
    }


def _digest(arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for name in sorted(arrays):
        arr = np.ascontiguousarray(arrays[name])
        h.update(f"{name}:{arr.dtype.str}:{arr.shape}".encode())
        h.update(arr.tobytes())
    return h.hexdigest()


def _floats(a: IdealAnalysis) -> dict[str, Any]:
    def f(x: float) -> float | None:
        return None if math.isnan(x) else x

    return {
        "map_score_worst": a.map_score_worst,
        "map_score_blank": a.map_score_blank,
        "occupied_worst": a.occupied_worst,
        "occupied_blank": a.occupied_blank,
        "statistics": {str(k): [n, f(m), f(s)] for k, (n, m, s) in sorted(a.statistics.items())},
        "start_cell": list(a.reachable.start_cell),
        "radius_m": a.reachable.radius_m,
        "has_clear_bits": a.reachable.clear_bits is not None,
        "wall_cells": a.paths.wall_cells,
    }


def write_analysis(analysis: IdealAnalysis, path: str | os.PathLike[str]) -> None:
    """Writes an analysis to ``path`` (a ``.npz`` archive; :func:`read_analysis` reads it).

    The file does not hold the ideal map itself, only its digest: it is read back against the
    map. Writing is not atomic; a cache writes under a temporary name and renames.
    """
    arrays = _arrays(analysis)
    header = {
        "format": ANALYSIS_FORMAT,
        "settings": analysis.settings,
        "ideal": ideal_digest(analysis.ideal),
        "arrays": _digest(arrays),
        **_floats(analysis),
    }
    with open(path, "wb") as f:
        np.savez_compressed(f, header=np.array(json.dumps(header, sort_keys=True)), **arrays)


def read_analysis(
    path: str | os.PathLike[str], ideal: OccupancyGrid, settings: dict[str, Any]
) -> IdealAnalysis:
    """Reads an analysis written by :func:`write_analysis`, checked against ``ideal`` and the
    :data:`IDEAL_SETTINGS` of ``settings`` (``start`` as a list or None).

    Raises
    ------
    InvalidInputError
        ``ideal`` is not an ideal map (:func:`~mapbench.metrics.check_ideal`).
    FileFormatError
        The file cannot be read, is of another format version, was written for another ideal
        map or other settings, or its arrays do not match their recorded SHA-256 (a corrupt
        file): the caller recomputes it, never trusts it.
    """
    check_ideal(ideal)
    p = Path(path)
    try:
        with open(p, "rb") as f:
            data = f.read()
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            header = json.loads(str(npz["header"][()]))
            arrays = {k: npz[k] for k in npz.files if k != "header"}
    except (*_NPZ_ERRORS, json.JSONDecodeError, TypeError) as e:
        raise FileFormatError(p, f"not a readable ideal analysis ({type(e).__name__})") from e
    if not isinstance(header, dict) or header.get("format") != ANALYSIS_FORMAT:
        got = header.get("format") if isinstance(header, dict) else None
        raise FileFormatError(p, f"format {got!r}, expected {ANALYSIS_FORMAT}", field="format")
    want = {k: settings.get(k) for k in IDEAL_SETTINGS}
    if header.get("settings") != want:
        raise FileFormatError(p, "written for other settings", field="settings")
    if header.get("ideal") != ideal_digest(ideal):
        raise FileFormatError(p, "written for another ideal map", field="ideal")
    try:
        if set(arrays) != set(_ARRAY_NAMES) or header.get("arrays") != _digest(arrays):
            raise FileFormatError(p, "its arrays do not match their SHA-256", field="arrays")
        return _rebuild(ideal, header, arrays)
    except (KeyError, TypeError, ValueError, IndexError) as e:
        raise FileFormatError(p, f"inconsistent contents ({type(e).__name__}: {e})") from e


_ARRAY_NAMES = (
    "reach_mask",
    "reach_component",
    "reach_free",
    "reach_clear",
    "graph_skeleton",
    "graph_node_cells",
    "graph_node_kinds",
    "graph_edges",
    "graph_lengths",
    "graph_min_clearance",
    "graph_cells",
    "graph_offsets",
    "graph_traversable",
    "keep",
    "components",
    "bad",
    "node_clearance",
    "edge_clearance",
    "memo_sources",
    "memo_offsets",
    "memo_values",
)


def _unbits(bits: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    n = shape[0] * shape[1]
    if bits.dtype != np.uint8 or bits.shape != ((n + 7) // 8,):
        raise ValueError(f"a bit mask of {bits.shape} {bits.dtype} for {shape} cells")
    return np.unpackbits(bits, count=n).reshape(shape).view(np.bool_)


def _rebuild(ideal: OccupancyGrid, h: dict[str, Any], a: dict[str, np.ndarray]) -> IdealAnalysis:
    shape = ideal.shape
    spec = ideal.spec
    _unbits(a["reach_free"], shape)  # checks the size
    reach = Reachable(
        _unbits(a["reach_mask"], shape),
        _unbits(a["reach_component"], shape),
        (int(h["start_cell"][0]), int(h["start_cell"][1])),
        float(h["radius_m"]),
        a["reach_free"],
        spec.resolution_m,
        a["reach_clear"] if h["has_clear_bits"] else None,
    )
    kinds = a["graph_node_kinds"]
    if kinds.size and int(kinds.max()) >= len(NODE_KINDS):
        raise ValueError("an unknown node kind")
    graph = VoronoiGraph(
        spec=spec,
        skeleton=_unbits(a["graph_skeleton"], shape),
        node_cells=a["graph_node_cells"].reshape(-1, 2),
        node_kinds=tuple(NODE_KINDS[int(k)] for k in kinds),
        edges=a["graph_edges"].reshape(-1, 2),
        edge_lengths_m=a["graph_lengths"],
        edge_min_clearance_m=a["graph_min_clearance"],
        edge_cells_flat=a["graph_cells"].reshape(-1, 2),
        edge_offsets=a["graph_offsets"],
        traversable_bits=a["graph_traversable"],
    )
    keep = a["keep"]
    _unbits(a["bad"], shape)
    offsets = a["memo_offsets"]
    values = a["memo_values"]
    sources = a["memo_sources"]
    if len(offsets) != len(sources) + 1 or (len(offsets) and offsets[-1] != len(values)):
        raise ValueError("the kept path lengths do not add up")
    memo = {int(s): values[offsets[i] : offsets[i + 1]] for i, s in enumerate(sources)}
    clear = (a["node_clearance"].astype(np.float64), a["edge_clearance"].astype(np.float64))
    if clear[0].shape != (graph.n_nodes,) or clear[1].shape != (len(graph.edge_cells_flat),):
        raise ValueError("the clearance along the graph does not match the graph")
    side = IdealSide(
        ideal=ideal,
        graph=graph,
        keep=keep,
        endpoints=graph.node_cells[keep],
        components=a["components"],
        bad_bits=a["bad"],
        wall_cells=int(h["wall_cells"]),
        clearance=clear,
        distances=memo,
    )
    if len(side.components) != len(keep):
        raise ValueError("one component per endpoint")
    for s, d in memo.items():
        if len(d) != len(side.members(s)):
            raise ValueError(f"the path lengths from endpoint {s} do not match its component")

    def f(x: Any) -> float:
        return math.nan if x is None else float(x)

    stats = {k == "True": (int(v[0]), f(v[1]), f(v[2])) for k, v in h["statistics"].items()}
    if set(stats) != {False, True}:
        raise ValueError("the cross-correlation statistics are incomplete")
    return IdealAnalysis(
        ideal=ideal,
        settings={k: h["settings"][k] for k in IDEAL_SETTINGS},
        reachable=reach,
        map_score_worst=float(h["map_score_worst"]),
        map_score_blank=float(h["map_score_blank"]),
        occupied_worst=float(h["occupied_worst"]),
        occupied_blank=float(h["occupied_blank"]),
        statistics=stats,
        paths=side,
    )
