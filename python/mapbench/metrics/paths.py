"""Path analysis over Voronoi graphs: can a robot plan every path it should on the generated
map (false negatives), and does the generated map invent paths through walls (false
positives)?"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mapbench.errors import InvalidInputError
from mapbench.grid import OccupancyGrid
from mapbench.kernels import (
    VoronoiGraph,
    clearance,
    grid_distances_to,
    label_u32,
    traversable,
    voronoi_graph,
)
from mapbench.metrics.common import (
    ROBOT_RADIUS_M,
    Reachable,
    _reachable_space,
    check_ideal,
    check_length,
    on_ideal_grid,
    warn_undefined,
)

__all__ = ["DEFAULT_MIN_BRANCH_M", "PathAnalysis", "path_analysis", "traversable"]

#: Default length below which a Voronoi spur is pruned [m].
DEFAULT_MIN_BRANCH_M = 0.5


@dataclass(frozen=True)
class PathAnalysis:
    """The result of :func:`path_analysis`.

    Attributes
    ----------
    endpoints : (K, 2) ndarray of int64
        ``[row, col]`` of the ideal graph's nodes on the reachable space.
    pairs : int
        Unordered pairs of endpoints connected in the ideal graph.
    failed_pair_count : int
        Pairs with no traversable path in the generated map.
    failed_pairs : (F, 2) ndarray of int64
        Index pairs into ``endpoints`` of failed pairs (the first ``max_failed_listed``).
    path_length_ratios : (P,) ndarray of float64
        For completed pairs (those of up to ``max_path_sources`` sources), the shortest path
        length in the generated map over that in the ideal map.
    edges : int
        Edges of the generated map's Voronoi graph.
    colliding_edges : list of int
        Indices of the generated graph's edges that cross an ideal occupied cell or a cell with
        ideal clearance below the robot radius.
    colliding_length_m, total_length_m : float
        Length of the colliding edges and of all the generated graph's edges.
    traversable_cells : int
        Cells of the generated map a robot can stand on (free, clearance >= the robot radius
        from every non-free cell and from the grid's border).
    breaching_cells : int
        Of those, the cells where the ideal map does not let a robot stand: ideal occupied
        cells, or cells whose ideal clearance is below the robot radius.
    wall_cells, crossed_wall_cells : int
        Occupied ideal cells, and those of them that are traversable in the generated map.
    ideal_graph, generated_graph : VoronoiGraph
        Both graphs, for drawing.
    """

    endpoints: np.ndarray
    pairs: int
    failed_pair_count: int
    failed_pairs: np.ndarray
    path_length_ratios: np.ndarray
    edges: int
    colliding_edges: list[int]
    colliding_length_m: float
    total_length_m: float
    traversable_cells: int
    breaching_cells: int
    wall_cells: int
    crossed_wall_cells: int
    ideal_graph: VoronoiGraph = field(repr=False)
    generated_graph: VoronoiGraph = field(repr=False)

    @property
    def false_negative_rate(self) -> float:
        """Failed pairs / pairs (0 when there is no pair)."""
        return self.failed_pair_count / self.pairs if self.pairs else 0.0

    @property
    def false_positive_rate(self) -> float:
        """Colliding edges / edges of the generated graph; NaN when it has no edge (a map whose
        graph is empty invents no path, but it has not earned a perfect score either:
        :func:`path_analysis` warns, and :attr:`breach_rate` still measures it)."""
        return len(self.colliding_edges) / self.edges if self.edges else math.nan

    @property
    def false_positive_length_rate(self) -> float:
        """Length of the colliding edges / length of all generated edges (NaN when none)."""
        return self.colliding_length_m / self.total_length_m if self.total_length_m else math.nan

    @property
    def breach_rate(self) -> float:
        """Breaching cells / traversable cells of the generated map: the share of the space the
        map lets a robot stand in where the ideal map does not (NaN when the generated map
        has no traversable cell)."""
        if not self.traversable_cells:
            return math.nan
        return self.breaching_cells / self.traversable_cells

    @property
    def wall_crossing_rate(self) -> float:
        """Crossed wall cells / ideal wall cells: the share of the ideal walls (by area, so by
        length for walls of even thickness) that the generated map lets a robot's centre pass
        through (NaN when the ideal map has no occupied cell)."""
        return self.crossed_wall_cells / self.wall_cells if self.wall_cells else math.nan

    @property
    def mean_path_length_ratio(self) -> float:
        """Mean of :attr:`path_length_ratios` (NaN when no pair was completed)."""
        r = self.path_length_ratios
        return float(r.mean()) if r.size else math.nan

    def to_dict(self, *, max_listed: int = 1000) -> dict[str, Any]:
        """The counts, rates and lists as plain JSON values (an undefined rate is ``None``);
        the lists of failed pairs and colliding edges hold at most ``max_listed`` entries
        (``*_truncated`` says when cut)."""
        ratios = self.path_length_ratios
        return {
            "endpoints": len(self.endpoints),
            "pairs": self.pairs,
            "failed_pairs": self.failed_pair_count,
            "false_negative_rate": self.false_negative_rate,
            "path_length_ratio_mean": None if not ratios.size else float(ratios.mean()),
            "path_length_ratio_max": None if not ratios.size else float(ratios.max()),
            "edges": self.edges,
            "colliding_edges": len(self.colliding_edges),
            "false_positive_rate": _json_float(self.false_positive_rate),
            "false_positive_length_rate": _json_float(self.false_positive_length_rate),
            "traversable_cells": self.traversable_cells,
            "breaching_cells": self.breaching_cells,
            "breach_rate": _json_float(self.breach_rate),
            "wall_cells": self.wall_cells,
            "crossed_wall_cells": self.crossed_wall_cells,
            "wall_crossing_rate": _json_float(self.wall_crossing_rate),
            "failed_pair_cells": [
                [self.endpoints[a].tolist(), self.endpoints[b].tolist()]
                for a, b in self.failed_pairs[:max_listed].tolist()
            ],
            "failed_pair_cells_truncated": self.failed_pair_count
            > min(max_listed, len(self.failed_pairs)),
            "colliding_edge_indices": list(self.colliding_edges[:max_listed]),
            "colliding_edge_indices_truncated": len(self.colliding_edges) > max_listed,
        }


def _json_float(x: float) -> float | None:
    return None if math.isnan(x) else x


def _snap(cells: np.ndarray, traversable: np.ndarray, tol_cells: float) -> np.ndarray:
    """Each cell itself when traversable, else the nearest traversable cell within
    ``tol_cells`` (ties: the first in raster order), else ``(-1, -1)``."""
    out = cells.copy()
    if not len(cells):
        return out.reshape(0, 2)
    rows, cols = traversable.shape
    k = math.floor(tol_cells)
    for i in np.flatnonzero(~traversable[cells[:, 0], cells[:, 1]]):
        r, c = (int(v) for v in cells[i])
        r0, r1, c0, c1 = max(r - k, 0), min(r + k + 1, rows), max(c - k, 0), min(c + k + 1, cols)
        rr, cc = np.nonzero(traversable[r0:r1, c0:c1])
        d2 = (rr + r0 - r) ** 2 + (cc + c0 - c) ** 2
        ok = d2 <= tol_cells**2 + 1e-9
        if ok.any():
            j = np.flatnonzero(ok)[np.argmin(d2[ok])]
            out[i] = (rr[j] + r0, cc[j] + c0)
        else:
            out[i] = (-1, -1)
    return out


def _clearance_at(free: np.ndarray, cell: tuple[int, int], reach_cells: int) -> float:
    """Distance [cells] from ``cell`` to the nearest non-free cell of ``free`` or cell outside
    the grid, when it is at most ``reach_cells``; ``inf`` when it is more."""
    rows, cols = free.shape
    r, c = cell
    k = math.ceil(reach_cells)
    r0, r1, c0, c1 = r - k, r + k + 1, c - k, c + k + 1
    window = np.zeros((r1 - r0, c1 - c0), bool)  # cells outside the grid stay non-free
    window[
        max(-r0, 0) : (r1 - r0) - max(r1 - rows, 0), max(-c0, 0) : (c1 - c0) - max(c1 - cols, 0)
    ] = free[max(r0, 0) : min(r1, rows), max(c0, 0) : min(c1, cols)]
    rr, cc = np.nonzero(~window)
    if not len(rr):
        return math.inf
    d = float(np.sqrt(((rr - k) ** 2 + (cc - k) ** 2).min()))
    return d if d <= reach_cells else math.inf


def _retreat(
    graph: VoronoiGraph,
    node: int,
    ideal_free: np.ndarray | None,
    traversable: np.ndarray,
    tol_cells: float,
    clear: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[int, int] | None:
    """The last cell traversable in the generated map walking from ``node`` along one of the
    ideal graph's edges while the ideal clearance exceeds the node's by at most ``tol_cells``
    (of the edges that have one, the walk that goes least far); ``None`` when there is none.
    The last, not the first: a jagged wall can leave a pocket of traversable cells near a dead
    end that the rest of the map does not connect to. The ideal clearance [cells] comes from
    windows of ``ideal_free``, or from ``clear``: its exact value at every node and at every
    cell of ``graph.edge_cells_flat`` (what a window returns when the value lies within it,
    which is all a comparison with the limit needs)."""
    start = tuple(int(v) for v in graph.node_cells[node])
    if clear is None:
        assert ideal_free is not None
        reach_cells = 16.0
        while math.isinf(base := _clearance_at(ideal_free, start, reach_cells)):
            reach_cells *= 2  # the grid's border bounds it: ends by max(rows, cols)
    else:
        base = float(clear[0][node])
    limit = base + tol_cells
    best: tuple[float, tuple[int, int]] | None = None
    for e in np.flatnonzero((graph.edges[:, 0] == node) | (graph.edges[:, 1] == node)):
        o0, o1 = graph.edge_offsets[e], graph.edge_offsets[e + 1]
        cells = graph.edge_cells_flat[o0:o1]
        along = None if clear is None else clear[1][o0:o1]
        if int(graph.edges[e, 0]) != node:
            cells = cells[::-1]
            along = None if along is None else along[::-1]
        walked = 0.0
        found: tuple[float, tuple[int, int]] | None = None
        for j, (r, c) in enumerate(cells.tolist()):
            if j:
                walked += math.hypot(r - cells[j - 1][0], c - cells[j - 1][1])
            if along is not None:
                if float(along[j]) > limit:
                    break
            elif _clearance_at(ideal_free, (r, c), limit) > limit:  # type: ignore[arg-type]
                break
            if traversable[r, c]:
                found = (walked, (r, c))
        if found is not None and (best is None or found[0] < best[0]):
            best = found
    return None if best is None else best[1]


class _Groups:
    """Endpoints grouped by (ideal graph component, generated label), for counting and listing
    pairs without enumerating all of them."""

    def __init__(self, comps: np.ndarray, labels: np.ndarray) -> None:
        self.comps = np.asarray(comps, np.int64)
        self.labels = np.asarray(labels, np.int64)

    def pair_counts(self) -> tuple[int, int]:
        """(pairs, completed pairs)."""
        if not len(self.comps):
            return 0, 0
        _, per_comp = np.unique(self.comps, return_counts=True)
        reached = self.labels != 0
        key = np.stack([self.comps[reached], self.labels[reached]], axis=1)
        per_group = np.unique(key, axis=0, return_counts=True)[1] if len(key) else np.zeros(0)
        pairs = int((per_comp * (per_comp - 1) // 2).sum())
        completed = int((per_group * (per_group - 1) // 2).sum())
        return pairs, completed

    def partners(self, a: int) -> np.ndarray:
        """The endpoints that complete a pair with ``a``."""
        same = (self.comps == self.comps[a]) & (self.labels == self.labels[a])
        same[a] = False
        return np.flatnonzero(same) if self.labels[a] != 0 else np.zeros(0, np.int64)

    def with_completed_pairs(self) -> np.ndarray:
        """Endpoints with at least one completed pair, in order."""
        reached = self.labels != 0
        key = self.comps * (int(self.labels.max(initial=0)) + 1) + self.labels
        _, inverse, counts = np.unique(key, return_inverse=True, return_counts=True)
        return np.flatnonzero(reached & (counts[inverse] > 1))

    def failed_pairs(self, limit: int) -> np.ndarray:
        """Up to ``limit`` failed pairs ``(a, b)``, ``a < b``, in order of ``a``; the search
        stops once it has found as many as :meth:`pair_counts` says there are."""
        pairs, completed = self.pair_counts()
        limit = min(limit, pairs - completed)
        out: list[np.ndarray] = []
        found = 0
        members = {c: np.flatnonzero(self.comps == c) for c in np.unique(self.comps)}
        for a in range(len(self.comps)):
            if found >= limit:
                break
            m = members[int(self.comps[a])]
            b = m[m > a]
            if self.labels[a] != 0:
                b = b[self.labels[b] != self.labels[a]]
            if len(b):
                b = b[: limit - found]
                out.append(np.stack([np.full(len(b), a), b], axis=1))
                found += len(b)
        return np.concatenate(out).astype(np.int64) if out else np.zeros((0, 2), np.int64)


def path_analysis(
    ideal: OccupancyGrid,
    generated: OccupancyGrid,
    *,
    robot_radius_m: float = ROBOT_RADIUS_M,
    min_branch_m: float = DEFAULT_MIN_BRANCH_M,
    unknown_traversable: bool = False,
    endpoint_tolerance_m: float | None = None,
    max_path_sources: int = 16,
    max_failed_listed: int = 100_000,
    start: tuple[float, ...] | None = None,
    reachable: Reachable | None = None,
    ideal_graph: VoronoiGraph | None = None,
) -> PathAnalysis:
    """Path analysis of a generated map against the ideal (Collins et al., DESIGN section 8.3).

    1. Endpoints: the nodes (junctions and dead ends) of the ideal map's Voronoi graph that lie
       on the reachable space R. Every unordered pair of endpoints connected in the ideal graph
       is a path the map should allow.
    2. False negatives: a pair fails when the generated map has no path between its two
       endpoints through traversable cells: free (or unknown, with ``unknown_traversable``)
       cells with clearance >= ``robot_radius_m``, moving by edge and diagonal steps, a
       diagonal step only between two traversable edge neighbours (as
       :func:`mapbench.kernels.grid_distances`, so the components are 4-connected). A labelling
       of the traversable components answers every pair exactly. An endpoint that is not
       traversable in the generated map stands for the nearest traversable generated cell
       within ``endpoint_tolerance_m`` (default: the robot radius), or failing that, the first
       traversable generated cell walking back from it along its ideal graph edges, among the
       cells whose ideal clearance exceeds the endpoint's by at most ``endpoint_tolerance_m``;
       without one, every pair of that endpoint fails. The tolerance is mapbench's addition:
       dead ends lie at the very edge of the reachable space, in corners, where a one-cell
       difference in a wall would otherwise fail every pair of the endpoint although a robot
       can still get there. Measured in the plane alone it depends on the corner's angle: at
       an acute point of half-angle a the clearance grows by only sin(a) per metre along the
       spur, so walls 0.1 m too thick move the reachable end back 0.1 / sin(a) m (0.32 m at
       the star's 36-degree points, beyond a 0.26 m tolerance; 0.14 m in a right-angled
       corner); the walk back along the edge makes it a tolerance on the walls' position, the
       same at any angle. For
       completed pairs, the ratio of the shortest path length in the generated map to that in
       the ideal map (grid paths as above), from up to ``max_path_sources`` sources.
    3. False positives: an edge of the generated map's Voronoi graph collides when any of its
       cells is occupied in the ideal map or has an ideal clearance below ``robot_radius_m``.
       A generated map with no Voronoi graph has no false-positive rate (NaN, with a
       :class:`~mapbench.metrics.MetricWarning`): 0 colliding edges of 0 is no evidence that
       the map invents no path.
    4. Breaches (mapbench's addition, a false-positive measure a trivial map cannot game):
       the share of the generated map's traversable cells that are ideal walls or closer than
       ``robot_radius_m`` to a non-free ideal cell (:attr:`PathAnalysis.breach_rate`), and the
       share of ideal wall cells that are traversable in the generated map
       (:attr:`PathAnalysis.wall_crossing_rate`). An all-free map has the medial axis of its
       rectangle for a graph (the grid's border is an obstacle) and breaches almost
       everywhere; a map whose traversable space is the ideal's or inside it has no breach.

    Parameters
    ----------
    ideal, generated : OccupancyGrid
        The ideal map holds only 0, 0.5 and 1 (:func:`~mapbench.metrics.check_ideal`); the
        generated map is put on the ideal grid first.
    robot_radius_m, min_branch_m, unknown_traversable
        Graph settings (see :func:`mapbench.kernels.voronoi_graph`); ``unknown_traversable``
        applies to the generated map only: unknown ideal cells are never traversable.
    endpoint_tolerance_m : float, optional
        How far an endpoint may be moved onto the generated map's traversable space (default:
        ``robot_radius_m``).
    max_path_sources : int, optional
        Path length ratios are measured from at most this many source endpoints, spread evenly
        over the endpoints, to every endpoint they complete a pair with (default 16): each
        source costs one shortest-path search per map.
    max_failed_listed : int, optional
        At most this many failed pairs are listed (all are counted).
    start, reachable, ideal_graph
        Which component is R, or R and the ideal graph precomputed.

    References
    ----------
    .. [1] J. Collins, S. Eaton, M. Mansfield, D. Haskett and E. O'Sullivan, "Developing a
       Benchmarking Framework for Map Building Paradigms", University of Limerick.
    .. [2] H. Choset and J. Burdick, "Sensor-Based Exploration: The Hierarchical Generalized
       Voronoi Graph", IJRR 19(2) (2000) 96-125.
    """
    check_ideal(ideal)
    radius = check_length(robot_radius_m, "robot_radius_m")
    branch = check_length(min_branch_m, "min_branch_m")
    if isinstance(max_path_sources, bool) or not isinstance(max_path_sources, int):
        raise InvalidInputError(f"max_path_sources must be an integer, got {max_path_sources!r}")
    if max_path_sources < 0:
        raise InvalidInputError(f"max_path_sources must be >= 0, got {max_path_sources}")
    tol = (
        radius
        if endpoint_tolerance_m is None
        else check_length(endpoint_tolerance_m, "endpoint_tolerance_m")
    )
    gen = on_ideal_grid(ideal, generated)
    reach = reachable or _reachable_space(ideal, robot_radius_m=radius, start=start)
    ig = ideal_graph or voronoi_graph(ideal, robot_radius_m=radius, min_branch_m=branch)
    side = ideal_side(ideal, reach, ig, radius)
    # R is handed over (no reference left here): generated_side drops it before its last and
    # largest step, the generated map's Voronoi graph.
    handed = [reach]
    del reach, reachable
    return generated_side(
        side,
        handed,
        gen,
        radius=radius,
        branch=branch,
        unknown_traversable=unknown_traversable,
        tol=tol,
        max_path_sources=max_path_sources,
        max_failed_listed=max_failed_listed,
    )


@dataclass(frozen=True)
class IdealSide:
    """What the path analysis takes from the ideal map alone (:func:`ideal_side`).

    Attributes
    ----------
    ideal : OccupancyGrid
    graph : VoronoiGraph
        The ideal map's Voronoi graph.
    keep : (K,) ndarray of int64
        The graph's nodes on R, the endpoints, as node indices.
    endpoints : (K, 2) ndarray of int64
        Their ``[row, col]``.
    components : (K,) ndarray of int64
        The ideal graph component of each endpoint.
    bad_bits : ndarray of uint8
        ``np.packbits`` of the flat mask of cells a robot cannot stand on in the ideal map:
        occupied, or clearance below the robot radius.
    wall_cells : int
        Occupied ideal cells.
    clearance : (ndarray, ndarray), optional
        The ideal clearance [cells] at every node of the graph and at every cell of its
        ``edge_cells_flat`` (for walking back from an endpoint); None: measured in windows
        around the cells when needed.
    distances : dict of int to ndarray, optional
        Ideal path lengths from an endpoint (the key) to every endpoint of its component, in
        endpoint order (see :meth:`ideal_distances`); None: no memo, each search stops at the
        targets it is asked for.
    """

    ideal: OccupancyGrid
    graph: VoronoiGraph = field(repr=False)
    keep: np.ndarray
    endpoints: np.ndarray
    components: np.ndarray
    bad_bits: np.ndarray = field(repr=False)
    wall_cells: int
    clearance: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)
    distances: dict[int, np.ndarray] | None = field(default=None, repr=False)

    def bad(self) -> np.ndarray:
        """The cells of :attr:`bad_bits` as a (rows, cols) bool mask (a new array)."""
        shape = self.ideal.shape
        n = shape[0] * shape[1]
        return np.unpackbits(self.bad_bits, count=n).reshape(shape).view(np.bool_)

    def members(self, a: int) -> np.ndarray:
        """The endpoints of the component of endpoint ``a``, ``a`` among them, in order."""
        return np.flatnonzero(self.components == self.components[a])

    def ideal_distances(self, reach: Reachable, a: int, targets: np.ndarray) -> np.ndarray:
        """Ideal path lengths [m] over R from endpoint ``a`` to the endpoints ``targets`` (all
        of ``a``'s component). With a memo, the search runs once per source to every endpoint
        of the component and is kept; a settled distance does not depend on when the search
        stops, so the values are those of a search to ``targets`` alone."""
        cols = self.ideal.spec.cols
        flat = self.endpoints[:, 0] * cols + self.endpoints[:, 1]
        res = self.ideal.resolution_m
        if self.distances is None:
            return grid_distances_to(reach.mask, [int(flat[a])], flat[targets], resolution_m=res)
        if a not in self.distances:
            m = self.members(a)
            self.distances[a] = grid_distances_to(
                reach.mask, [int(flat[a])], flat[m], resolution_m=res
            )
        return self.distances[a][np.searchsorted(self.members(a), targets)]


def default_sources(components: np.ndarray, max_path_sources: int) -> np.ndarray:
    """The sources :func:`path_analysis` picks when every endpoint completes its pairs: up to
    ``max_path_sources`` spread evenly over the endpoints that have a partner."""
    return _pick_sources(
        _Groups(components, np.ones(len(components))).with_completed_pairs(), max_path_sources
    )


def _pick_sources(sources: np.ndarray, max_path_sources: int) -> np.ndarray:
    if len(sources) > max_path_sources:
        pick = np.linspace(0, len(sources) - 1, max_path_sources).round().astype(int)
        sources = sources[np.unique(pick)] if max_path_sources else sources[:0]
    return sources


def ideal_side(
    ideal: OccupancyGrid,
    reach: Reachable,
    graph: VoronoiGraph,
    radius: float,
    *,
    memo: bool = False,
) -> IdealSide:
    """The ideal map's part of the path analysis: endpoints, their components, the cells a
    robot cannot stand on (see :class:`IdealSide`); ``memo`` keeps the ideal searches and
    measures the ideal clearance along the graph at once (one distance transform)."""
    on_r = (
        reach.mask[graph.node_cells[:, 0], graph.node_cells[:, 1]]
        if graph.n_nodes
        else np.zeros(0, bool)
    )
    keep = np.flatnonzero(on_r)
    bad = reach.clearance_below(radius)
    walls = ideal.occupied
    np.logical_or(bad, walls, out=bad)
    clear = None
    if memo:
        # In cells, as the windows of _clearance_at measure it: sqrt of a whole number.
        c = clearance(reach._free(), resolution_m=1.0)
        cells = graph.edge_cells_flat
        clear = (c[graph.node_cells[:, 0], graph.node_cells[:, 1]], c[cells[:, 0], cells[:, 1]])
        del c
    return IdealSide(
        ideal=ideal,
        graph=graph,
        keep=keep,
        endpoints=graph.node_cells[keep],
        components=graph.node_components()[keep],
        bad_bits=np.packbits(bad.reshape(-1)),
        wall_cells=int(np.count_nonzero(walls)),
        clearance=clear,
        distances={} if memo else None,
    )


def generated_side(
    side: IdealSide,
    handed: list[Reachable],
    gen: OccupancyGrid,
    *,
    radius: float,
    branch: float,
    unknown_traversable: bool,
    tol: float,
    max_path_sources: int,
    max_failed_listed: int,
) -> PathAnalysis:
    """The path analysis of ``gen`` (on the ideal grid) against the ideal's :class:`IdealSide`;
    ``handed`` holds R, which is taken out of it (and so released, when the caller kept no
    other reference) before the generated map's Voronoi graph."""
    ideal = side.ideal
    reach = handed.pop()
    ig = side.graph
    res = ideal.resolution_m
    keep, endpoints, comps = side.keep, side.endpoints, side.components
    gen_trav = traversable(gen, robot_radius_m=radius, unknown_traversable=unknown_traversable)
    labels, _ = label_u32(gen_trav, connectivity=4)  # the components grid_distances moves in
    # Each endpoint in the generated map: itself, or the nearest traversable cell within tol,
    # or the first traversable cell back along its ideal edges within tol of its clearance.
    snapped = _snap(endpoints, gen_trav, tol / res)
    lost = np.flatnonzero(snapped[:, 0] < 0)
    if len(lost):
        clear = side.clearance
        ideal_free = reach._free() if clear is None else None
        for i in lost:
            cell = _retreat(ig, int(keep[i]), ideal_free, gen_trav, tol / res, clear)
            if cell is not None:
                snapped[i] = cell
        del ideal_free
    end_labels = np.where(
        snapped[:, 0] >= 0, labels[snapped[:, 0].clip(0), snapped[:, 1].clip(0)], 0
    )
    del labels
    snapped = np.where(snapped >= 0, snapped, endpoints)
    # Pairs are counted, not listed: an endpoint pairs with every other endpoint of its ideal
    # graph component, and a pair is completed when both ends share a generated label (not 0).
    groups = _Groups(comps, end_labels)
    n_pairs, n_completed = groups.pair_counts()
    failed = groups.failed_pairs(max_failed_listed)

    # Path length ratios: one search per source in each map, from up to max_path_sources
    # sources spread evenly over the endpoints with a completed pair, to each endpoint they
    # complete a pair with.
    cols = ideal.spec.cols
    flat_gen = snapped[:, 0] * cols + snapped[:, 1]
    sources = _pick_sources(groups.with_completed_pairs(), max_path_sources)
    ratios = []
    for a in sources:
        targets = groups.partners(int(a))
        # Searches that stop once every target is settled (the same distances).
        di = side.ideal_distances(reach, int(a), targets)
        dg = grid_distances_to(gen_trav, [int(flat_gen[a])], flat_gen[targets], resolution_m=res)
        ok = np.isfinite(di) & (di > 0)
        ratios.append(dg[ok] / di[ok])

    bad = side.bad()
    walls = ideal.occupied
    n_trav = int(np.count_nonzero(gen_trav))
    n_walls = side.wall_cells
    np.logical_and(walls, gen_trav, out=walls)
    n_crossed = int(np.count_nonzero(walls))
    del walls
    np.logical_and(gen_trav, bad, out=gen_trav)
    n_breach = int(np.count_nonzero(gen_trav))
    del gen_trav
    if not n_trav:
        warn_undefined("the breach rate is undefined: the generated map has no traversable cell")
    # R is not needed past here: when the caller handed it over, it goes now.
    del reach
    gg = voronoi_graph(
        gen, robot_radius_m=radius, min_branch_m=branch, unknown_traversable=unknown_traversable
    )
    if not gg.n_edges:
        warn_undefined(
            "the false-positive rate is undefined: the generated map has no Voronoi graph"
        )
    colliding = np.flatnonzero(gg.edges_touching(bad)).tolist()
    total = float(gg.edge_lengths_m.sum())
    coll_len = float(gg.edge_lengths_m[colliding].sum()) if colliding else 0.0
    return PathAnalysis(
        endpoints=endpoints,
        pairs=n_pairs,
        failed_pair_count=n_pairs - n_completed,
        failed_pairs=failed,
        path_length_ratios=np.concatenate(ratios) if ratios else np.zeros(0),
        edges=gg.n_edges,
        colliding_edges=colliding,
        colliding_length_m=coll_len,
        total_length_m=total,
        traversable_cells=n_trav,
        breaching_cells=n_breach,
        wall_cells=n_walls,
        crossed_wall_cells=n_crossed,
        ideal_graph=ig,
        generated_graph=gg,
    )
