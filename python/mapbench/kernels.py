"""Grid kernels shared by every stage: distance transform, polygon filling.

Each function checks and converts its input here, then calls one strictly typed kernel in
``mapbench._core`` that releases the GIL. Inputs are never modified.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np

from mapbench import _core, checks
from mapbench.errors import InvalidInputError, ResourceLimitError
from mapbench.grid import MAX_RESOLUTION_M, MIN_RESOLUTION_M, GridSpec, OccupancyGrid

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

__all__ = [
    "RayCaster",
    "RayHits",
    "VoronoiGraph",
    "cast_rays",
    "clearance",
    "distance_transform",
    "fill_polygons",
    "grid_distances",
    "grid_distances_to",
    "label",
    "line_of_sight",
    "seen_from",
    "shortest_path",
    "traversable",
    "traversable_free",
    "voronoi_graph",
]

#: Node kinds of a :class:`VoronoiGraph`, by the code the kernel returns.
NODE_KINDS = ("dead_end", "junction", "loop", "isolated")

#: The largest length any kernel takes (a range, a radius, a tolerance) [m]: a million km. Within
#: it, a length divided by a cell size (at least ``MIN_RESOLUTION_M``) stays finite.
MAX_LENGTH_M = 1e9


def _as_mask(
    mask: ArrayLike, name: str, bytes_per_cell: int = 1, *, in_place: bool = False
) -> NDArray[np.uint8]:
    """``mask`` as C-contiguous 0/1 bytes, after checking that the copy and the kernel's
    ``bytes_per_cell`` of working memory fit: a broadcast view claims any shape in a few
    bytes, and its copy would be made before any kernel could refuse it. With ``in_place``,
    for a kernel that only tests its bytes for zero, a C-contiguous boolean array is its own
    bytes, not copied (a boolean holds 0 or 1, or any non-zero byte where it is a view of
    other bytes)."""
    arr = checks.as_array(mask, name)
    if arr.ndim != 2:
        raise InvalidInputError(f"{name} must be a 2-D array, got shape {arr.shape}")
    checks.check_allocation(arr.size * (1 + bytes_per_cell), name)
    if in_place and arr.dtype == np.bool_ and arr.flags.c_contiguous:
        return arr.view(np.uint8)
    if arr.dtype != np.bool_:
        if not np.issubdtype(arr.dtype, np.number):
            raise InvalidInputError(f"{name} must be boolean, got dtype {arr.dtype}")
        if np.issubdtype(arr.dtype, np.floating) and not np.isfinite(arr).all():
            raise InvalidInputError(f"{name} holds non-finite values")
        arr = arr != 0
    return np.ascontiguousarray(arr, dtype=np.uint8)


def _empty(shape: tuple[int, ...], what: str) -> NDArray[np.float64]:
    """``np.empty(shape)`` of float64, its failure a ResourceLimitError naming ``what``."""
    try:
        return np.empty(shape, dtype=np.float64)
    except MemoryError as e:
        n = math.prod(shape)
        raise ResourceLimitError(
            f"{what} needs {n * 8 / (1 << 30):.1f} GiB ({n} elements), more than can be allocated"
        ) from e


def distance_transform(
    obstacles: ArrayLike, *, resolution_m: float = 1.0, return_indices: bool = False
) -> Any:
    """Exact Euclidean distance from every cell to the nearest obstacle cell.

    Parameters
    ----------
    obstacles : (M, N) array_like of bool
        True (non-zero) at obstacle cells.
    resolution_m : float, optional
        Cell edge [m]; distances are in cells times this.
    return_indices : bool, optional
        Also return the ``(row, col)`` of a nearest obstacle of each cell, as a ``(2, M, N)``
        int64 array (like ``scipy.ndimage.distance_transform_edt``; -1 where there is none).

    Returns
    -------
    distance : (M, N) ndarray of float64
        0 on obstacles; ``inf`` everywhere when there is no obstacle at all.
    indices : (2, M, N) ndarray of int64
        Only with ``return_indices``.

    Notes
    -----
    Equals ``scipy.ndimage.distance_transform_edt(~obstacles) * resolution_m`` bit for bit,
    computed in linear time by the separable algorithm of Felzenszwalb and Huttenlocher: exact
    vertical distances, then per row the lower envelope of parabolas, here split at the row's
    obstacles (each run of free cells needs only its own columns and its two bounding
    obstacles). Without ``return_indices`` a C-contiguous boolean ``obstacles`` is read in
    place, and the result is allocated by NumPy (which asks for huge pages for large arrays)
    and written once.

    References
    ----------
    .. [1] P. F. Felzenszwalb and D. P. Huttenlocher, "Distance Transforms of Sampled
       Functions", Theory of Computing 8 (2012) 415-428.

    Examples
    --------
    >>> d = distance_transform([[1, 0, 0], [0, 0, 0]], resolution_m=0.5)
    >>> d.round(3).tolist()
    [[0.0, 0.5, 1.0], [0.5, 0.707, 1.118]]
    """
    res = check_resolution(resolution_m, "resolution_m")
    if not return_indices:
        m = _as_mask(obstacles, "obstacles", 8, in_place=True)
        # Allocated by NumPy, which gives a large array huge pages (see the kernel's note).
        out = _empty(m.shape, "the distance transform's distances")
        _core.distance_transform_into(m, res, out)
        return out
    m = _as_mask(obstacles, "obstacles", 24)
    dist, flat = _core.distance_transform(m, res, True)
    assert flat is not None
    cols = m.shape[1]
    idx = np.where(flat >= 0, np.stack([flat // max(cols, 1), flat % max(cols, 1)]), -1)
    return dist, idx


def fill_polygons(spec: GridSpec, rings: Sequence[ArrayLike]) -> NDArray[np.bool_]:
    """Cells of ``spec`` whose centres lie inside the region the rings bound (even-odd rule).

    Parameters
    ----------
    spec : GridSpec
        The grid.
    rings : sequence of (K, 2) array_like of float
        Closed rings of world points ``(x_m, y_m)`` (the closing edge is implied). Holes are
        rings inside rings.

    Returns
    -------
    (rows, cols) ndarray of bool

    Notes
    -----
    A cell is inside when its centre is (scanline filling with half-open edges), so the result
    is exact at any resolution and two polygons that share an edge never share a cell.

    Examples
    --------
    >>> from mapbench.grid import GridSpec
    >>> fill_polygons(GridSpec(1.0, rows=3, cols=3), [[(0, 0), (2, 0), (2, 2), (0, 2)]]).sum()
    np.int64(4)
    """
    if not isinstance(spec, GridSpec):
        raise InvalidInputError(f"spec must be a GridSpec, got {type(spec).__name__}")
    checks.check_allocation(spec.cells, f"a {spec.rows} x {spec.cols} polygon mask")
    arrays = []
    for i, ring in enumerate(rings):
        a = np.ascontiguousarray(checks.as_array(ring, f"ring {i}", np.float64))
        if a.ndim != 2 or a.shape[1] != 2:
            raise InvalidInputError(f"ring {i} must be a (K, 2) array of (x_m, y_m), got {a.shape}")
        if not np.isfinite(a).all():
            raise InvalidInputError(f"ring {i} holds non-finite coordinates")
        arrays.append(a)
    return _core.fill_even_odd(spec._tuple(), arrays).view(np.bool_)


def label(mask: ArrayLike, *, connectivity: int = 8) -> tuple[NDArray[np.int64], int]:
    """Connected components of the True cells.

    Parameters
    ----------
    mask : (M, N) array_like of bool
    connectivity : {8, 4}
        Neighbourhood: 8 (edges and corners) or 4 (edges only).

    Returns
    -------
    labels : (M, N) ndarray of int64
        0 on background, 1..n on the components, numbered in raster order of each
        component's first cell (as ``scipy.ndimage.label`` numbers them).
    n : int
        Number of components.

    Examples
    --------
    >>> labels, n = label([[1, 0, 0], [0, 1, 0]])
    >>> n, labels.tolist()
    (1, [[1, 0, 0], [0, 1, 0]])
    >>> label([[1, 0, 0], [0, 1, 0]], connectivity=4)[1]
    2
    """
    labels, n = _label_u32(mask, connectivity, 16)
    return labels.astype(np.int64), n


def label_u32(mask: ArrayLike, *, connectivity: int = 8) -> tuple[NDArray[np.uint32], int]:
    """:func:`label` with the kernel's uint32 labels (4 bytes a cell, not 8)."""
    return _label_u32(mask, connectivity, 8)


