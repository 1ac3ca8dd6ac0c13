"""Corners of a map's free-space outline (environment difficulty, issue 16): found on the
contour itself. Douglas-Peucker keeps the first vertex of a ring, and the outline of a 10 x 10
free rectangle used to start halfway up a wall, so that point stayed a "corner" and a real
corner within a cell of the line to it was dropped: 1 acute, 2 right and 1 obtuse corner
instead of 4 right ones.

The outline is simplified at a tolerance of two cells, so a free region must be at least three
cells wide for its corners to survive (a 2 x 5 rectangle is a line at that tolerance); the
pictures below are drawn at a scale of 3 or 5 cells a character for that.

Each case is a grid drawn here whose corners are counted by eye; the vector worlds' own corners
(exact geometry) are the reference for the rasterised ones."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mapbench import GridSpec, OccupancyGrid, worlds
from mapbench.metrics import environment_difficulty
from mapbench.metrics.difficulty import free_space_geometry
from mapbench.worlds.geometry import World, corners_of


def counts(grid: OccupancyGrid) -> dict[str, int]:
    found: dict[str, int] = {}
    for c in corners_of(free_space_geometry(grid), tolerance_m=grid.resolution_m):
        found[c.kind] = found.get(c.kind, 0) + 1
    return found


def room(
    picture: str, scale: int = 1, resolution_m: float = 1.0, origin: tuple[float, float] = (0, 0)
) -> OccupancyGrid:
    """A grid from a picture: ``.`` free, ``#`` wall, each character ``scale`` x ``scale``
    cells; the top line is the top row."""
    rows = [line.strip() for line in picture.strip().splitlines()]
    data = np.array([[0.0 if ch == "." else 1.0 for ch in row] for row in rows[::-1]])
    data = np.kron(data, np.ones((scale, scale)))
    return OccupancyGrid(data, GridSpec(resolution_m, *origin))


def rectangle(rows: int, cols: int, **kwargs: object) -> OccupancyGrid:
    return room(
        "\n".join(["#" * (cols + 2)] + ["#" + "." * cols + "#"] * rows + ["#" * (cols + 2)]),
        **kwargs,
    )  # type: ignore[arg-type]


L_SHAPE = """
    ##########
    #....#####
    #....#####
    #....#####
    #........#
    #........#
    #........#
    ##########
"""
# A ring of free space round a 3 x 3 block: 4 right corners outside, 4 reflex (270 degrees
# seen from free space) round the block.
RING = """
    #########
    #.......#
    #.......#
    #..###..#
    #..###..#
    #..###..#
    #.......#
    #.......#
    #########
"""
# A U: the two arms' outer corners and the base's 4 are right, the 2 inner ones reflex.
U_SHAPE = """
    ##########
    #...##...#
    #...##...#
    #...##...#
    #........#
    #........#
    ##########
"""


@pytest.mark.parametrize(
    ("grid", "expected"),
    [
        pytest.param(rectangle(10, 10), {"right": 4}, id="10x10"),
        pytest.param(rectangle(3, 7), {"right": 4}, id="3x7"),
        pytest.param(rectangle(40, 25), {"right": 4}, id="40x25"),
        pytest.param(
            rectangle(10, 10, resolution_m=0.05, origin=(-3.3, 7.1)), {"right": 4}, id="0.05m"
        ),
        pytest.param(room(L_SHAPE, 3), {"right": 5, "reflex": 1}, id="L"),
        pytest.param(room(L_SHAPE, 5, 0.05), {"right": 5, "reflex": 1}, id="L-0.05m"),
        pytest.param(room(U_SHAPE, 3), {"right": 6, "reflex": 2}, id="U"),
        pytest.param(room(RING, 3), {"right": 4, "reflex": 4}, id="ring"),
    ],
)
def test_corner_table(grid: OccupancyGrid, expected: dict[str, int]) -> None:
    assert counts(grid) == expected


def test_rectangle_corners_are_its_four_cell_corners() -> None:
    # Free cells [1..10] x [1..10] of 1 m: the outline runs along x, y = 1 and 11.
    corners = corners_of(free_space_geometry(rectangle(10, 10)), tolerance_m=1.0)
    assert sorted((c.x_m, c.y_m) for c in corners) == [(1, 1), (1, 11), (11, 1), (11, 11)]
    assert all(c.angle_rad == pytest.approx(math.pi / 2, abs=1e-12) for c in corners)


@settings(max_examples=30, deadline=None)
@given(
    rows=st.integers(3, 30),
    cols=st.integers(3, 30),
    pad=st.tuples(*[st.integers(0, 4)] * 4),
    turns=st.integers(0, 3),
)
def test_any_rectangle_anywhere_has_four_right_corners(
    rows: int, cols: int, pad: tuple[int, int, int, int], turns: int
) -> None:
    # Where the ring starts depends on the union of cell boxes; the corners must not.
    data = np.ones((rows + 2 + pad[0] + pad[1], cols + 2 + pad[2] + pad[3]))
    data[1 + pad[0] : 1 + pad[0] + rows, 1 + pad[2] : 1 + pad[2] + cols] = 0.0
    assert counts(OccupancyGrid(np.rot90(data, turns), GridSpec(0.1))) == {"right": 4}


@pytest.mark.parametrize("side_m", [10.0, 20.0, 40.0])
@pytest.mark.parametrize("yaw_rad", [0.3, math.pi / 4, math.pi / 4 + 0.3, 1.0])
def test_rotated_square(side_m: float, yaw_rad: float) -> None:
    # A square turned off the grid, rasterised at 1 m: its sides are staircases, which the
    # simplification makes straight again, leaving its 4 corners, right within the angle the
    # simplification leaves uncertain.
    h = side_m / 2
    square = [(h * math.cos(a), h * math.sin(a)) for a in yaw_rad + np.arange(4) * math.pi / 2]
    world = World.from_polygons("square", "", free=[square], start=(0, 0, 0), wall_thickness_m=1.0)
    assert world.describe()["corners"]["right"] == 4
    assert counts(world.rasterise(1.0)) == {"right": 4}


@pytest.mark.parametrize("resolution_m", [0.05, 0.1])
def test_star_map_outline_matches_its_vector_corners(resolution_m: float) -> None:
    # The star's 5 points (38.3 degrees) and the 5 reflex corners between them (249.7).
    star = worlds.get("star")
    exact = {k: v for k, v in star.describe()["corners"].items() if v}
    assert exact == {"acute": 5, "reflex": 5}
    assert counts(star.rasterise(resolution_m)) == exact


def test_difficulty_of_a_rectangle_map() -> None:
    d = environment_difficulty(rectangle(10, 10, resolution_m=0.1), robot_radius_m=0.1)
    assert d.corner_source == "map outline"
    assert d.corners == {"acute": 0, "right": 4, "obtuse": 0, "reflex": 0}
    # All four at 90 degrees: the histogram bin [90, 120).
    assert d.corner_angle_histogram[3] == 4 and sum(d.corner_angle_histogram) == 4


def test_built_in_worlds_as_maps_keep_their_rectilinear_corners() -> None:
    # Walls on the grid's axes: the map outline finds exactly the vector world's corners.
    for name in ("corridor", "loop", "maze", "office"):
        world = worlds.get(name)
        exact = {k: v for k, v in world.describe()["corners"].items() if v}
        assert counts(world.rasterise(0.05)) == exact, name
