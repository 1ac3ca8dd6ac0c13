"""Worlds: the ground truth a robot is simulated in and a map is scored against.

A :class:`World` is vector geometry: the free space a robot can be in (a shapely polygon,
possibly with holes), walls of a given thickness around it, and a start pose. Its ideal map is
:meth:`World.rasterise`, a grid of {0 free, 0.5 unknown, 1 occupied}. A :class:`MapWorld` is a
map file used as a world (DESIGN section 2): its occupied cells are the walls and its ideal map
is the file's grid thresholded to {0, 0.5, 1}.

Both kinds share one small protocol: ``name``, ``description``, ``start``, ``rasterise()`` and
``describe()``.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Point, Polygon
from shapely.geometry.polygon import orient

from mapbench import checks
from mapbench.errors import InvalidInputError, MapbenchError
from mapbench.grid import MAX_COORDINATE_M, MAX_YAW_RAD, UNKNOWN, GridSpec, OccupancyGrid
from mapbench.kernels import check_length, check_resolution, distance_transform, fill_polygons
from mapbench.worlds.materials import (
    MAX_MATERIALS,
    Material,
    Surface,
    check_material,
    material_p0,
)

if TYPE_CHECKING:
    from numpy.typing import NDArray
    from shapely.geometry.base import BaseGeometry

__all__ = ["DEFAULT_RESOLUTION_M", "Corner", "MapWorld", "MaterialMap", "World"]

#: The name of a world's enclosing walls in :meth:`World.with_materials`.
WALLS = "walls"


#: Cell size of an ideal map when none is asked for [m].
DEFAULT_RESOLUTION_M = 0.05

#: Default grid size limit of :meth:`World.rasterise` [cells] (2^28, a 1 GiB float32 array).
MAX_CELLS = 1 << 28

# Two vertex angles closer than this are the same angle (a corner within it of pi/2 is right,
# within it of pi is no corner at all) [rad]. Vector worlds are drawn on exact coordinates, so
# only rounding error has to be absorbed.
_ANGLE_TOL_RAD = 1e-6

# The most a map outline's corner tolerance may widen "right" [rad]: 22.5 degrees.
_MAX_MAP_TOL_RAD = math.pi / 8

# A mitre join reaches 1 / sin(angle / 2) wall thicknesses from the corner's vertex; shapely
# clips it beyond its limit (default 5, corners sharper than 23 degrees). The limit is raised
# above the need of a world's sharpest corner so that no acute corner is clipped; this floor is
# the default's.
_MIN_MITRE_LIMIT = 5.0

Pose = tuple[float, float, float]


def _check_resolution(resolution_m: object) -> float:
    return check_resolution(resolution_m, "resolution_m")  # type: ignore[arg-type]


def _check_pose(start: object, what: str) -> Pose:
    try:
        items = list(start)  # type: ignore[call-overload]
    except TypeError:
        items = []
    if len(items) != 3:
        raise InvalidInputError(f"{what} must be (x_m, y_m, theta_rad), got {checks.short(start)}")
    x, y, theta = (
        checks.real(v, f"{what} {axis}", low=-limit, high=limit)
        for v, axis, limit in zip(
            items,
            ("x_m", "y_m", "theta_rad"),
            (MAX_COORDINATE_M, MAX_COORDINATE_M, MAX_YAW_RAD),
            strict=True,
        )
    )
    return (x, y, theta)


def _polygons_of(geom: BaseGeometry) -> list[Polygon]:
    if isinstance(geom, Polygon):
        return [] if geom.is_empty else [geom]
    if isinstance(geom, MultiPolygon):
        return [p for p in geom.geoms if not p.is_empty]
    # A difference of polygons can come back as a collection holding slivers of lower
    # dimension; only the areas are space.
    return [p for g in getattr(geom, "geoms", ()) for p in _polygons_of(g)]


def _rings_of(geom: BaseGeometry) -> list[NDArray[np.float64]]:
    """Every boundary ring of the polygons in ``geom``, as ``(K, 2)`` arrays, oriented with the
    polygon's inside on the left (exteriors counter-clockwise, holes clockwise)."""
    rings = []
    for poly in (orient(p, sign=1.0) for p in _polygons_of(geom)):
        rings.append(np.asarray(poly.exterior.coords, np.float64)[:, :2])
        rings.extend(np.asarray(r.coords, np.float64)[:, :2] for r in poly.interiors)
    return rings