def _label_u32(
    mask: ArrayLike, connectivity: int, bytes_per_cell: int
) -> tuple[NDArray[np.uint32], int]:
    """The labelling, after checking that the mask's copy and ``bytes_per_cell`` of labels
    (and their copy, for :func:`label`) fit."""
    if connectivity not in (4, 8):
        raise InvalidInputError(f"connectivity must be 4 or 8, got {checks.short(connectivity)}")
    m = _as_mask(mask, "mask", bytes_per_cell)
    labels, n = _core.label(m, connectivity == 8)
    return labels, int(n)


def clear_of_nonfree(
    free: NDArray[np.bool_], *, resolution_m: float, min_m: float
) -> NDArray[np.bool_]:
    """``clearance(free, resolution_m=resolution_m) >= min_m``: the cells at least ``min_m``
    from every non-free cell and from the grid's border (cells outside the grid are not free),
    the same values without the 8-byte-a-cell distance map (the kernel keeps 4 bytes a cell and
    one row of distances)."""
    m = np.ascontiguousarray(free, dtype=np.bool_).view(np.uint8)
    return _core.clear_of_nonfree(m, float(resolution_m), float(min_m)).view(np.bool_)


def clearance(free: ArrayLike, *, resolution_m: float = 1.0) -> NDArray[np.float64]:
    """Distance of every cell to the nearest non-free cell [m], where the cells outside the grid
    count as non-free: the world ends at the grid's border, so a map cannot claim free space
    beyond it.

    Parameters
    ----------
    free : (M, N) array_like of bool
        True at free cells.
    resolution_m : float, optional
        Cell edge [m].

    Returns
    -------
    (M, N) ndarray of float64
        ``min(distance_transform(~free), d_border) * resolution_m``, with ``d_border`` of cell
        ``[r, c]`` the distance to the nearest cell outside, ``min(r + 1, M - r, c + 1, N - c)``
        cells.

    Examples
    --------
    >>> clearance([[1, 1, 1, 1], [1, 1, 1, 1], [1, 1, 1, 0]]).round(3).tolist()
    [[1.0, 1.0, 1.0, 1.0], [1.0, 2.0, 1.414, 1.0], [1.0, 1.0, 1.0, 0.0]]
    """
    m = _as_mask(free, "free")
    d = distance_transform(m == 0, resolution_m=resolution_m)
    rows, cols = m.shape
    r, c = np.arange(rows), np.arange(cols)
    np.minimum(d, (np.minimum(r + 1, rows - r) * float(resolution_m))[:, None], out=d)
    np.minimum(d, (np.minimum(c + 1, cols - c) * float(resolution_m))[None, :], out=d)
    return d


