"""What every metric shares: putting a generated map on the ideal map's grid, and the
reachable space of the ideal map."""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from mapbench.errors import InvalidInputError, MapbenchError
from mapbench.grid import UNKNOWN, GridSpec, OccupancyGrid
from mapbench.kernels import check_length, clear_of_nonfree, clearance, label_u32

if TYPE_CHECKING:
    from numpy.typing import NDArray

__all__ = [
    "IDEAL_VALUES",
    "MetricWarning",
    "Reachable",
    "check_ideal",
    "check_length",
    "on_ideal_grid",
    "reachable_space",
]

#: Default robot radius [m]: the Pioneer 3-DX.
ROBOT_RADIUS_M = 0.26

#: Rows per block where a full-map temporary is computed a block at a time.
_BLOCK_ROWS = 256

#: The only values of an ideal map (DESIGN section 4): free, unknown, occupied.
IDEAL_VALUES = (0.0, UNKNOWN, 1.0)


class MetricWarning(UserWarning):
    """A metric is undefined for these inputs (it returns NaN and says why)."""


def _check_grid(grid: object, name: str) -> OccupancyGrid:
    if not isinstance(grid, OccupancyGrid):
        raise InvalidInputError(f"{name} must be an OccupancyGrid, got {type(grid).__name__}")
    if grid.spec.cells == 0:
        raise InvalidInputError(f"{name} is an empty map (0 cells)")
    return grid


def check_ideal(ideal: object, name: str = "ideal") -> OccupancyGrid:
    """``ideal``, once checked to be an ideal map: an :class:`~mapbench.grid.OccupancyGrid`
    holding only the :data:`IDEAL_VALUES` 0 (free), 0.5 (unknown) and 1 (occupied).

    Every metric takes the ideal map as the ground truth of each cell, and the figures of a
    map of probabilities would not be those of any ideal: its cross correlation, for one, is
    that of the generated map with a blurred reference. A map of probabilities becomes an
    ideal map with :meth:`OccupancyGrid.trinary() <mapbench.grid.OccupancyGrid.trinary>`
    (thresholded at 0.5), and a map file with :func:`mapbench.worlds.ideal_map`, which is
    what ``mapbench score IDEAL GENERATED`` does with its first map.

    The check is one pass over the cells, a block of rows at a time: no full-size copy.

    Raises
    ------
    InvalidInputError
        Not an OccupancyGrid, an empty map, or a cell of another value: the message names
        ``name``, counts those cells and shows the first (in raster order).

    Examples
    --------
    >>> from mapbench import GridSpec, OccupancyGrid
    >>> check_ideal(OccupancyGrid([[0.0, 0.5], [1.0, 0.3]], GridSpec(0.1)))
    Traceback (most recent call last):
    ...
    mapbench.errors.InvalidInputError: ideal must hold only 0 (free), 0.5 (unknown) and 1 ...
    """
    grid = _check_grid(ideal, name)
    d = grid.data
    cols = grid.spec.cols
    count, first = 0, -1
    for r0 in range(0, grid.spec.rows, _BLOCK_ROWS):
        block = d[r0 : r0 + _BLOCK_ROWS]
        bad = block != IDEAL_VALUES[0]
        for v in IDEAL_VALUES[1:]:
            np.logical_and(bad, block != v, out=bad)
        n = int(np.count_nonzero(bad))
        if n and first < 0:
            first = r0 * cols + int(np.argmax(bad.reshape(-1)))
        count += n
    if count:
        r, c = divmod(first, cols)
        raise InvalidInputError(
            f"{name} must hold only 0 (free), 0.5 (unknown) and 1 (occupied), as an ideal map "
            f"does: {count} of its {grid.spec.cells} cells {'holds' if count == 1 else 'hold'} "
            f"another value (the first, {d[r, c]!s}, at [row, col] [{r}, {c}]); make it an "
            f"ideal map with "
            f"{name}.trinary() (thresholded at 0.5), or read a map file with "
            "mapbench.worlds.ideal_map(path), as `mapbench score` does"
        )
    return grid


