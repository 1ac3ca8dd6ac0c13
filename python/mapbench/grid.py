"""Grid geometry and occupancy grids.

:class:`GridSpec` is the one place that converts between world and cell coordinates (the
arithmetic itself lives in Rust, ``mapbench-core``'s ``GridSpec``, and is called from here);
:class:`OccupancyGrid` is a checked float32 probability array with its ``GridSpec``.

Convention (ROS ``nav_msgs/OccupancyGrid``, map_server): the origin is the world pose
``(x, y, yaw)`` of the lower-left corner of cell ``[0, 0]``; arrays are indexed ``[row, col]``
with row 0 at the origin (the bottom of the map) and rows growing along the grid's y axis.
Occupancy ``p`` lies in [0, 1]: 0 free, 1 occupied, exactly 0.5 unknown.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from mapbench import _core, checks
from mapbench.errors import InvalidInputError

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

__all__ = [
    "MAX_COORDINATE_M",
    "MAX_RESOLUTION_M",
    "MAX_SIDE",
    "MAX_YAW_RAD",
    "MIN_RESOLUTION_M",
    "UNKNOWN",
    "GridSpec",
    "OccupancyGrid",
]

#: The occupancy value of an unknown cell.
UNKNOWN = 0.5

#: The range of a cell edge [m]: 0.1 mm to 10 km. Beyond it no map makes sense, and the
#: arithmetic of a grid (areas, cell indices of coordinates) could overflow or lose every digit.
MIN_RESOLUTION_M = 1e-4
MAX_RESOLUTION_M = 1e4

#: The largest magnitude of an origin coordinate [m]: 10,000 km, UTM northings included. With
#: the resolutions above, a world point within it is less than 2**47 cells from the origin.
MAX_COORDINATE_M = 1e7

#: The largest magnitude of an origin yaw [rad] (any angle is one within 2 pi of 0; this only
#: keeps its sine and cosine accurate).
MAX_YAW_RAD = 1e3

#: The largest number of rows, and of columns, of a grid (2**31 - 1). What a grid may allocate
#: is checked where it is allocated, against the memory there is.
MAX_SIDE = 2**31 - 1


@dataclass(frozen=True)
class GridSpec:
    """Geometry of an occupancy grid.

    Parameters
    ----------
    resolution_m : float
        Edge of a square cell [m], in [:data:`MIN_RESOLUTION_M`, :data:`MAX_RESOLUTION_M`].
    origin_x_m, origin_y_m : float
        World position of the lower-left corner of cell ``[0, 0]`` [m], at most
        :data:`MAX_COORDINATE_M` in magnitude.
    origin_yaw_rad : float
        Rotation of the grid's x axis against the world's [rad], at most :data:`MAX_YAW_RAD`
        in magnitude.
    rows, cols : int
        Grid size in cells, in 0 .. :data:`MAX_SIDE`.

    Raises
    ------
    mapbench.checks.NumberError
        (an :class:`~mapbench.errors.InvalidInputError`) for a value of the wrong type or out
        of its range.

    Examples
    --------
    >>> spec = GridSpec(0.5, -1.0, 2.0, 0.0, rows=4, cols=3)
    >>> spec.cell_to_world(0, 0)
    (-0.75, 2.25)
    >>> spec.world_to_cell(0.2, 3.9)
    (3, 2)
    """

    resolution_m: float
    origin_x_m: float = 0.0
    origin_y_m: float = 0.0
    origin_yaw_rad: float = 0.0
    rows: int = 0
    cols: int = 0

    def __post_init__(self) -> None:
        for name, low, high in (
            ("resolution_m", MIN_RESOLUTION_M, MAX_RESOLUTION_M),
            ("origin_x_m", -MAX_COORDINATE_M, MAX_COORDINATE_M),
            ("origin_y_m", -MAX_COORDINATE_M, MAX_COORDINATE_M),
            ("origin_yaw_rad", -MAX_YAW_RAD, MAX_YAW_RAD),
        ):
            value = checks.real(getattr(self, name), f"GridSpec.{name}", low=low, high=high)
            object.__setattr__(self, name, value)
        for name in ("rows", "cols"):
            value = checks.integer(getattr(self, name), f"GridSpec.{name}", low=0, high=MAX_SIDE)
            object.__setattr__(self, name, value)

    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, cols)``."""
        return (self.rows, self.cols)

    @property
    def cells(self) -> int:
        """Number of cells."""
        return self.rows * self.cols

    @property
    def origin(self) -> tuple[float, float, float]:
        """``(origin_x_m, origin_y_m, origin_yaw_rad)``, as in a map_server YAML file."""
        return (self.origin_x_m, self.origin_y_m, self.origin_yaw_rad)

    @property
    def width_m(self) -> float:
        """Extent along the grid's x axis [m]."""
        return self.cols * self.resolution_m

    @property
    def height_m(self) -> float:
        """Extent along the grid's y axis [m]."""
        return self.rows * self.resolution_m

    def with_shape(self, rows: int, cols: int) -> GridSpec:
        """The same geometry with another size."""
        return GridSpec(self.resolution_m, *self.origin, rows=rows, cols=cols)

    def _tuple(self) -> tuple[float, float, float, float, int, int]:
        return (self.resolution_m, *self.origin, self.rows, self.cols)

    def world_to_cell(self, x_m: ArrayLike, y_m: ArrayLike) -> Any:
        """The ``(row, col)`` of the cell holding each world point (possibly outside the grid).

        Scalars give a pair of ints; arrays give a pair of int64 arrays of their shape.
        """
        x, y = _world_points(x_m, y_m, "world_to_cell")
        rc = _core.world_to_cell(
            self._tuple(), np.ascontiguousarray(x.ravel()), np.ascontiguousarray(y.ravel())
        )
        if x.ndim == 0:
            return (int(rc[0, 0]), int(rc[0, 1]))
        return rc[:, 0].reshape(x.shape), rc[:, 1].reshape(x.shape)

    def world_to_local(self, x_m: ArrayLike, y_m: ArrayLike) -> Any:
        """Continuous grid-local coordinates ``(u, v)`` in cells of each world point: ``u``
        along the columns, ``v`` along the rows, so the point lies in cell
        ``[floor(v), floor(u)]``. Scalars give floats, arrays arrays of their shape."""
        x, y = _world_points(x_m, y_m, "world_to_local")
        uv = _core.world_to_local(
            self._tuple(), np.ascontiguousarray(x.ravel()), np.ascontiguousarray(y.ravel())
        )
        checks.finite_result(uv, "world_to_local: the points in cells of the grid")
        if x.ndim == 0:
            return (float(uv[0, 0]), float(uv[0, 1]))
        return uv[:, 0].reshape(x.shape), uv[:, 1].reshape(x.shape)

    def cell_to_world(self, row: ArrayLike, col: ArrayLike) -> Any:
        """The world ``(x_m, y_m)`` of each cell's centre.

        Scalars give a pair of floats; arrays give a pair of float64 arrays of their shape.
        """
        r, c = _broadcast(
            checks.as_array(row, "cell_to_world: row"),
            checks.as_array(col, "cell_to_world: col"),
            "cell_to_world",
        )
        if not (np.issubdtype(r.dtype, np.integer) and np.issubdtype(c.dtype, np.integer)):
            raise InvalidInputError("cell_to_world: row and col must be integers")
        xy = _core.cell_to_world(
            self._tuple(),
            np.ascontiguousarray(r.ravel(), np.int64),
            np.ascontiguousarray(c.ravel(), np.int64),
        )
        if r.ndim == 0:
            return (float(xy[0, 0]), float(xy[0, 1]))
        return xy[:, 0].reshape(r.shape), xy[:, 1].reshape(r.shape)

    def contains(self, row: ArrayLike, col: ArrayLike) -> Any:
        """Whether ``(row, col)`` is a cell of the grid (elementwise for arrays)."""
        r, c = np.asarray(row), np.asarray(col)
        inside = (r >= 0) & (c >= 0) & (r < self.rows) & (c < self.cols)
        return bool(inside) if inside.ndim == 0 else inside

    def cell_centres(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """World ``(x_m, y_m)`` of every cell centre, each a ``(rows, cols)`` array."""
        rr, cc = np.indices(self.shape)
        return self.cell_to_world(rr, cc)


def _broadcast(a: NDArray[Any], b: NDArray[Any], what: str) -> list[NDArray[Any]]:
    try:
        return np.broadcast_arrays(a, b)
    except ValueError:
        raise InvalidInputError(
            f"{what}: shapes {a.shape} and {b.shape} do not broadcast together"
        ) from None


def _world_points(x_m: ArrayLike, y_m: ArrayLike, what: str) -> list[NDArray[np.float64]]:
    """Checked, broadcast float64 world coordinates."""
    x, y = _broadcast(
        checks.as_array(x_m, f"{what}: x_m", np.float64),
        checks.as_array(y_m, f"{what}: y_m", np.float64),
        what,
    )
    if not (np.isfinite(x).all() and np.isfinite(y).all()):
        raise InvalidInputError(f"{what}: coordinates must be finite")
    return [x, y]


def _as_probabilities(data: ArrayLike, what: str) -> NDArray[np.float32]:
    arr = checks.as_array(data, what)
    if arr.ndim != 2:
        raise InvalidInputError(f"{what} must be a 2-D array, got shape {arr.shape}")
    if arr.dtype == np.bool_ or not (
        np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)
    ):
        raise InvalidInputError(f"{what} must hold numbers in [0, 1], got dtype {arr.dtype}")
    if np.issubdtype(arr.dtype, np.floating) and arr.dtype.itemsize > 4 and arr.size:
        # Check the values before narrowing to float32, which would turn 1e300 into inf (with
        # numpy's overflow warning) and report a value the input does not hold.
        finite = np.isfinite(arr)
        if not finite.all():
            bad = tuple(int(i) for i in np.argwhere(~finite)[0])
            raise InvalidInputError(f"{what} holds a non-finite value at [row, col] {bad}")
        if arr.min() < 0.0 or arr.max() > 1.0:
            bad = tuple(int(i) for i in np.argwhere((arr < 0.0) | (arr > 1.0))[0])
            raise InvalidInputError(
                f"{what} holds {arr[bad]:g} at [row, col] {bad}; probabilities lie in [0, 1]"
            )
    # A broadcast view claims its whole shape in a few bytes: check what the copy takes first.
    checks.check_allocation(arr.size * 4, what)
    out = np.array(arr, dtype=np.float32, order="C", copy=True)
    if not np.isfinite(out).all():
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(out))[0])
        raise InvalidInputError(f"{what} holds a non-finite value at [row, col] {bad}")
    if out.size and (out.min() < 0.0 or out.max() > 1.0):
        bad = tuple(int(i) for i in np.argwhere((out < 0.0) | (out > 1.0))[0])
        raise InvalidInputError(
            f"{what} holds {out[bad]:g} at [row, col] {bad}; probabilities lie in [0, 1]"
        )
    return out