def grid_distances(
    traversable: ArrayLike, sources: Sequence[int] | ArrayLike, *, resolution_m: float = 1.0
) -> NDArray[np.float64]:
    """Shortest path lengths from a set of source cells through traversable cells.

    Paths are 8-connected: a step to an edge neighbour costs ``resolution_m``, a diagonal step
    ``sqrt(2) * resolution_m`` and is allowed only when both edge neighbours it passes between
    are traversable (no cutting of corners). Dijkstra's algorithm.

    Parameters
    ----------
    traversable : (M, N) array_like of bool
    sources : sequence of int
        Flat indices ``row * N + col`` of the sources, each traversable.
    resolution_m : float

    Returns
    -------
    (M, N) ndarray of float64
        0 at the sources, ``inf`` where no path exists (and on non-traversable cells).

    References
    ----------
    .. [1] E. W. Dijkstra, "A note on two problems in connexion with graphs", Numerische
       Mathematik 1 (1959) 269-271.
    """
    res = check_resolution(resolution_m, "resolution_m")
    m = _as_mask(traversable, "traversable", 16)
    src = _flat_indices(sources, "sources", m.size)
    try:
        return _core.grid_distances(m, src, res)
    except ValueError as e:
        raise InvalidInputError(str(e)) from None


def grid_distances_to(
    traversable: ArrayLike,
    sources: Sequence[int] | ArrayLike,
    targets: Sequence[int] | ArrayLike,
    *,
    resolution_m: float = 1.0,
) -> NDArray[np.float64]:
    """:func:`grid_distances` at the flat ``targets`` only, in their order: the same values,
    from a search that stops once every target is settled.

    Returns
    -------
    (len(targets),) ndarray of float64
    """
    res = check_resolution(resolution_m, "resolution_m")
    m = _as_mask(traversable, "traversable", 16)
    src = _flat_indices(sources, "sources", m.size)
    tgt = _flat_indices(targets, "targets", m.size)
    try:
        return _core.grid_distances_to(m, src, tgt, res)
    except ValueError as e:
        raise InvalidInputError(str(e)) from None


def _flat_indices(values: Any, name: str, cells: int) -> NDArray[np.int64]:
    """Flat cell indices as C-contiguous int64, each checked in ``0 .. cells - 1``."""
    arr = checks.as_array(values, name)
    if (
        arr.size
        and arr.dtype.kind not in "iu"
        and (
            arr.dtype.kind != "O"
            or not all(
                isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in arr.flat
            )
        )
    ):
        raise InvalidInputError(f"{name} must be whole cell indices, got {checks.short(values)}")
    flat = arr.ravel()
    if flat.dtype.kind in "iu":
        outside = flat[(flat < 0) | (flat >= cells)] if flat.size else flat
        bad = outside[:1].tolist()
    else:  # Python integers beyond int64, compared exactly
        bad = [v for v in flat.tolist() if not 0 <= v < cells][:1]
    if bad:
        raise InvalidInputError(
            f"{name}: cell index {checks.short(bad[0])} lies outside the grid's {cells} cells"
        )
    return np.ascontiguousarray(flat, dtype=np.int64)


def _flat(cell: Sequence[int], shape: tuple[int, ...], name: str) -> int:
    try:
        r, c = (checks.integer(v, name) for v in cell)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name} must be (row, col), got {checks.short(cell)}") from None
    if not (0 <= r < shape[0] and 0 <= c < shape[1]):
        raise InvalidInputError(f"{name} {(r, c)} lies outside the {shape[0]} x {shape[1]} grid")
    return r * shape[1] + c


