"""GridSpec (world <-> cell conversion) and OccupancyGrid."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mapbench import GridSpec, InvalidInputError, OccupancyGrid


def reference_world_to_cell(spec: GridSpec, x: float, y: float) -> tuple[int, int]:
    """The convention written out in numpy: rotate into the grid frame, divide, floor."""
    c, s = math.cos(spec.origin_yaw_rad), math.sin(spec.origin_yaw_rad)
    dx, dy = x - spec.origin_x_m, y - spec.origin_y_m
    u = (c * dx + s * dy) / spec.resolution_m
    v = (-s * dx + c * dy) / spec.resolution_m
    return (math.floor(v), math.floor(u))


finite = st.floats(-1e3, 1e3, allow_nan=False)
specs = st.builds(
    GridSpec,
    resolution_m=st.floats(1e-3, 10.0),
    origin_x_m=finite,
    origin_y_m=finite,
    origin_yaw_rad=st.floats(-math.pi, math.pi),
    rows=st.integers(1, 10_000),
    cols=st.integers(1, 10_000),
)


def test_hand_worked_cells() -> None:
    # 0.5 m cells with the lower-left corner of cell [0, 0] at (-1, 2): cell [r, c] covers
    # x in [-1 + 0.5c, -0.5 + 0.5c), y in [2 + 0.5r, 2.5 + 0.5r).
    spec = GridSpec(0.5, -1.0, 2.0, 0.0, rows=4, cols=3)
    assert spec.cell_to_world(0, 0) == (-0.75, 2.25)
    assert spec.cell_to_world(3, 2) == (0.25, 3.75)
    assert spec.world_to_cell(-1.0, 2.0) == (0, 0)  # a corner belongs to the cell above-right
    assert spec.world_to_cell(-0.5, 2.49) == (0, 1)
    assert spec.world_to_cell(-1.01, 1.99) == (-1, -1)
    assert spec.contains(3, 2) and not spec.contains(4, 0) and not spec.contains(0, -1)
    assert spec.width_m == 1.5 and spec.height_m == 2.0


def test_yaw_quarter_turn() -> None:
    # The grid's x axis along world +y: cell [0, 1]'s centre (1.5, 0.5) in the grid frame is at
    # world (-0.5, 1.5).
    spec = GridSpec(1.0, 0.0, 0.0, math.pi / 2, rows=2, cols=2)
    x, y = spec.cell_to_world(0, 1)
    assert x == pytest.approx(-0.5) and y == pytest.approx(1.5)
    assert spec.world_to_cell(-0.5, 1.5) == (0, 1)


def test_arrays_keep_their_shape() -> None:
    spec = GridSpec(0.1, rows=5, cols=5)
    rows, cols = spec.world_to_cell(np.array([[0.05, 0.15], [0.25, 0.35]]), 0.05)
    assert rows.shape == (2, 2) and cols.tolist() == [[0, 1], [2, 3]]
    x, y = spec.cell_centres()
    assert x.shape == (5, 5) and x[0, 4] == pytest.approx(0.45) and y[4, 0] == pytest.approx(0.45)


@given(specs, st.integers(-5000, 5000), st.integers(-5000, 5000))
def test_cell_centre_round_trips(spec: GridSpec, row: int, col: int) -> None:
    x, y = spec.cell_to_world(row, col)
    assert spec.world_to_cell(x, y) == (row, col)


@given(specs, finite, finite)
def test_world_to_cell_matches_the_written_convention(spec: GridSpec, x: float, y: float) -> None:
    row, col = spec.world_to_cell(x, y)
    ref = reference_world_to_cell(spec, x, y)
    # Rounding may move a point that lies on a cell edge (to 1e-9 of a cell) by one cell.
    assert abs(row - ref[0]) <= 1 and abs(col - ref[1]) <= 1
    cx, cy = spec.cell_to_world(row, col)
    # The point lies within half a cell diagonal of its cell's centre.
    assert math.hypot(cx - x, cy - y) <= spec.resolution_m * (math.sqrt(0.5) + 1e-6)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"resolution_m": 0.0}, "resolution_m must be in \\[0.0001, 10000\\]"),
        ({"resolution_m": -0.05}, "resolution_m must be in \\[0.0001, 10000\\]"),
        ({"resolution_m": math.nan}, "resolution_m must be finite"),
        ({"resolution_m": 0.1, "origin_x_m": math.inf}, "origin_x_m must be finite"),
        ({"resolution_m": 0.1, "rows": -1}, "rows must be an integer >= 0"),
        ({"resolution_m": 0.1, "cols": 2.5}, "cols must be an integer, got 2.5"),
        ({"resolution_m": "0.1"}, "resolution_m must be a number"),
    ],
)
def test_bad_specs_are_refused(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(InvalidInputError, match=match):
        GridSpec(**kwargs)  # type: ignore[arg-type]


def test_occupancy_grid_classes_and_copy() -> None:
    src = np.array([[0.0, 1.0, 0.5], [0.2, 0.8, 0.5]])
    grid = OccupancyGrid(src, GridSpec(0.1))
    assert grid.shape == (2, 3) and grid.data.dtype == np.float32
    assert grid.free.tolist() == [[True, False, False], [True, False, False]]
    assert grid.occupied.tolist() == [[False, True, False], [False, True, False]]
    assert grid.unknown_cells.sum() == 2
    assert grid.free_area_m2 == pytest.approx(0.02)
    assert not grid.is_trinary and grid.trinary().is_trinary
    # The grid holds its own read-only copy: the caller's array is not aliased or modified.
    src[0, 0] = 1.0
    assert grid.data[0, 0] == 0.0
    with pytest.raises(ValueError, match="read-only"):
        grid.data[0, 0] = 1.0


@pytest.mark.parametrize(
    ("data", "match"),
    [
        ([[0.0, np.nan]], "non-finite value at"),
        # float64 beyond float32 next to an inf (found by test_fuzz): refused before the
        # narrowing, naming the inf, without numpy's overflow warning.
        ([[np.inf, 3.40282357e38]], r"non-finite value at \[row, col\] \(0, 0\)"),
        ([[0.5, 3.40282357e38]], r"holds 3.40282e\+38 at \[row, col\] \(0, 1\)"),
        ([[0.0, 1.5]], r"holds 1.5 at \[row, col\] \(0, 1\)"),
        ([[-0.1]], "probabilities lie in"),
        ([0.0, 1.0], "must be a 2-D array"),
        ([[True, False]], "must hold numbers"),
    ],
)
def test_bad_occupancy_is_refused(data: object, match: str) -> None:
    with pytest.raises(InvalidInputError, match=match):
        OccupancyGrid(data, GridSpec(0.1))  # type: ignore[arg-type]


def test_shape_must_match_spec() -> None:
    with pytest.raises(InvalidInputError, match=r"shape \(2, 2\) but its GridSpec is 3 x 2"):
        OccupancyGrid(np.zeros((2, 2)), GridSpec(0.1, rows=3, cols=2))


@given(specs, finite, finite)
def test_world_to_local_agrees_with_world_to_cell(spec: GridSpec, x: float, y: float) -> None:
    u, v = spec.world_to_local(x, y)
    assert spec.world_to_cell(x, y) == (math.floor(v), math.floor(u))