class OccupancyGrid:
    """An occupancy grid: float32 probabilities (0 free, 1 occupied, 0.5 unknown) and their
    :class:`GridSpec`.

    The array is copied on construction and kept read-only, so a grid never changes under a
    caller's feet; use :meth:`with_data` for a modified copy.

    Parameters
    ----------
    data : (rows, cols) array_like of float in [0, 1]
        Occupancy, row 0 at the origin (bottom of the map).
    spec : GridSpec
        Its geometry; ``spec.rows, spec.cols`` must equal ``data.shape``. A spec of size 0 x 0
        takes the shape of ``data``.

    Examples
    --------
    >>> g = OccupancyGrid([[0.0, 1.0], [0.5, 0.0]], GridSpec(0.1))
    >>> g.shape, int(g.free.sum()), round(g.free_area_m2, 6)
    ((2, 2), 2, 0.02)
    """

    __slots__ = ("_data", "_spec")

    def __init__(self, data: ArrayLike, spec: GridSpec) -> None:
        if not isinstance(spec, GridSpec):
            raise InvalidInputError(f"spec must be a GridSpec, got {type(spec).__name__}")
        arr = _as_probabilities(data, "occupancy data")
        if spec.shape == (0, 0) and arr.size:
            spec = spec.with_shape(*arr.shape)
        if arr.shape != spec.shape:
            raise InvalidInputError(
                f"occupancy data has shape {arr.shape} "
                f"but its GridSpec is {spec.rows} x {spec.cols}"
            )
        arr.flags.writeable = False
        self._data = arr
        self._spec = spec

    @classmethod
    def unknown(cls, spec: GridSpec) -> OccupancyGrid:
        """A grid of ``spec`` with every cell unknown."""
        return cls(np.full(spec.shape, UNKNOWN, np.float32), spec)

    @property
    def data(self) -> NDArray[np.float32]:
        """The read-only ``(rows, cols)`` float32 probabilities."""
        return self._data

    @property
    def spec(self) -> GridSpec:
        """The grid's geometry."""
        return self._spec

    @property
    def shape(self) -> tuple[int, int]:
        """``(rows, cols)``."""
        return self._spec.shape

    @property
    def resolution_m(self) -> float:
        """Cell edge [m]."""
        return self._spec.resolution_m

    @property
    def occupied(self) -> NDArray[np.bool_]:
        """Cells with ``p > 0.5``."""
        return self._data > UNKNOWN

    @property
    def free(self) -> NDArray[np.bool_]:
        """Cells with ``p < 0.5``."""
        return self._data < UNKNOWN

    @property
    def unknown_cells(self) -> NDArray[np.bool_]:
        """Cells with ``p == 0.5`` exactly."""
        return self._data == UNKNOWN

    @property
    def free_area_m2(self) -> float:
        """Area of the free cells [m²]."""
        return float(np.count_nonzero(self.free)) * self._spec.resolution_m**2

    @property
    def is_trinary(self) -> bool:
        """Whether every cell is exactly 0, 0.5 or 1, as in an ideal map."""
        d = self._data
        return bool(np.isin(d, (0.0, UNKNOWN, 1.0)).all())

    def with_data(self, data: ArrayLike) -> OccupancyGrid:
        """A new grid with the same spec and other (checked) data."""
        return OccupancyGrid(data, self._spec)

    def trinary(self) -> OccupancyGrid:
        """A copy thresholded at 0.5 into {0, 0.5, 1}: ``p > 0.5`` occupied (1), ``p < 0.5``
        free (0), exactly 0.5 unknown: an ideal map, as the metrics require
        (:func:`mapbench.metrics.check_ideal`), made the way ``mapbench score`` and
        :func:`mapbench.worlds.ideal_map` make one of a map file.

        Examples
        --------
        >>> g = OccupancyGrid([[0.3, 0.5, 0.9]], GridSpec(0.1))
        >>> g.is_trinary, g.trinary().data.tolist()
        (False, [[0.0, 0.5, 1.0]])
        """
        d = np.full(self.shape, UNKNOWN, np.float32)
        d[self.occupied] = 1.0
        d[self.free] = 0.0
        return OccupancyGrid(d, self._spec)

    def same_cells(self, other: OccupancyGrid) -> bool:
        """Whether ``other`` has the same spec and bit-identical cells."""
        return self._spec == other._spec and np.array_equal(self._data, other._data)

    def write(self, path: str | os.PathLike[str], **options: Any) -> None:
        """Write to a map file; see :func:`mapbench.write_map` for formats and options."""
        from mapbench.mapfiles import write_map

        write_map(self, path, **options)

    def __repr__(self) -> str:
        s = self._spec
        return (
            f"OccupancyGrid({s.rows} x {s.cols} cells of {s.resolution_m:g} m, "
            f"origin=({s.origin_x_m:g}, {s.origin_y_m:g}, {s.origin_yaw_rad:g}))"
        )