def shortest_path(
    traversable: ArrayLike, source: Sequence[int], target: Sequence[int]
) -> NDArray[np.int64]:
    """A shortest path of cells from ``source`` to ``target`` (``(row, col)`` each) through the
    traversable cells, with the steps of :func:`grid_distances`.

    Returns
    -------
    (K, 2) ndarray of int64
        ``[row, col]`` of each cell, source first; empty when the target cannot be reached.
    """
    m = _as_mask(traversable, "traversable", 16)
    a, b = _flat(source, m.shape, "source"), _flat(target, m.shape, "target")
    try:
        flat = _core.shortest_path(m, a, b)
    except ValueError as e:
        raise InvalidInputError(str(e)) from None
    return np.stack([flat // m.shape[1], flat % m.shape[1]], axis=1)


def line_of_sight(occluders: ArrayLike, a: Sequence[int], b: Sequence[int]) -> bool:
    """Whether the straight segment between the centres of cells ``a`` and ``b`` crosses no
    occluder cell other than ``b`` (a segment through a corner touches the cells on both sides
    of it; see ``mapbench-core``'s ``visibility::line_of_sight``)."""
    m = _as_mask(occluders, "occluders")
    return bool(_core.line_of_sight(m, _flat(a, m.shape, "a"), _flat(b, m.shape, "b")))


def seen_from(
    region: ArrayLike, occluders: ArrayLike, *, range_m: float, resolution_m: float = 1.0
) -> NDArray[np.bool_]:
    """Cells a sensor standing anywhere in ``region`` could see within ``range_m``.

    A cell is seen when the straight segment from the centre of some region cell within range
    to its centre crosses no occluder cell before it (the first occluder on a line is seen,
    what lies behind it is not). Evaluated by ray casting from the region's boundary cells;
    see ``mapbench-core``'s ``visibility`` module for the sampling and its guarantees.

    Parameters
    ----------
    region, occluders : (M, N) array_like of bool
    range_m : float
        Sensing range between cell centres [m].
    resolution_m : float
        Cell size [m].

    References
    ----------
    .. [1] J. Amanatides and A. Woo, "A Fast Voxel Traversal Algorithm for Ray Tracing",
       Eurographics 1987.
    """
    res = check_resolution(resolution_m, "resolution_m")
    rng = check_length(range_m, "range_m")
    r = _as_mask(region, "region", 8)
    o = _as_mask(occluders, "occluders")
    if r.shape != o.shape:
        raise InvalidInputError(f"region {r.shape} and occluders {o.shape} differ in shape")
    range_cells = checks.finite_result(rng / res, "range_m / resolution_m")
    return _core.seen_from(r, o, range_cells).view(np.bool_)


def check_length(value: float, name: str, *, positive: bool = False) -> float:
    """A length in [0, :data:`MAX_LENGTH_M`] (``(0, MAX_LENGTH_M]`` with ``positive``) as a
    float, or an InvalidInputError (:class:`mapbench.checks.NumberError`) naming the
    argument."""
    return checks.real(value, name, low=0.0, high=MAX_LENGTH_M, low_open=positive)


def check_resolution(value: float, name: str) -> float:
    """A cell size in [:data:`~mapbench.grid.MIN_RESOLUTION_M`,
    :data:`~mapbench.grid.MAX_RESOLUTION_M`] as a float, or an InvalidInputError
    (:class:`mapbench.checks.NumberError`) naming the argument."""
    return checks.real(value, name, low=MIN_RESOLUTION_M, high=MAX_RESOLUTION_M)


def traversable_free(
    grid: OccupancyGrid, *, unknown_traversable: bool = False
) -> NDArray[np.bool_]:
    """The cells a robot may stand on before any clearance test: free cells (``p < 0.5``), and
    unknown ones (``p == 0.5``) too when ``unknown_traversable``."""
    free = grid.free
    return free | grid.unknown_cells if unknown_traversable else free


def traversable(
    grid: OccupancyGrid, *, robot_radius_m: float = 0.26, unknown_traversable: bool = False
) -> NDArray[np.bool_]:
    """Cells a robot of ``robot_radius_m`` can stand on: free (and unknown, with
    ``unknown_traversable``) cells whose distance to the nearest other cell, and to the grid's
    border, is at least the radius (cells outside the grid are not free: the world ends at the
    border). The one definition the simulator (where the robot may drive) and the path
    analysis (where a map lets it drive) share."""
    radius = check_length(robot_radius_m, "robot_radius_m")
    free = traversable_free(grid, unknown_traversable=unknown_traversable)
    clear = clear_of_nonfree(free, resolution_m=grid.resolution_m, min_m=radius)
    np.logical_and(free, clear, out=clear)
    return clear


@dataclass(frozen=True)
class VoronoiGraph:
    """The Voronoi graph of a map's traversable space (see :func:`voronoi_graph`).

    Attributes
    ----------
    spec : GridSpec
        The grid the graph lives on.
    skeleton : (rows, cols) ndarray of bool
        The skeleton cells.
    clearance_m : (rows, cols) ndarray of float64
        Distance of every cell to the nearest non-traversable cell or to the grid's border [m]
        (:func:`clearance`); computed on first access (the graph keeps the traversable cells,
        1 bit each, not this 8-byte-a-cell map).
    node_cells : (N, 2) ndarray of int64
        ``[row, col]`` of each node.
    node_kinds : tuple of str
        ``"dead_end"`` (one edge), ``"junction"`` (three or more), ``"loop"`` (a node on a cycle
        that has no junction: two edges, or one edge from the node to itself) or
        ``"isolated"`` (no edge).
    edges : (E, 2) ndarray of int64
        Node indices of each edge's ends (equal for a loop edge).
    edge_lengths_m : (E,) ndarray of float64
        Length of each edge's cell polyline [m].
    edge_min_clearance_m : (E,) ndarray of float64
        Smallest clearance along each edge [m].
    edge_cells : tuple of (K, 2) ndarray of int64
        Each edge's cells ``[row, col]``, from its first node to its second (views into
        :attr:`edge_cells_flat`).
    edge_cells_flat : (C, 2) ndarray of int64
        Every edge's cells, one edge after another.
    edge_offsets : (E + 1,) ndarray of int64
        Edge ``i``'s cells are ``edge_cells_flat[edge_offsets[i]:edge_offsets[i + 1]]``.
    """

    spec: GridSpec
    skeleton: NDArray[np.bool_] = field(repr=False)
    node_cells: NDArray[np.int64]
    node_kinds: tuple[str, ...]
    edges: NDArray[np.int64]
    edge_lengths_m: NDArray[np.float64]
    edge_min_clearance_m: NDArray[np.float64]
    edge_cells_flat: NDArray[np.int64] = field(repr=False)
    edge_offsets: NDArray[np.int64] = field(repr=False)
    #: The traversable cells the graph was computed on, ``np.packbits`` of the flat mask.
    traversable_bits: NDArray[np.uint8] = field(repr=False, compare=False)

    @cached_property
    def clearance_m(self) -> NDArray[np.float64]:
        """Distance of every cell to the nearest non-traversable cell or to the grid's border
        [m] (:func:`clearance`), computed on first access."""
        shape = (self.spec.rows, self.spec.cols)
        free = np.unpackbits(self.traversable_bits, count=shape[0] * shape[1]).reshape(shape)
        return clearance(free, resolution_m=self.spec.resolution_m)

    @property
    def edge_cells(self) -> tuple[NDArray[np.int64], ...]:
        """Each edge's cells ``[row, col]``, from its first node to its second."""
        if not self.n_edges:
            return ()
        return tuple(np.split(self.edge_cells_flat, self.edge_offsets[1:-1]))

    def edges_touching(self, mask: NDArray[np.bool_]) -> NDArray[np.bool_]:
        """For each edge, whether any of its cells is True in ``mask``."""
        if not self.n_edges:
            return np.zeros(0, bool)
        hit = mask[self.edge_cells_flat[:, 0], self.edge_cells_flat[:, 1]].astype(np.int64)
        return np.add.reduceat(hit, self.edge_offsets[:-1]) > 0

    @property
    def n_nodes(self) -> int:
        """Number of nodes."""
        return len(self.node_kinds)

    @property
    def n_edges(self) -> int:
        """Number of edges."""
        return len(self.edges)

    @property
    def node_xy(self) -> NDArray[np.float64]:
        """World ``(x_m, y_m)`` of each node, ``(N, 2)``."""
        x, y = self.spec.cell_to_world(self.node_cells[:, 0], self.node_cells[:, 1])
        return np.stack([x, y], axis=1).reshape(-1, 2)

    def edge_xy(self, i: int) -> NDArray[np.float64]:
        """World ``(x_m, y_m)`` polyline of edge ``i``, ``(K, 2)``."""
        cells = self.edge_cells_flat[self.edge_offsets[i] : self.edge_offsets[i + 1]]
        x, y = self.spec.cell_to_world(cells[:, 0], cells[:, 1])
        return np.stack([x, y], axis=1).reshape(-1, 2)

    def node_components(self) -> NDArray[np.int64]:
        """The connected component of each node (0, 1, ... in order of first node)."""
        parent = list(range(self.n_nodes))

        def find(a: int) -> int:
            while parent[a] != a:
                parent[a] = parent[parent[a]]
                a = parent[a]
            return a

        for a, b in self.edges:
            ra, rb = find(int(a)), find(int(b))
            if ra != rb:
                parent[max(ra, rb)] = min(ra, rb)
        roots: dict[int, int] = {}
        return np.array(
            [roots.setdefault(find(v), len(roots)) for v in range(self.n_nodes)], np.int64
        )

    @property
    def n_components(self) -> int:
        """Number of connected components of the graph."""
        comps = self.node_components()
        return int(comps.max()) + 1 if comps.size else 0

    @property
    def n_cycles(self) -> int:
        """Independent cycles: edges - nodes + components (the graph's cycle rank)."""
        return self.n_edges - self.n_nodes + self.n_components

    def to_dict(self) -> dict[str, Any]:
        """Nodes and edges as plain lists (for JSON)."""
        xy = self.node_xy
        return {
            "nodes": [
                {"row": int(r), "col": int(c), "x_m": float(x), "y_m": float(y), "kind": k}
                for (r, c), (x, y), k in zip(self.node_cells, xy, self.node_kinds, strict=True)
            ],
            "edges": [
                {
                    "a": int(a),
                    "b": int(b),
                    "length_m": float(length),
                    "min_clearance_m": float(clear),
                    "cells": cells.tolist(),
                }
                for cells, (a, b), length, clear in zip(
                    self.edge_cells,
                    self.edges,
                    self.edge_lengths_m,
                    self.edge_min_clearance_m,
                    strict=True,
                )
            ],
        }


def voronoi_graph(
    grid: OccupancyGrid | ArrayLike,
    *,
    robot_radius_m: float = 0.26,
    min_branch_m: float = 0.5,
    unknown_traversable: bool = False,
    resolution_m: float | None = None,
) -> VoronoiGraph:
    """The generalised Voronoi graph of a map's traversable space.

    Parameters
    ----------
    grid : OccupancyGrid or (M, N) array_like of bool
        A map (free cells ``p < 0.5`` are traversable, unknown ones too with
        ``unknown_traversable``) or a boolean mask of traversable cells.
    robot_radius_m : float, optional
        Cells closer than this to a non-traversable cell are not traversable (default 0.26 m,
        the Pioneer 3-DX).
    min_branch_m : float, optional
        Spurs (edges from a dead end to a junction) shorter than this are pruned (default
        0.5 m), and so are cycles shorter than it.
    unknown_traversable : bool, optional
        Count unknown cells as traversable (maps only).
    resolution_m : float, optional
        Cell size for a mask (default 1.0, so lengths are in cells); must be omitted for a map.

    Returns
    -------
    VoronoiGraph

    Notes
    -----
    The GVD is the set of points with two or more nearest obstacle points, where every cell
    outside the grid is an obstacle: the world ends at the grid's border, so an all-free map has
    the medial axis of its rectangle, not an empty graph. On the grid it is
    the distance-ordered homotopic thinning (Pudney 1998) of the traversable cells, anchored
    at the cells where the nearest obstacle point jumps by more than the clearance (an
    integer-medial-axis test, Hesselink & Roerdink 2008): a one-cell-wide skeleton with exactly
    the topology of the traversable space, on its ridge of clearance. Nodes are clusters of
    skeleton cells with other than two skeleton neighbours; edges are the chains between them,
    with their length (1 per step, sqrt(2) per diagonal step) and smallest clearance.

    References
    ----------
    .. [1] H. Choset and J. Burdick, "Sensor-Based Exploration: The Hierarchical Generalized
       Voronoi Graph", IJRR 19(2) (2000) 96-125.
    .. [2] C. Pudney, "Distance-Ordered Homotopic Thinning", CVIU 72(3) (1998) 404-413.
    .. [3] W. H. Hesselink and J. B. T. M. Roerdink, "Euclidean Skeletons of Digital Image and
       Volume Data in Linear Time by the Integer Medial Axis Transform", IEEE TPAMI 30(12)
       (2008) 2204-2217.

    Examples
    --------
    >>> import numpy as np
    >>> free = np.zeros((7, 22), bool); free[1:6, 1:21] = True   # a corridor 5 cells wide
    >>> g = voronoi_graph(free, robot_radius_m=0.0, min_branch_m=6.0)
    >>> g.node_kinds, g.n_edges
    (('dead_end', 'dead_end'), 1)
    """
    radius = check_length(robot_radius_m, "robot_radius_m")
    branch = check_length(min_branch_m, "min_branch_m")
    if isinstance(grid, OccupancyGrid):
        if resolution_m is not None:
            raise InvalidInputError("resolution_m is taken from the map; do not pass it")
        spec = grid.spec
        free = traversable_free(grid, unknown_traversable=unknown_traversable)
    else:
        res = 1.0 if resolution_m is None else check_resolution(resolution_m, "resolution_m")
        free = _as_mask(grid, "traversable mask", 32).view(np.bool_)
        spec = GridSpec(res, rows=free.shape[0], cols=free.shape[1])
    res = spec.resolution_m
    rows, cols = spec.rows, spec.cols
    bits = np.packbits(free.reshape(-1))
    # The grid's border is an obstacle: the kernel runs on the mask framed by one non-free cell
    # on every side (the cells outside, which the world does not extend to), as 0/1 bytes.
    framed = np.zeros((rows + 2, cols + 2), np.uint8)
    framed[1:-1, 1:-1] = free
    del free
    skel, node_cells, kinds, pairs, lengths, min_clear, cells, offsets = _core.voronoi_graph(
        framed, radius / res, branch / res
    )
    del framed
    wide = cols + 2
    return VoronoiGraph(
        spec=spec,
        skeleton=np.ascontiguousarray(skel[1:-1, 1:-1]).view(np.bool_),
        node_cells=_unframed(node_cells, wide),
        node_kinds=tuple(_NODE_KIND_NAMES[kinds]),
        edges=pairs,
        edge_lengths_m=lengths * res,
        edge_min_clearance_m=min_clear * res,
        edge_cells_flat=_unframed(cells, wide),
        edge_offsets=offsets,
        traversable_bits=bits,
    )


#: The kinds' names as an array, to name many nodes in one indexing.
_NODE_KIND_NAMES = np.array(NODE_KINDS, dtype=object)


def _unframed(flat: NDArray[np.int64], wide: int) -> NDArray[np.int64]:
    """``[row, col]`` in the grid of flat indices into the grid framed by one cell (``wide``
    columns), as an ``(N, 2)`` array."""
    rows, cols = np.divmod(flat, wide)
    out = np.empty((len(flat), 2), np.int64)
    np.subtract(rows, 1, out=out[:, 0])
    np.subtract(cols, 1, out=out[:, 1])
    return out


@dataclass(frozen=True)
class RayHits:
    """What :func:`cast_rays` found.

    Attributes
    ----------
    ranges_m : (N,) ndarray of float64
        Distance from each origin to where its ray enters the first occupied cell;
        ``max_range_m`` when it met none within range or left the grid.
    cells : (N, 2) ndarray of int64
        ``[row, col]`` of the cell hit, ``-1`` where none.
    normals : (N, 2) ndarray of float64
        Unit normal (world frame) of the cell face each ray entered, pointing back at the
        origin.
    """

    ranges_m: NDArray[np.float64]
    cells: NDArray[np.int64]
    normals: NDArray[np.float64]


class RayCaster:
    """A map prepared for many ray casts: its occupied cells (``p > 0.5``) copied once, with a
    coarse map of 8 x 8-cell blocks that lets rays leap over empty space.

    :meth:`cast` gives exactly the hits of :func:`cast_rays` (the same cells, ranges and
    normals, bit for bit), without the per-call work of preparing the map, so a batch of rays
    costs its rays only. The map is copied: changing ``grid`` afterwards does not change the
    caster.

    Parameters
    ----------
    grid : OccupancyGrid

    Notes
    -----
    Exact grid traversal (Amanatides & Woo [1]_), organised column by column along each ray's
    major axis; runs of empty blocks are passed a block at a time, reading the block map (1/64
    of the grid) instead of the cells, the empty-space skipping of hierarchical grid traversal
    (Musgrave [2]_). See ``crates/mapbench-core/src/raycast.rs``.

    References
    ----------
    .. [1] J. Amanatides and A. Woo, "A Fast Voxel Traversal Algorithm for Ray Tracing",
       Eurographics 1987.
    .. [2] F. K. Musgrave, "Grid Tracing: Fast Ray Tracing for Height Fields", Yale University
       technical report YALEU/DCS/RR-639, 1988.

    Examples
    --------
    >>> from mapbench import GridSpec, OccupancyGrid
    >>> g = OccupancyGrid([[0, 0, 0, 1]], GridSpec(0.5, rows=1, cols=4))
    >>> RayCaster(g).cast([(0.25, 0.25)], [0.0], max_range_m=5.0).ranges_m.tolist()
    [1.25]
    """

    def __init__(self, grid: OccupancyGrid) -> None:
        if not isinstance(grid, OccupancyGrid):
            raise InvalidInputError(f"grid must be an OccupancyGrid, got {type(grid).__name__}")
        checks.check_allocation(grid.spec.rows * grid.spec.cols * 2, "grid")
        self.spec = grid.spec
        self._caster = _core.RayCaster(np.ascontiguousarray(grid.occupied, np.uint8))

    def cast(
        self, origins: ArrayLike, angles: ArrayLike, *, max_range_m: float, threads: int = 0
    ) -> RayHits:
        """Casts one ray from each origin at each angle, on up to ``threads`` cores.

        Parameters
        ----------
        origins : (N, 2) array_like of float
            World ``(x_m, y_m)`` of each ray's origin.
        angles : (N,) array_like of float
            World heading of each ray [rad].
        max_range_m : float
        threads : int, optional
            Most threads to use (0, the default: all cores; a batch under 8192 rays a thread
            runs on one).

        Returns
        -------
        RayHits
        """
        spec = self.spec
        rng = check_length(max_range_m, "max_range_m")
        if isinstance(threads, bool) or not isinstance(threads, int | np.integer) or threads < 0:
            raise InvalidInputError(f"threads must be a whole number >= 0, got {threads!r}")
        o, a = _rays(origins, angles)
        # The world-to-grid conversion of the poses and the hits' conversion back happen in the
        # kernel, per ray (the same arithmetic as _local_poses and _hits, bit for bit).
        return RayHits(*self._caster.cast_world(spec._tuple(), o, a, rng, int(threads)))


def _rays(origins: ArrayLike, angles: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """World origins as a C-contiguous ``(N, 2)`` array and headings as ``(N,)``, their shapes
    checked (not their values)."""
    o = checks.as_array(origins, "origins", np.float64)
    if o.size % 2:
        raise InvalidInputError(f"origins must be (N, 2) points (x_m, y_m), got shape {o.shape}")
    o = np.ascontiguousarray(o.reshape(-1, 2))
    a = np.ascontiguousarray(checks.as_array(angles, "angles", np.float64).ravel())
    if len(o) != len(a):
        raise InvalidInputError(f"{len(o)} origins but {len(a)} angles")
    return o, a


def _local_poses(spec: GridSpec, origins: ArrayLike, angles: ArrayLike) -> NDArray[np.float64]:
    """Checked world origins and headings as grid-local ``(u, v, angle)`` rows."""
    o, a = _rays(origins, angles)
    if not (np.isfinite(o).all() and np.isfinite(a).all()):
        raise InvalidInputError("origins and angles must be finite")
    poses = np.empty((len(a), 3))
    poses[:, 0], poses[:, 1] = spec.world_to_local(o[:, 0], o[:, 1])
    np.subtract(a, spec.origin_yaw_rad, out=poses[:, 2])
    return poses


def _hits(
    spec: GridSpec,
    d: NDArray[np.float64],
    cells: NDArray[np.int64],
    normal: NDArray[np.float64],
    rng: float,
) -> RayHits:
    """The kernel's grid-local hits as world :class:`RayHits`."""
    if spec.origin_yaw_rad != 0.0:
        c, s = math.cos(spec.origin_yaw_rad), math.sin(spec.origin_yaw_rad)
        normal = np.stack(
            [c * normal[:, 0] - s * normal[:, 1], s * normal[:, 0] + c * normal[:, 1]], axis=1
        )
    ranges = np.multiply(d, spec.resolution_m, out=d)
    return RayHits(np.minimum(ranges, rng, out=ranges), cells, normal)


def cast_rays(
    grid: OccupancyGrid,
    origins: ArrayLike,
    angles: ArrayLike,
    *,
    max_range_m: float,
    accelerated: bool = False,
) -> RayHits:
    """Casts many rays on a map's occupied cells (``p > 0.5``) at once, on all cores.

    Parameters
    ----------
    grid : OccupancyGrid
    origins : (N, 2) array_like of float
        World ``(x_m, y_m)`` of each ray's origin.
    angles : (N,) array_like of float
        World heading of each ray [rad].
    max_range_m : float
    accelerated : bool, optional
        March on the distance field of the occupied cells before the exact traversal: the same
        results, but slower on every map measured here (each step is a random read of an
        8-byte field), so off by default. Without it the rays are cast by a
        :class:`RayCaster` made for the call; to cast many batches on one map, make one
        :class:`RayCaster` and call its :meth:`~RayCaster.cast`.

    Notes
    -----
    Exact grid traversal (Amanatides & Woo): the first occupied cell on the ray is found
    exactly, and the range is to the point where the ray enters it.

    References
    ----------
    .. [1] J. Amanatides and A. Woo, "A Fast Voxel Traversal Algorithm for Ray Tracing",
       Eurographics 1987.

    Examples
    --------
    >>> from mapbench import GridSpec, OccupancyGrid
    >>> g = OccupancyGrid([[0, 0, 0, 1]], GridSpec(0.5, rows=1, cols=4))
    >>> cast_rays(g, [(0.25, 0.25)], [0.0], max_range_m=5.0).ranges_m.tolist()
    [1.25]
    """
    if not isinstance(grid, OccupancyGrid):
        raise InvalidInputError(f"grid must be an OccupancyGrid, got {type(grid).__name__}")
    spec = grid.spec
    rng = check_length(max_range_m, "max_range_m")
    poses = _local_poses(spec, origins, angles)
    if not accelerated:
        d, cells, normal = RayCaster(grid)._caster.cast(poses, rng / spec.resolution_m)
        return _hits(spec, d, cells, normal, rng)
    occ = np.ascontiguousarray(grid.occupied, np.uint8)
    dist = distance_transform(grid.occupied) if grid.occupied.any() else None
    d, cell, normal = _core.cast_rays(occ, dist, poses, rng / spec.resolution_m)
    cols = max(spec.cols, 1)
    cells = np.where(cell[:, None] >= 0, np.stack([cell // cols, cell % cols], axis=1), -1)
    return _hits(spec, d, cells, normal, rng)