def on_ideal_grid(ideal: OccupancyGrid, generated: OccupancyGrid) -> OccupancyGrid:
    """The generated map on the ideal map's grid.

    A generated map with the ideal's spec is returned as it is. Otherwise each ideal cell takes
    the value of the generated cell holding its centre (nearest-cell resampling); ideal cells
    outside the generated grid are unknown (0.5), since the generated map says nothing of them.
    A generated map that covers no ideal cell at all is refused. Only the ideal's grid is
    used, never its cells, so any map can serve as ``ideal`` here.
    """
    _check_grid(ideal, "ideal")
    _check_grid(generated, "generated")
    if generated.spec == ideal.spec:
        return generated
    x, y = ideal.spec.cell_centres()
    rows, cols = generated.spec.world_to_cell(x, y)
    inside = generated.spec.contains(rows, cols)
    if not inside.any():
        raise MapbenchError(
            "the generated map does not overlap the ideal map: no ideal cell centre lies on the "
            f"generated grid (ideal origin {ideal.spec.origin}, generated origin "
            f"{generated.spec.origin}); check the frames or use align=True"
        )
    out = np.full(ideal.shape, UNKNOWN, np.float32)
    out[inside] = generated.data[rows[inside], cols[inside]]
    return OccupancyGrid(out, ideal.spec)


@dataclass(frozen=True)
class Reachable:
    """The reachable space R of an ideal map and what it was derived from.

    Attributes
    ----------
    mask : (rows, cols) ndarray of bool
        R: the 4-connected component of ideal free cells with clearance >= the robot radius
        that holds the start cell (by default the largest such component). DESIGN says
        8-connected; a diagonal step between two cells that touch only at a corner would take
        the robot closer than its radius to a wall, so R, like every path here, uses the moves
        of :func:`mapbench.kernels.grid_distances`, which make 4-connected components.
    free_component : (rows, cols) ndarray of bool
        The 8-connected component of ideal free cells that holds R.
    start_cell : tuple of int
        The cell R was grown from (the given start, or a cell of the largest component).
    radius_m : float
        The robot radius R was computed for.
    free_bits, clear_bits : ndarray of uint8
        ``np.packbits`` of the flat ideal free cells and of ``clearance_m >= radius_m``: what
        R keeps, 1 bit a cell each, instead of the 8-byte-a-cell clearance map.
    resolution_m : float
        The ideal map's cell size [m].
    clearance_m : (rows, cols) ndarray of float64
        Distance of each cell to the nearest non-free ideal cell [m]; computed on first access.
    """

    mask: NDArray[np.bool_]
    free_component: NDArray[np.bool_]
    start_cell: tuple[int, int]
    radius_m: float
    free_bits: NDArray[np.uint8] = field(repr=False, compare=False)
    resolution_m: float = 1.0
    #: ``np.packbits`` of the flat ``clearance_m >= radius_m``.
    clear_bits: NDArray[np.uint8] | None = field(default=None, repr=False, compare=False)

    def _free(self) -> NDArray[np.bool_]:
        n = self.mask.size
        return np.unpackbits(self.free_bits, count=n).reshape(self.mask.shape).view(np.bool_)

    @cached_property
    def clearance_m(self) -> NDArray[np.float64]:
        """Distance of each cell to the nearest non-free ideal cell or the grid border [m]."""
        return clearance(self._free(), resolution_m=self.resolution_m)

    def clearance_below(self, radius_m: float) -> NDArray[np.bool_]:
        """``clearance_m < radius_m``, without the distance map."""
        if "clearance_m" in self.__dict__:
            return self.clearance_m < radius_m
        if radius_m == self.radius_m and self.clear_bits is not None:
            n = self.mask.size
            clear = np.unpackbits(self.clear_bits, count=n).reshape(self.mask.shape)
            return np.logical_not(clear.view(np.bool_), out=clear.view(np.bool_))
        return ~clear_of_nonfree(self._free(), resolution_m=self.resolution_m, min_m=radius_m)


