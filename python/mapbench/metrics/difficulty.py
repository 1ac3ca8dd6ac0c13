"""Environment difficulty: how hard a world is to map, from its ideal map alone (the extension
announced by Collins et al.)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import shapely
import shapely.affinity
from shapely.geometry import MultiPolygon, Polygon
from shapely.geometry.base import BaseGeometry

from mapbench.grid import OccupancyGrid
from mapbench.kernels import VoronoiGraph, voronoi_graph
from mapbench.metrics.common import (
    ROBOT_RADIUS_M,
    Reachable,
    _reachable_space,
    check_ideal,
    check_length,
)
from mapbench.metrics.paths import DEFAULT_MIN_BRANCH_M
from mapbench.worlds.geometry import Corner, World, corners_of

if TYPE_CHECKING:
    from numpy.typing import NDArray

__all__ = ["Difficulty", "environment_difficulty", "free_space_geometry"]

#: Edges of the corner-angle histogram [degrees].
ANGLE_BINS_DEG = tuple(range(0, 361, 30))

# Douglas-Peucker tolerance of a map outline [cells]. A cell is free when its centre is, so the
# staircase outline of a straight wall at any angle lies within a band sqrt(2) cells wide
# around it, and a chord between two of its vertices within sqrt(2) of every other; the tip of
# an acute corner is cut off by about a cell more. Two cells straighten both (the rotated
# square and the star of tests/test_metrics.py); smaller features are below the map's detail.
_SIMPLIFY_CELLS = 2.0


def free_space_geometry(grid: OccupancyGrid, *, simplify: bool = True) -> BaseGeometry:
    """The free cells of a map as polygons in world coordinates, their outlines simplified
    with Douglas-Peucker at a tolerance of two cells (so the staircase of an oblique wall
    becomes one straight side).

    Douglas-Peucker keeps the first vertex of a ring (the ends of a line are its anchors), so
    each ring is first rotated to start at a vertex that is a corner of the contour itself:
    the sharpest vertex of the ring simplified once from its lowest-leftmost vertex (see
    ``_start_at_corner``); after simplification that vertex is dropped too where it lies
    within the tolerance of the line between its neighbours. A ring started elsewhere, say
    halfway along a wall, would keep that point as a corner and could drop a real one near
    it. Free regions less than about three cells wide lose their corners at this tolerance.

    References
    ----------
    .. [1] D. H. Douglas and T. K. Peucker, "Algorithms for the reduction of the number of
       points required to represent a digitized line or its caricature", Cartographica 10(2)
       (1973) 112-122.
    """
    spec = grid.spec
    free = grid.free
    # One box per run of free cells in a row, in grid-local metres.
    padded = np.zeros((free.shape[0], free.shape[1] + 2), np.int8)
    padded[:, 1:-1] = free
    diff = np.diff(padded, axis=1)
    rows, starts = np.nonzero(diff == 1)
    _, ends = np.nonzero(diff == -1)
    res = spec.resolution_m
    boxes = shapely.box(starts * res, rows * res, ends * res, (rows + 1) * res)
    geom = shapely.union_all(boxes)
    if simplify:
        tolerance = _SIMPLIFY_CELLS * res
        geom = _polygons_mapped(geom, lambda ring: _start_at_corner(ring, tolerance))
        geom = shapely.simplify(geom, tolerance, preserve_topology=True)
        geom = _polygons_mapped(geom, lambda ring: _drop_straight_start(ring, tolerance))
    c, s = math.cos(spec.origin_yaw_rad), math.sin(spec.origin_yaw_rad)
    return shapely.affinity.affine_transform(geom, [c, -s, s, c, spec.origin_x_m, spec.origin_y_m])


def _polygons_mapped(
    geom: BaseGeometry, f: Callable[[NDArray[np.float64]], NDArray[np.float64]]
) -> BaseGeometry:
    """``geom`` with ``f`` applied to the (closed) coordinates of every ring of its polygons; a
    polygon that ``f`` would make invalid is kept as it was."""
    polys = [geom] if isinstance(geom, Polygon) else list(getattr(geom, "geoms", []))
    out = []
    for p in polys:
        if not isinstance(p, Polygon) or p.is_empty:
            continue
        mapped = Polygon(
            f(np.asarray(p.exterior.coords)), [f(np.asarray(r.coords)) for r in p.interiors]
        )
        out.append(mapped if mapped.is_valid else p)
    return out[0] if len(out) == 1 else MultiPolygon(out)


def _start_at_corner(ring: NDArray[np.float64], tolerance: float) -> NDArray[np.float64]:
    """The closed ring rotated to start (and end) at a vertex that is surely a corner: the
    sharpest vertex of the ring simplified once from its lowest-leftmost vertex (a vertex of
    its convex hull, so a corner of the contour, but on a staircase possibly a step beside the
    true corner rather than the corner itself)."""
    open_ring = ring[:-1]
    start = int(np.lexsort((open_ring[:, 1], open_ring[:, 0]))[0])
    rotated = np.roll(open_ring, -start, axis=0)
    line = shapely.LineString(np.vstack([rotated, rotated[:1]]))
    simple = np.asarray(shapely.simplify(line, tolerance, preserve_topology=False).coords)[:-1]
    if len(simple) >= 3:
        to_prev = np.roll(simple, 1, axis=0) - simple
        to_next = np.roll(simple, -1, axis=0) - simple
        cos = (to_prev * to_next).sum(axis=1) / (np.hypot(*to_prev.T) * np.hypot(*to_next.T)).clip(
            1e-300
        )
        sharpest = simple[int(np.argmax(cos))]  # the smallest angle between the two edges
        # Douglas-Peucker keeps input vertices, so the sharpest one is in the ring as it is.
        at = np.flatnonzero((rotated == sharpest).all(axis=1))
        if at.size:
            rotated = np.roll(rotated, -int(at[0]), axis=0)
    return np.vstack([rotated, rotated[:1]])


def _drop_straight_start(ring: NDArray[np.float64], tolerance: float) -> NDArray[np.float64]:
    """The closed ring without its first vertex when that lies within ``tolerance`` of the
    segment between its neighbours (Douglas-Peucker's test, which never sees the anchor)."""
    open_ring = ring[:-1]
    if len(open_ring) <= 3:
        return ring
    (ax, ay), (px, py), (bx, by) = open_ring[-1], open_ring[0], open_ring[1]
    dx, dy = bx - ax, by - ay
    length = math.hypot(dx, dy)
    if length == 0 or abs(dx * (py - ay) - dy * (px - ax)) / length > tolerance:
        return ring
    return np.vstack([open_ring[1:], open_ring[1:2]])


@dataclass(frozen=True)
class Difficulty:
    """Difficulty figures of an environment (see :func:`environment_difficulty`)."""

    cycles: int
    total_path_m: float
    dead_ends: int
    junctions: int
    narrowest_passage_m: float
    free_area_m2: float
    reachable_area_m2: float
    corners: dict[str, int]
    corner_angle_histogram: tuple[int, ...]
    corner_source: str
    graph: VoronoiGraph = field(repr=False)
    corner_list: tuple[Corner, ...] = field(repr=False, default=())

    def to_dict(self) -> dict[str, Any]:
        """The figures as plain JSON values."""
        return {
            "cycles": self.cycles,
            "total_path_m": self.total_path_m,
            "dead_ends": self.dead_ends,
            "junctions": self.junctions,
            "narrowest_passage_m": self.narrowest_passage_m,
            "free_area_m2": self.free_area_m2,
            "reachable_area_m2": self.reachable_area_m2,
            "corners": dict(self.corners),
            "corner_angle_bins_deg": list(ANGLE_BINS_DEG),
            "corner_angle_histogram": list(self.corner_angle_histogram),
            "corner_source": self.corner_source,
        }


def environment_difficulty(
    ideal: OccupancyGrid,
    *,
    world: World | None = None,
    robot_radius_m: float = ROBOT_RADIUS_M,
    min_branch_m: float = DEFAULT_MIN_BRANCH_M,
    start: tuple[float, ...] | None = None,
    reachable: Reachable | None = None,
    ideal_graph: VoronoiGraph | None = None,
) -> Difficulty:
    """How hard an environment is to map and navigate, from its ideal map.

    From the ideal map's Voronoi graph restricted to the reachable space R: the number of
    independent cycles (edges - nodes + components), the total path distance (sum of edge
    lengths), dead ends and junctions, and the narrowest passage (twice the smallest
    clearance, measured between cell centres, along the edges between two junctions: NaN when
    there is none, as in a star whose branches all end in dead ends). Also the free area, the
    area of R, and the corners of the walls with their angle seen from free space (from the vector
    world when given, otherwise from the map's free-space outline simplified with
    Douglas-Peucker): counts of acute (< 90 degrees), right, obtuse (90 to 180) and reflex
    (> 180) corners and a histogram in 30-degree bins. Acute corners and long cycles are what
    make sonar mapping hard: acute corners reflect specularly, cycles need loop closing.

    The ideal map holds only 0, 0.5 and 1 (:func:`~mapbench.metrics.check_ideal`; an
    :class:`~mapbench.errors.InvalidInputError` otherwise).

    References
    ----------
    .. [1] J. Collins et al., "Developing a Benchmarking Framework for Map Building Paradigms",
       University of Limerick (environment difficulty as future work).
    """
    check_ideal(ideal)
    radius = check_length(robot_radius_m, "robot_radius_m")
    branch = check_length(min_branch_m, "min_branch_m")
    reach = reachable or _reachable_space(ideal, robot_radius_m=radius, start=start)
    g = ideal_graph or voronoi_graph(ideal, robot_radius_m=radius, min_branch_m=branch)
    on_r = reach.mask[g.node_cells[:, 0], g.node_cells[:, 1]] if g.n_nodes else np.zeros(0, bool)
    edge_on_r = on_r[g.edges[:, 0]] & on_r[g.edges[:, 1]] if g.n_edges else np.zeros(0, bool)
    comps = g.node_components()[on_r]
    n_nodes, n_edges = int(on_r.sum()), int(edge_on_r.sum())
    n_comps = len(set(comps.tolist()))
    kinds = [k for k, keep in zip(g.node_kinds, on_r, strict=True) if keep]
    # Passages between places: edges whose ends are both junctions or loop nodes (branches to
    # dead ends always taper to the robot radius and say nothing of the passages).
    through = np.array(
        [g.node_kinds[a] != "dead_end" and g.node_kinds[b] != "dead_end" for a, b in g.edges],
        bool,
    ).reshape(-1)
    clear = g.edge_min_clearance_m[edge_on_r & through] if g.n_edges else np.zeros(0)
    if world is not None:
        corner_list, source = world.corners(), "world geometry"
    else:
        outline = free_space_geometry(ideal)
        corner_list = corners_of(outline, tolerance_m=ideal.resolution_m)
        source = "map outline"
    counts = {"acute": 0, "right": 0, "obtuse": 0, "reflex": 0}
    for c in corner_list:
        counts[c.kind] += 1
    angles = np.degrees([c.angle_rad for c in corner_list])
    hist, _ = np.histogram(angles, bins=ANGLE_BINS_DEG)
    res2 = ideal.resolution_m**2
    return Difficulty(
        cycles=n_edges - n_nodes + n_comps,
        total_path_m=float(g.edge_lengths_m[edge_on_r].sum()),
        dead_ends=kinds.count("dead_end"),
        junctions=kinds.count("junction"),
        narrowest_passage_m=float(2 * clear.min()) if clear.size else math.nan,
        free_area_m2=ideal.free_area_m2,
        reachable_area_m2=float(reach.mask.sum()) * res2,
        corners=counts,
        corner_angle_histogram=tuple(int(h) for h in hist),
        corner_source=source,
        graph=g,
        corner_list=tuple(corner_list),
    )