def _as_polygon(item: object, what: str) -> Polygon:
    """A valid, non-empty polygon from a shapely polygon or a list of ``(x_m, y_m)`` points."""
    if isinstance(item, Polygon):
        poly = item
    else:
        pts = np.asarray(item, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 3:
            raise InvalidInputError(f"{what} must be a list of at least 3 (x_m, y_m) points")
        if not np.isfinite(pts).all():
            raise InvalidInputError(f"{what} holds non-finite coordinates")
        poly = Polygon(pts)
    if not poly.is_valid:
        raise InvalidInputError(f"{what} is not a simple polygon: {shapely.is_valid_reason(poly)}")
    if poly.is_empty or poly.area <= 0:
        raise InvalidInputError(f"{what} has no area")
    return poly


def _dilate8(mask: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """``mask`` grown by one cell in all 8 directions (cells beyond the edge count as False)."""
    rows, cols = mask.shape
    padded = np.zeros((rows + 2, cols + 2), dtype=bool)
    padded[1:-1, 1:-1] = mask
    out = np.zeros_like(mask)
    for dr in (0, 1, 2):
        for dc in (0, 1, 2):
            out |= padded[dr : dr + rows, dc : dc + cols]
    return out


@dataclass(frozen=True)
class Corner:
    """A vertex of a world's free-space boundary.

    Parameters
    ----------
    x_m, y_m : float
        Its position [m].
    angle_rad : float
        The angle of free space at the vertex, in (0, 2 pi) [rad]: below pi/2 an acute corner
        (the tip of a wedge of free space), above pi a reflex one (a wall corner poking into
        free space).
    """

    x_m: float
    y_m: float
    angle_rad: float
    #: How far the angle may be from pi/2 for the corner to count as right [rad]: rounding
    #: error for vector geometry, the uncertainty left by the outline's simplification for a
    #: map (see :func:`corners_of`).
    tolerance_rad: float = _ANGLE_TOL_RAD

    @property
    def kind(self) -> str:
        """``"acute"``, ``"right"``, ``"obtuse"`` (between pi/2 and pi) or ``"reflex"``."""
        if abs(self.angle_rad - math.pi / 2) <= self.tolerance_rad:
            return "right"
        if self.angle_rad < math.pi / 2:
            return "acute"
        return "obtuse" if self.angle_rad < math.pi else "reflex"


def _ring_corners(ring: NDArray[np.float64], tolerance_m: float | None) -> list[Corner]:
    """Corners of a ring that has free space on its left (drop the repeated closing point
    first), skipping vertices where the boundary runs straight on."""
    pts = [tuple(p) for p in ring]
    # Collinear vertices are dropped one by one: removing one leaves its neighbours' lines
    # unchanged, so a single sweep to a fixed point finds them all.
    changed = True
    while changed and len(pts) > 3:
        changed = False
        for i in range(len(pts)):
            angle = _angle_at(pts[i - 1], pts[i], pts[(i + 1) % len(pts)])
            if abs(angle - math.pi) <= _ANGLE_TOL_RAD:
                del pts[i]
                changed = True
                break
    n = len(pts)
    corners = []
    for i in range(n):
        prev, here, nxt = pts[i - 1], pts[i], pts[(i + 1) % n]
        tol = _ANGLE_TOL_RAD
        if tolerance_m is not None:
            # Each edge's ends may lie up to tolerance_m off the true wall, which turns an edge
            # of length L by up to about atan(tolerance_m / L).
            lengths = (math.dist(prev, here), math.dist(here, nxt))
            tol = min(sum(math.atan2(tolerance_m, length) for length in lengths), _MAX_MAP_TOL_RAD)
        corners.append(Corner(here[0], here[1], _angle_at(prev, here, nxt), tol))
    return corners


def corners_of(free: BaseGeometry, *, tolerance_m: float | None = None) -> list[Corner]:
    """Every corner of the boundary rings of a free-space geometry (polygon or multipolygon),
    with the angle seen from free space (see :class:`Corner`).

    ``tolerance_m``, for an outline traced from a grid, is how far its vertices may lie off
    the true walls (about one cell: they are corners of the cells along the wall, within
    sqrt(2) / 2 cells of it). It widens what counts as a right corner by the angle that
    leaves uncertain, ``atan(tolerance_m / L1) + atan(tolerance_m / L2)`` for the corner's
    edges of lengths L1 and L2, at most 22.5 degrees (so right and 45-degree corners stay
    apart)."""
    return [c for ring in _rings_of(free) for c in _ring_corners(ring[:-1], tolerance_m)]


def _angle_at(
    prev: tuple[float, float], vertex: tuple[float, float], nxt: tuple[float, float]
) -> float:
    """The angle swept counter-clockwise from the outgoing edge to the incoming edge's reverse:
    the angle on the left of a boundary walked ``prev -> vertex -> nxt``, in [0, 2 pi)."""
    ax, ay = nxt[0] - vertex[0], nxt[1] - vertex[1]
    bx, by = prev[0] - vertex[0], prev[1] - vertex[1]
    return math.atan2(ax * by - ay * bx, ax * bx + ay * by) % (2 * math.pi)


@dataclass(frozen=True, eq=False)
class MaterialMap:
    """The sonar materials of an ideal map's cells (what the sonar kernel reads at a hit).

    Attributes
    ----------
    index : (rows, cols) ndarray of uint8
        Per cell: 0 for the sonar's default material (``[sonar] surface``), ``k >= 1`` for
        ``p0[k - 1]``.
    p0 : tuple of float
        The diffuse-echo probability at normal incidence of each index from 1, distinct.
    """

    index: NDArray[np.uint8] = field(repr=False)
    p0: tuple[float, ...]


@dataclass(frozen=True)
class World:
    """A vector world: free space, walls around it, and a start pose.

    Parameters
    ----------
    name : str
        Short identifier (``"star"``).
    description : str
        One line for listings.
    free : shapely Polygon or MultiPolygon
        The space a robot can be in [m]: the union of the free polygons minus the obstacles.
    wall_thickness_m : float, optional
        Thickness of the walls that enclose free space [m], finite and > 0 (default 0.2).
        Obstacles and gaps between free regions no wider than twice this become solid walls;
        wider ones keep an unknown interior.
    start : (x_m, y_m, theta_rad)
        The robot's start pose; ``(x_m, y_m)`` must lie inside ``free``.
    wall_material : str or float, optional
        The sonar material of every wall (a name of :data:`mapbench.sim.SURFACES` or ``p0`` in
        [0, 1]); default ``None``, the sonar's own (``[sonar] surface``).
    surfaces : tuple of Surface, optional
        Named parts of the walls (:class:`~mapbench.worlds.materials.Surface`: a region and a
        material or ``None``), distinct names other than ``"walls"``; :meth:`from_polygons`
        makes one per obstacle, ``"obstacle 0"``, ``"obstacle 1"``, ...

    Use :meth:`from_polygons` to build one from lists of points, :meth:`with_materials` to
    give its walls and obstacles materials, and :meth:`material_map` for the materials cell by
    cell.

    Examples
    --------
    >>> w = World.from_polygons("box", "a 1 m room", free=[[(0, 0), (1, 0), (1, 1), (0, 1)]],
    ...                         start=(0.5, 0.5, 0.0))
    >>> w.free_area_m2, w.bounds
    (1.0, (-0.2, -0.2, 1.2, 1.2))
    >>> g = w.rasterise(0.1)
    >>> int(g.free.sum()), int(g.occupied.sum())
    (100, 96)
    """

    name: str
    description: str
    free: BaseGeometry = field(repr=False)
    wall_thickness_m: float = 0.2
    start: Pose = (0.0, 0.0, 0.0)
    wall_material: Material | None = None
    surfaces: tuple[Surface, ...] = ()

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise InvalidInputError(
                f"World.name must be a non-empty string, got {checks.short(self.name)}"
            )
        if not isinstance(self.description, str):
            raise InvalidInputError("World.description must be a string")
        polys = _polygons_of(self.free) if isinstance(self.free, shapely.Geometry) else []
        if not polys or not self.free.is_valid:
            raise InvalidInputError(
                f"world {checks.short(self.name)}: free space must be a valid, non-empty polygon"
            )
        # One canonical form: a MultiPolygon only when there are several parts, exterior rings
        # counter-clockwise and holes clockwise, so free space is always on a ring's left.
        oriented = [orient(p, sign=1.0) for p in polys]
        free = oriented[0] if len(oriented) == 1 else MultiPolygon(oriented)
        object.__setattr__(self, "free", free)
        t = check_length(
            self.wall_thickness_m,
            f"world {checks.short(self.name)}: wall_thickness_m",
            positive=True,
        )
        object.__setattr__(self, "wall_thickness_m", t)
        start = _check_pose(self.start, f"world {checks.short(self.name)}: start")
        if not free.contains(Point(start[0], start[1])):
            raise InvalidInputError(
                f"world {checks.short(self.name)}: start ({start[0]:g}, {start[1]:g}) is not "
                "inside free space"
            )
        object.__setattr__(self, "start", start)
        if self.wall_material is not None:
            what = f"world {checks.short(self.name)}: {WALLS}"
            object.__setattr__(self, "wall_material", check_material(self.wall_material, what))
        surfaces = tuple(self.surfaces)
        seen = {WALLS}
        for s in surfaces:
            if not isinstance(s, Surface):
                raise InvalidInputError(
                    f"world {checks.short(self.name)}: surfaces must be Surface objects, got "
                    f"{type(s).__name__}"
                )
            if s.name in seen:
                raise InvalidInputError(
                    f"world {checks.short(self.name)}: two surfaces are called "
                    f"{checks.short(s.name)}"
                )
            seen.add(s.name)
        object.__setattr__(self, "surfaces", surfaces)

    def with_materials(self, materials: dict[str, object]) -> World:
        """This world with sonar materials given to its walls and obstacles by name.

        Parameters
        ----------
        materials : dict
            ``{object: material}``: the object ``"walls"`` (every wall, the default for those
            of no other object) or a surface's name (``"obstacle 0"``, ...); the material a
            name of :data:`mapbench.sim.SURFACES`, ``p0`` in [0, 1], or ``None`` for the
            sonar's default.

        Raises
        ------
        InvalidInputError
            Naming the world and the object, for an object the world does not have or a
            material that is neither a known name nor a number in [0, 1].

        Examples
        --------
        >>> w = World.from_polygons("box", "a 2 m room with a crate",
        ...                         free=[[(0, 0), (2, 0), (2, 2), (0, 2)]],
        ...                         obstacles=[[(1.2, 1.2), (1.6, 1.2), (1.6, 1.6), (1.2, 1.6)]],
        ...                         start=(0.5, 0.5, 0.0))
        >>> rough = w.with_materials({"walls": "mirror", "obstacle 0": "rough"})
        >>> rough.material_map(0.1).p0
        (0.0, 0.95)
        >>> w.material_map(0.1) is None
        True
        """
        if not isinstance(materials, dict):
            raise InvalidInputError(
                f"world {checks.short(self.name)}: materials must be a dict of object: material"
            )
        names = [WALLS, *(s.name for s in self.surfaces)]
        checked: dict[str, Material | None] = {}
        for obj, material in materials.items():
            if obj not in names:
                raise InvalidInputError(
                    f"world {checks.short(self.name)}: no object {checks.short(obj)} to give a "
                    f"material; its objects are {', '.join(names)}"
                )
            what = f"world {checks.short(self.name)}: {obj}"
            checked[obj] = None if material is None else check_material(material, what)
        wall = checked.get(WALLS, self.wall_material)
        surfaces = tuple(
            Surface(s.name, s.region, checked.get(s.name, s.material)) for s in self.surfaces
        )
        return replace(self, wall_material=wall, surfaces=surfaces)

    def material_map(self, resolution_m: float = DEFAULT_RESOLUTION_M) -> MaterialMap | None:
        """The sonar materials of the cells of :meth:`rasterise`'s grid, or ``None`` when the
        world gives none (every surface then has the sonar's default material).

        Every non-free cell takes ``wall_material`` (when set), then each surface with a
        material in turn its cells (those whose centre lies in its region, as
        :meth:`rasterise` decides a cell by its centre), a later surface over an earlier one;
        the rest keep index 0, the sonar's default.
        """
        given = [s for s in self.surfaces if s.material is not None]
        if self.wall_material is None and not given:
            return None
        spec = self.grid_spec(resolution_m)
        solid = ~fill_polygons(spec, _rings_of(self.free))
        index = np.zeros(spec.shape, np.uint8)
        table: list[float] = []

        def code(material: Material, what: str) -> int:
            p0 = material_p0(material, what)
            if p0 not in table:
                if len(table) == MAX_MATERIALS:
                    raise InvalidInputError(
                        f"world {checks.short(self.name)}: more than {MAX_MATERIALS} distinct "
                        "materials"
                    )
                table.append(p0)
            return table.index(p0) + 1

        if self.wall_material is not None:
            index[solid] = code(self.wall_material, f"world {checks.short(self.name)}: walls")
        for s in given:
            cells = solid & fill_polygons(spec, _rings_of(s.region))
            index[cells] = code(s.material, f"world {checks.short(self.name)}: {s.name}")  # type: ignore[arg-type]
        return MaterialMap(index, tuple(table))

    @classmethod
    def from_polygons(
        cls,
        name: str,
        description: str,
        *,
        free: Iterable[Sequence[tuple[float, float]] | Polygon],
        obstacles: Iterable[Sequence[tuple[float, float]] | Polygon] = (),
        wall_thickness_m: float = 0.2,
        start: Sequence[float],
        materials: dict[str, object] | None = None,
    ) -> World:
        """A world whose free space is the union of ``free`` minus the union of ``obstacles``.

        Parameters
        ----------
        name, description : str
            As for :class:`World`.
        free, obstacles : iterable of polygons
            Each a list of ``(x_m, y_m)`` points (closing edge implied) or a shapely Polygon.
            Free polygons may overlap or share edges; they are merged.
        wall_thickness_m : float, optional
            [m], default 0.2.
        start : (x_m, y_m, theta_rad)
            Start pose, inside free space.
        materials : dict, optional
            Sonar materials of the walls and obstacles, as :meth:`with_materials` takes them:
            the obstacles are the surfaces ``"obstacle 0"``, ``"obstacle 1"``, ... in order.
        """
        free_polys = [
            _as_polygon(p, f"world {checks.short(name)}: free polygon {i}")
            for i, p in enumerate(free)
        ]
        if not free_polys:
            raise InvalidInputError(f"world {checks.short(name)}: needs at least one free polygon")
        obstacle_polys = [
            _as_polygon(p, f"world {checks.short(name)}: obstacle {i}")
            for i, p in enumerate(obstacles)
        ]
        space = shapely.union_all(free_polys)
        if obstacle_polys:
            space = space.difference(shapely.union_all(obstacle_polys))
        world = cls(
            name,
            description,
            space,
            wall_thickness_m,
            _check_pose(start, f"world {checks.short(name)}: start"),
            surfaces=tuple(Surface(f"obstacle {i}", p) for i, p in enumerate(obstacle_polys)),
        )
        return world if materials is None else world.with_materials(materials)

    @cached_property
    def walls(self) -> BaseGeometry:
        """The walls: everything within ``wall_thickness_m`` of free space that is not free.

        Free space is grown with mitre joins so that convex corners of free space (the tips of
        acute wedges) are backed by a full-thickness square-cut wall rather than a rounded or
        bevelled one that would be thinner than ``wall_thickness_m`` along the corner's
        bisector. The mitre limit is set from the world's sharpest corner so none is clipped.
        """
        sharpest = min((c.angle_rad for c in self.corners()), default=math.pi)
        limit = _MIN_MITRE_LIMIT
        if sharpest < math.pi:
            limit = max(limit, 1.01 / math.sin(sharpest / 2))
        grown = self.free.buffer(self.wall_thickness_m, join_style="mitre", mitre_limit=limit)
        return grown.difference(self.free)

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """``(min_x_m, min_y_m, max_x_m, max_y_m)`` of the walls, the world's whole extent."""
        return tuple(float(v) for v in self.walls.bounds)  # type: ignore[return-value]

    @property
    def free_area_m2(self) -> float:
        """Exact area of free space [m²]."""
        return float(self.free.area)

    @property
    def perimeter_m(self) -> float:
        """Length of free space's boundary, holes included [m]."""
        return float(self.free.length)

    def corners(self) -> list[Corner]:
        """Every corner of free space's boundary rings (outer walls and obstacles), with the
        angle seen from free space; points where the boundary runs straight on are skipped.

        Curved boundaries (round pillars) are polygons here, so each of their vertices is a
        shallow reflex corner.
        """
        return corners_of(self.free)

    def describe(self) -> dict[str, Any]:
        """A summary for listings: name, description, size [m], free area [m²], start pose,
        wall thickness [m], perimeter [m] and corner counts by kind."""
        x0, y0, x1, y1 = self.bounds
        counts = {"acute": 0, "right": 0, "obtuse": 0, "reflex": 0}
        for c in self.corners():
            counts[c.kind] += 1
        return {
            "name": self.name,
            "description": self.description,
            "kind": "vector",
            "width_m": x1 - x0,
            "height_m": y1 - y0,
            "free_area_m2": self.free_area_m2,
            "perimeter_m": self.perimeter_m,
            "start": self.start,
            "wall_thickness_m": self.wall_thickness_m,
            "corners": counts,
        }

    def grid_spec(self, resolution_m: float = DEFAULT_RESOLUTION_M) -> GridSpec:
        """The grid :meth:`rasterise` draws on (see there); checks ``resolution_m``."""
        res = _check_resolution(resolution_m)
        x0, y0, x1, y1 = self.bounds
        # Origins on whole multiples of the resolution make grids of resolutions that divide
        # one another nest cell for cell; the extra cell each side keeps every wall cell off
        # the grid's edge.
        c0, r0 = math.floor(x0 / res) - 1, math.floor(y0 / res) - 1
        c1, r1 = math.ceil(x1 / res) + 1, math.ceil(y1 / res) + 1
        return GridSpec(res, c0 * res, r0 * res, 0.0, rows=r1 - r0, cols=c1 - c0)

    def rasterise(
        self, resolution_m: float = DEFAULT_RESOLUTION_M, *, max_cells: int = MAX_CELLS
    ) -> OccupancyGrid:
        """The ideal map: free space 0, walls 1, everything else (solid interiors, outside the
        building) 0.5.

        Parameters
        ----------
        resolution_m : float, optional
            Cell edge [m], finite and > 0 (default 0.05).
        max_cells : int, optional
            Refuse a grid of more cells than this before allocating it (default 2^28).

        Returns
        -------
        OccupancyGrid
            Holding only {0, 0.5, 1}. Its origin lies on whole multiples of ``resolution_m``,
            one cell beyond the walls' lower-left extent, so a grid at 0.1 m covers exactly
            four cells of the grid at 0.05 m.

        Notes
        -----
        A cell takes the state of the region holding its centre (exact even-odd filling of
        the vector geometry). Then every unknown cell 8-adjacent to a free cell becomes
        occupied: a wall thinner than a cell, or crossed diagonally, can have no cell centre
        in it, and free space would touch unknown space directly; this closing makes the walls
        watertight at any resolution, so no free cell is ever 8-adjacent to an unknown one.
        """
        spec = self.grid_spec(resolution_m)
        if spec.cells > max_cells:
            raise InvalidInputError(
                f"world {checks.short(self.name)} at {spec.resolution_m:g} m needs {spec.rows} x "
                f"{spec.cols} = {spec.cells} cells, more than max_cells={max_cells}"
            )
        data = np.full(spec.shape, UNKNOWN, np.float32)
        data[fill_polygons(spec, _rings_of(self.walls))] = 1.0
        free = fill_polygons(spec, _rings_of(self.free))
        data[free] = 0.0
        data[_dilate8(free) & (data == UNKNOWN)] = 1.0
        return OccupancyGrid(data, spec)


def _clearance_start(grid: OccupancyGrid, what: str) -> Pose:
    """Centre of the free cell farthest from every non-free cell (cells beyond the grid's edge
    count as non-free); ties go to the lowest flat index."""
    free = grid.free
    if not free.any():
        raise MapbenchError(f"{what} has no free cell to start in")
    blocked = np.ones((free.shape[0] + 2, free.shape[1] + 2), dtype=bool)
    blocked[1:-1, 1:-1] = ~free
    clearance = distance_transform(blocked, resolution_m=grid.resolution_m)[1:-1, 1:-1]
    clearance[~free] = -1.0
    row, col = np.unravel_index(int(np.argmax(clearance)), free.shape)
    x, y = grid.spec.cell_to_world(int(row), int(col))
    return (x, y, 0.0)


def _block_any(mask: NDArray[np.bool_], k: int) -> NDArray[np.bool_]:
    """Whether each ``k`` x ``k`` block of ``mask`` (the last ones cut at the edges) holds a
    True cell. No padded copy is made, so the memory is that of ``mask`` whatever ``k``."""
    rows_any = np.logical_or.reduceat(mask, np.arange(0, mask.shape[0], k), axis=0)
    return np.logical_or.reduceat(rows_any, np.arange(0, mask.shape[1], k), axis=1)


def _block_reduce(data: NDArray[np.float32], k: int) -> NDArray[np.float32]:
    """Trinary ``data`` reduced by ``k`` x ``k`` blocks, occupied before free before unknown;
    the top and right edges are padded with unknown to whole blocks (cells outside the map
    are unknown, so a block cut at the edge reduces as its cells inside do)."""
    out_r, out_c = -(-data.shape[0] // k), -(-data.shape[1] // k)
    out = np.full((out_r, out_c), UNKNOWN, np.float32)
    if data.size:
        out[_block_any(data < UNKNOWN, k)] = 0.0
        out[_block_any(data > UNKNOWN, k)] = 1.0
    return out


@dataclass(frozen=True, eq=False)
class MapWorld:
    """A map file used as a world: its occupied cells are the walls.

    Parameters
    ----------
    name, description : str
        As for :class:`World`.
    grid : OccupancyGrid
        The ideal map, already trinary (use :meth:`from_grid`, which thresholds).
    start : (x_m, y_m, theta_rad)
        Start pose; :meth:`from_grid` takes the free cell of largest clearance.

    Examples
    --------
    >>> from mapbench.grid import GridSpec, OccupancyGrid
    >>> g = OccupancyGrid([[1, 1, 1], [1, 0, 1], [1, 1, 1]], GridSpec(0.5))
    >>> MapWorld.from_grid("cell", g).start
    (0.75, 0.75, 0.0)
    """

    name: str
    description: str
    grid: OccupancyGrid = field(repr=False)
    start: Pose = (0.0, 0.0, 0.0)

    @classmethod
    def from_grid(cls, name: str, grid: OccupancyGrid, *, description: str = "") -> MapWorld:
        """A world of ``grid`` thresholded at 0.5, starting (theta 0) at the centre of the free
        cell farthest from any non-free cell (ties: the lowest ``row * cols + col``).

        Raises
        ------
        MapbenchError
            If the grid has no free cell.
        """
        if not isinstance(grid, OccupancyGrid):
            raise InvalidInputError(f"grid must be an OccupancyGrid, got {type(grid).__name__}")
        if not isinstance(name, str) or not name:
            raise InvalidInputError(
                f"MapWorld name must be a non-empty string, got {checks.short(name)}"
            )
        ideal = grid.trinary()
        start = _clearance_start(ideal, f"map world {checks.short(name)}")
        return cls(name, description or f"map {name}", ideal, start)

    @classmethod
    def from_file(cls, path: str | os.PathLike[str]) -> MapWorld:
        """The world of a map file (ROS map YAML or .npz), named after the file's stem."""
        from mapbench.mapfiles import read_map

        p = Path(path)
        return cls.from_grid(p.stem, read_map(p), description=f"map file {os.fspath(path)}")

    @property
    def resolution_m(self) -> float:
        """The map's native cell edge [m]."""
        return self.grid.resolution_m

    @property
    def free_area_m2(self) -> float:
        """Area of the free cells [m²]."""
        return self.grid.free_area_m2

    def rasterise(self, resolution_m: float | None = None) -> OccupancyGrid:
        """The ideal map at the native resolution (``None``) or an integer multiple of it.

        A coarse cell covering k x k native cells is occupied if any of them is, else free if
        any is, else unknown. Occupied first keeps walls watertight: in a native map where no
        free cell touches an unknown one, any block holding both free and unknown cells holds
        a wall cell between them, so a coarse free cell never touches a coarse unknown one
        either. (Free first would open a gap wherever a thin wall shares a block with free
        space.) The price: a passage narrower than about two coarse cells may close. Rows and
        columns are padded with unknown at the top and right to whole blocks.

        Raises
        ------
        InvalidInputError
            If ``resolution_m`` is not a positive whole multiple of the native resolution.
        """
        native = self.grid.resolution_m
        if resolution_m is None:
            return self.grid
        res = _check_resolution(resolution_m)
        k = round(res / native)
        if k < 1 or not math.isclose(k * native, res, rel_tol=1e-9, abs_tol=0.0):
            raise InvalidInputError(
                f"map world {checks.short(self.name)}: resolution_m={res:g} is not a whole "
                f"multiple of the map's native resolution {native:g} m"
            )
        if k == 1:
            return self.grid
        spec = self.grid.spec
        data = _block_reduce(self.grid.data, k)
        return OccupancyGrid(
            data, GridSpec(k * native, *spec.origin, rows=data.shape[0], cols=data.shape[1])
        )

    def material_map(self, resolution_m: float | None = None) -> None:
        """``None``: a map file's walls all have one material, the sonar's default
        (``[sonar] surface``)."""
        return None

    def describe(self) -> dict[str, Any]:
        """A summary like :meth:`World.describe`, from the grid: no perimeter, wall thickness
        or corner counts (a grid has no exact corners; the difficulty metrics find them from
        its contours)."""
        spec = self.grid.spec
        return {
            "name": self.name,
            "description": self.description,
            "kind": "map",
            "width_m": spec.width_m,
            "height_m": spec.height_m,
            "free_area_m2": self.free_area_m2,
            "start": self.start,
            "resolution_m": spec.resolution_m,
        }