def reachable_space(
    ideal: OccupancyGrid,
    *,
    robot_radius_m: float = ROBOT_RADIUS_M,
    start: tuple[float, float] | tuple[float, float, float] | None = None,
) -> Reachable:
    """The reachable space R of an ideal map (DESIGN section 8, "Terms").

    Parameters
    ----------
    ideal : OccupancyGrid
        The ideal map (only 0, 0.5 and 1; see :func:`check_ideal`).
    robot_radius_m : float
        A cell is reachable when its clearance (distance to the nearest non-free cell) is at
        least this.
    start : (x_m, y_m[, theta_rad]), optional
        The robot's start; R is the component holding its cell. Default: the largest
        component (ties: the one with the lowest first cell).

    Raises
    ------
    InvalidInputError
        ``ideal`` is not an ideal map (:func:`check_ideal`).
    MapbenchError
        The map has no free cell with enough clearance, or the start lies outside the map, in
        a wall, or too close to one.
    """
    return _reachable_space(check_ideal(ideal), robot_radius_m=robot_radius_m, start=start)


def _reachable_space(
    ideal: OccupancyGrid,
    *,
    robot_radius_m: float,
    start: tuple[float, float] | tuple[float, float, float] | None,
) -> Reachable:
    """:func:`reachable_space` of an ideal map already checked."""
    radius = check_length(robot_radius_m, "robot_radius_m")
    spec: GridSpec = ideal.spec
    free = ideal.free
    if not free.any():
        raise MapbenchError("the ideal map has no free cell: nothing is reachable")
    candidates = clear_of_nonfree(free, resolution_m=spec.resolution_m, min_m=radius)
    clear_bits = np.packbits(candidates.reshape(-1))
    np.logical_and(candidates, free, out=candidates)
    # 4-connected: the moves of grid_distances, which never squeeze diagonally between two
    # cells a robot cannot stand on.
    labels, n = label_u32(candidates, connectivity=4)
    del candidates
    if n == 0:
        clear_m = clearance(free, resolution_m=spec.resolution_m)
        raise MapbenchError(
            f"no free cell of the ideal map has a clearance of {radius:g} m (the robot radius); "
            f"the widest clearance is {float(clear_m[free].max()):.3g} m"
        )
    if start is None:
        # Counted a block of rows at a time: np.bincount would copy the labels to int64.
        sizes = np.zeros(n + 1, np.int64)
        for r0 in range(0, spec.rows, _BLOCK_ROWS):
            sizes += np.bincount(labels[r0 : r0 + _BLOCK_ROWS].ravel(), minlength=n + 1)
        sizes[0] = 0
        chosen = int(np.argmax(sizes))
        mask = labels == chosen
        start_cell = divmod(int(np.argmax(mask.reshape(-1))), spec.cols)
    else:
        if len(start) not in (2, 3):
            raise InvalidInputError(f"start must be (x_m, y_m[, theta_rad]), got {start!r}")
        sx, sy = float(start[0]), float(start[1])
        r, c = spec.world_to_cell(sx, sy)
        if not spec.contains(r, c):
            raise MapbenchError(f"the start pose ({sx:g}, {sy:g}) lies outside the ideal map")
        if not free[r, c]:
            raise MapbenchError(
                f"the start pose ({sx:g}, {sy:g}) lies in a non-free cell [{r}, {c}]"
            )
        if labels[r, c] == 0:
            clear_m = clearance(free, resolution_m=spec.resolution_m)
            raise MapbenchError(
                f"the start pose ({sx:g}, {sy:g}) has a clearance of {clear_m[r, c]:.3g} m, "
                f"less than the robot radius {radius:g} m"
            )
        chosen, start_cell = int(labels[r, c]), (r, c)
        mask = labels == chosen
    del labels
    free_labels, _ = label_u32(free)
    component = free_labels == free_labels[start_cell]
    del free_labels
    return Reachable(
        mask,
        component,
        (int(start_cell[0]), int(start_cell[1])),
        radius,
        np.packbits(free.reshape(-1)),
        spec.resolution_m,
        clear_bits,
    )


def warn_undefined(what: str) -> float:
    """Warns that a metric is undefined here and returns NaN."""
    warnings.warn(what, MetricWarning, stacklevel=3)
    return math.nan
