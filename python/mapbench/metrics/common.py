"""What every metric shares: putting a generated map on the ideal map's grid, and the
reachable space of the ideal map."""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from mapbench.errors import InvalidInputError, MapbenchError
from mapbench.grid import UNKNOWN, GridSpec, OccupancyGrid
from mapbench.kernels import check_length, distance_transform, label

if TYPE_CHECKING:
    from numpy.typing import NDArray

__all__ = ["MetricWarning", "Reachable", "check_length", "on_ideal_grid", "reachable_space"]

#: Default robot radius [m]: the Pioneer 3-DX.
ROBOT_RADIUS_M = 0.26


class MetricWarning(UserWarning):
    """A metric is undefined for these inputs (it returns NaN and says why)."""


def _check_grid(grid: object, name: str) -> OccupancyGrid:
    if not isinstance(grid, OccupancyGrid):
        raise InvalidInputError(f"{name} must be an OccupancyGrid, got {type(grid).__name__}")
    if grid.spec.cells == 0:
        raise InvalidInputError(f"{name} is an empty map (0 cells)")
    return grid


def on_ideal_grid(ideal: OccupancyGrid, generated: OccupancyGrid) -> OccupancyGrid:
    """The generated map on the ideal map's grid.

    A generated map with the ideal's spec is returned as it is. Otherwise each ideal cell takes
    the value of the generated cell holding its centre (nearest-cell resampling); ideal cells
    outside the generated grid are unknown (0.5), since the generated map says nothing of them.
    A generated map that covers no ideal cell at all is refused.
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
    clearance_m : (rows, cols) ndarray of float64
        Distance of each cell to the nearest non-free ideal cell [m].
    free_component : (rows, cols) ndarray of bool
        The 8-connected component of ideal free cells that holds R.
    start_cell : tuple of int
        The cell R was grown from (the given start, or a cell of the largest component).
    """

    mask: NDArray[np.bool_]
    clearance_m: NDArray[np.float64]
    free_component: NDArray[np.bool_]
    start_cell: tuple[int, int]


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
        The ideal map.
    robot_radius_m : float
        A cell is reachable when its clearance (distance to the nearest non-free cell) is at
        least this.
    start : (x_m, y_m[, theta_rad]), optional
        The robot's start; R is the component holding its cell. Default: the largest
        component (ties: the one with the lowest first cell).

    Raises
    ------
    MapbenchError
        The map has no free cell with enough clearance, or the start lies outside the map, in
        a wall, or too close to one.
    """
    _check_grid(ideal, "ideal")
    radius = check_length(robot_radius_m, "robot_radius_m")
    spec: GridSpec = ideal.spec
    free = ideal.free
    if not free.any():
        raise MapbenchError("the ideal map has no free cell: nothing is reachable")
    clearance = distance_transform(~free, resolution_m=spec.resolution_m)
    candidates = free & (clearance >= radius)
    # 4-connected: the moves of grid_distances, which never squeeze diagonally between two
    # cells a robot cannot stand on.
    labels, n = label(candidates, connectivity=4)
    if n == 0:
        raise MapbenchError(
            f"no free cell of the ideal map has a clearance of {radius:g} m (the robot radius); "
            f"the widest clearance is {float(clearance[free].max()):.3g} m"
        )
    if start is None:
        sizes = np.bincount(labels.ravel(), minlength=n + 1)
        sizes[0] = 0
        chosen = int(np.argmax(sizes))
        flat = int(np.flatnonzero(labels.ravel() == chosen)[0])
        start_cell = divmod(flat, spec.cols)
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
            raise MapbenchError(
                f"the start pose ({sx:g}, {sy:g}) has a clearance of {clearance[r, c]:.3g} m, "
                f"less than the robot radius {radius:g} m"
            )
        chosen, start_cell = int(labels[r, c]), (r, c)
    mask = labels == chosen
    free_labels, _ = label(free)
    component = free_labels == free_labels[start_cell]
    return Reachable(mask, clearance, component, (int(start_cell[0]), int(start_cell[1])))


def warn_undefined(what: str) -> float:
    """Warns that a metric is undefined here and returns NaN."""
    warnings.warn(what, MetricWarning, stacklevel=3)
    return math.nan
