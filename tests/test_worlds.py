"""Tests of mapbench.worlds: the vector worlds, their ideal maps, and map files as worlds."""

from __future__ import annotations

import copy
import dataclasses
import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage

from mapbench import worlds
from mapbench.errors import InvalidInputError, MapbenchError
from mapbench.grid import GridSpec, OccupancyGrid
from mapbench.kernels import distance_transform
from mapbench.worlds import MapWorld, World
from mapbench.worlds.builtin import MAZE_SEED, maze_passages

EIGHT = np.ones((3, 3), dtype=bool)  # 8-connectivity for scipy.ndimage


def _touches_unknown(grid: OccupancyGrid) -> np.ndarray:
    """Free cells with an unknown cell among their 8 neighbours: leaks in the walls."""
    near_unknown = ndimage.binary_dilation(grid.unknown_cells, structure=EIGHT)
    return grid.free & near_unknown


def _clearance_at(grid: OccupancyGrid, x_m: float, y_m: float) -> float:
    """Distance from the cell holding (x, y) to the nearest non-free cell [m]."""
    row, col = grid.spec.world_to_cell(x_m, y_m)
    return float(distance_transform(~grid.free, resolution_m=grid.resolution_m)[row, col])


def _square_room(side_m: float = 1.0, wall_m: float = 0.2) -> World:
    return World.from_polygons(
        "room",
        "a square room",
        free=[[(0.0, 0.0), (side_m, 0.0), (side_m, side_m), (0.0, side_m)]],
        wall_thickness_m=wall_m,
        start=(side_m / 2, side_m / 2, 0.0),
    )


# --- the registry -----------------------------------------------------------------------


def test_names_are_sorted_and_every_name_builds():
    assert worlds.names() == ["cluttered", "corridor", "loop", "maze", "office", "star"]
    for name in worlds.names():
        world = worlds.get(name)
        assert world.name == name
        assert world.description
        assert "\n" not in world.description


def test_unknown_name_lists_the_known_ones():
    with pytest.raises(InvalidInputError, match=r"'nowhere'.*cluttered, corridor, loop"):
        worlds.get("nowhere")
    with pytest.raises(InvalidInputError, match="unknown world"):
        worlds.load("nowhere")


def test_ideal_map_defaults_to_5_cm_for_builtins():
    assert worlds.ideal_map("loop").same_cells(worlds.get("loop").rasterise(0.05))
    assert worlds.ideal_map("loop", 0.1).resolution_m == 0.1


# --- every built-in world, at two resolutions -------------------------------------------


@pytest.mark.parametrize("resolution_m", [0.05, 0.1])
@pytest.mark.parametrize("name", ["cluttered", "corridor", "loop", "maze", "office", "star"])
def test_builtin_ideal_maps_are_sound(name, resolution_m):
    world = worlds.get(name)
    grid = world.rasterise(resolution_m)

    # Ideal maps hold only {0, 0.5, 1} (DESIGN section 4).
    assert grid.is_trinary

    # The robot (radius 0.26 m) starts in a free cell, clear of the walls with a margin.
    x, y, _ = world.start
    row, col = grid.spec.world_to_cell(x, y)
    assert grid.free[row, col]
    assert _clearance_at(grid, x, y) >= 0.4

    # Free space is one piece: the robot can reach all of it.
    _, pieces = ndimage.label(grid.free, structure=EIGHT)
    assert pieces == 1

    # Watertight: free space is bounded by walls everywhere, never open to unknown space.
    assert not _touches_unknown(grid).any()

    # A sensible size: at 5 cm, no more than about 600 x 600 cells.
    if resolution_m == 0.05:
        assert max(grid.shape) <= 600


@pytest.mark.parametrize("name", ["cluttered", "corridor", "loop", "maze", "office", "star"])
def test_builtins_stay_watertight_at_a_resolution_coarser_than_the_walls(name):
    # At 0.3 m a 0.2 m wall can fall between two rows of cell centres, so the closing rule
    # (unknown next to free becomes occupied) is what keeps the walls shut.
    grid = worlds.get(name).rasterise(0.3)
    assert grid.is_trinary
    assert grid.free.any()
    assert not _touches_unknown(grid).any()


@pytest.mark.parametrize("name", ["cluttered", "corridor", "loop", "maze", "office", "star"])
def test_rasterisations_at_5_and_10_cm_nest_and_agree(name):
    world = worlds.get(name)
    fine, coarse = world.rasterise(0.05), world.rasterise(0.1)

    # Nesting: both origins lie on multiples of 0.1 m and 0.05 m respectively, so the coarse
    # origin is a whole number of fine cells (r0, c0; a few, either sign) from the fine one,
    # and coarse cell [r, c] covers exactly fine cells [r0 + 2r + dr, c0 + 2c + dc], dr, dc in
    # {0, 1} (off the fine grid at the one-cell margins, which are unknown in both).
    r0 = round((coarse.spec.origin_y_m - fine.spec.origin_y_m) / 0.05)
    c0 = round((coarse.spec.origin_x_m - fine.spec.origin_x_m) / 0.05)
    assert math.isclose(fine.spec.origin_y_m + r0 * 0.05, coarse.spec.origin_y_m, abs_tol=1e-9)
    assert math.isclose(fine.spec.origin_x_m + c0 * 0.05, coarse.spec.origin_x_m, abs_tol=1e-9)
    margin = 4
    assert abs(r0) <= margin
    assert abs(c0) <= margin
    padded = np.full((fine.shape[0] + 2 * margin, fine.shape[1] + 2 * margin), 0.5, np.float32)
    padded[margin:-margin, margin:-margin] = fine.data
    rr, cc = np.indices(coarse.shape)
    assert (margin + r0 + 2 * rr + 1).max() < padded.shape[0]
    assert (margin + c0 + 2 * cc + 1).max() < padded.shape[1]

    # Agreement: the four fine cells of a coarse cell have centres 0.025 * sqrt(2) = 0.035 m
    # from the coarse centre. So when the coarse centre lies inside free space (the coarse
    # cell is free) at least one fine cell diagonal (0.0707 m, a safe margin over 0.035 m)
    # from free space's boundary, all four fine centres are inside free space too, and the
    # four fine cells are free. The same holds for walls.
    x, y = coarse.spec.cell_to_world(rr, cc)
    points = shapely.points(x, y)
    diagonal_m = 0.05 * math.sqrt(2)
    for region, value in ((world.free, 0.0), (world.walls, 1.0)):
        deep = shapely.contains(region, points) & (
            shapely.distance(region.boundary, points) >= diagonal_m
        )
        assert deep.any()
        assert (coarse.data[deep] == value).all()
        for dr in (0, 1):
            for dc in (0, 1):
                sub = padded[margin + r0 + 2 * rr + dr, margin + c0 + 2 * cc + dc]
                assert (sub[deep] == value).all()


def test_builtin_worlds_are_rebuilt_identically():
    for name in worlds.names():
        a, b = worlds.get(name), worlds.get(name)
        assert a == b
        assert a.rasterise(0.1).same_cells(b.rasterise(0.1))


# --- a world worked by hand -----------------------------------------------------------------


def test_one_metre_room_at_10_cm_worked_by_hand():
    # Free space [0, 1] x [0, 1], walls 0.2 m thick around it: [-0.2, 1.2]^2 minus the room.
    # The grid starts one cell below the walls (-0.3 m) and ends one cell above (1.3 m): 16 x 16.
    # Cell centres sit at -0.25, -0.15, ..., 1.25. Free: centres 0.05 .. 0.95, 10 x 10 = 100.
    # Occupied: centres -0.15 .. 1.15 (14 x 14 = 196) minus the free ones = 96, a ring two
    # cells thick, so the closing rule adds nothing. Unknown: 256 - 196 = 60, the outer ring.
    grid = _square_room().rasterise(0.1)
    assert grid.shape == (16, 16)
    assert math.isclose(grid.spec.origin_x_m, -0.3)
    assert math.isclose(grid.spec.origin_y_m, -0.3)
    assert int(grid.free.sum()) == 100
    assert int(grid.occupied.sum()) == 96
    assert int(grid.unknown_cells.sum()) == 60
    # Index 0 is the cell centred at -0.25: the walls are rows/cols 1, 2 and 13, 14, free
    # space rows/cols 3 .. 12.
    assert grid.free[3:13, 3:13].all()
    assert grid.occupied[1:15, 1:15].sum() == 96


def test_closing_rule_shuts_walls_thinner_than_a_cell():
    # A 3 x 2 m room with 5 cm walls at 0.3 m. Grid origin: floor(-0.05 / 0.3) - 1 = -2
    # cells, -0.6 m; centres at -0.45, -0.15, 0.15, ... The wall [-0.05, 0] holds no centre,
    # so without closing the free cells at 0.15 would touch the unknown ones at -0.15.
    # Free: x centres 0.15 .. 2.85 (10) times y centres 0.15 .. 1.95 (7) = 70 cells. The
    # closing makes the ring of 12 x 9 - 70 = 38 cells around them occupied.
    room = World.from_polygons(
        "thin",
        "thin walls",
        free=[[(0, 0), (3, 0), (3, 2), (0, 2)]],
        wall_thickness_m=0.05,
        start=(1.0, 1.0, 0.0),
    )
    grid = room.rasterise(0.3)
    assert grid.shape == (10, 14)
    assert int(grid.free.sum()) == 70
    assert int(grid.occupied.sum()) == 38
    assert not _touches_unknown(grid).any()


@settings(max_examples=60, deadline=None)
@given(
    width_m=st.floats(0.3, 4.0),
    height_m=st.floats(0.3, 4.0),
    x0_m=st.floats(-3.0, 3.0),
    wall_m=st.floats(0.01, 0.5),
    resolution_m=st.sampled_from([0.05, 0.1, 0.17, 0.3]),
)
def test_any_rectangular_room_is_trinary_watertight_and_close_in_area(
    width_m, height_m, x0_m, wall_m, resolution_m
):
    room = World.from_polygons(
        "r",
        "",
        free=[[(x0_m, 0), (x0_m + width_m, 0), (x0_m + width_m, height_m), (x0_m, height_m)]],
        wall_thickness_m=wall_m,
        start=(x0_m + width_m / 2, height_m / 2, 0.0),
    )
    grid = room.rasterise(resolution_m)
    assert grid.is_trinary
    assert not _touches_unknown(grid).any()
    # A cell is free when its centre is inside: the error is at most one row of cells along
    # the boundary (plus the corner cells, counted twice, hence the res^2 terms).
    error_m2 = abs(grid.free_area_m2 - room.free_area_m2)
    assert error_m2 <= room.perimeter_m * resolution_m + 4 * resolution_m**2


# --- the star ---------------------------------------------------------------------------


def test_star_free_area_matches_its_polygon_within_one_cell_row():
    # Each boundary cell is in or out by its centre, so the raster's free area differs from
    # the exact area by at most a strip one cell wide along the boundary.
    star = worlds.get("star")
    grid = star.rasterise(0.05)
    assert abs(grid.free_area_m2 - star.free_area_m2) <= star.perimeter_m * 0.05


def test_star_has_five_acute_and_five_reflex_corners():
    # Tips on a circle of 6.0 m, inner vertices on 2.4 m, 36 degrees apart. At a tip the two
    # edges run to inner vertices at +-36 degrees of angle about the centre, so the tip's
    # half-angle is atan(2.4 sin 36 / (6 - 2.4 cos 36)) = 19.17 degrees: tips of 38.33
    # degrees. The ten angles of a decagon sum to 8 pi, so each inner one is 8 pi / 5 - tip
    # = 249.67 degrees, reflex.
    outer_m, inner_m = 6.0, 2.4
    s, c = math.sin(math.pi / 5), math.cos(math.pi / 5)
    tip_rad = 2 * math.atan(inner_m * s / (outer_m - inner_m * c))
    inner_rad = 8 * math.pi / 5 - tip_rad

    corners = worlds.get("star").corners()
    acute = [k for k in corners if k.kind == "acute"]
    reflex = [k for k in corners if k.kind == "reflex"]
    assert len(corners) == 10
    assert len(acute) == 5
    assert len(reflex) == 5
    for k in acute:
        assert k.angle_rad == pytest.approx(tip_rad, abs=1e-9)
        assert math.hypot(k.x_m, k.y_m) == pytest.approx(outer_m)
    for k in reflex:
        assert k.angle_rad == pytest.approx(inner_rad, abs=1e-9)
        assert math.hypot(k.x_m, k.y_m) == pytest.approx(inner_m)
    assert math.degrees(tip_rad) == pytest.approx(38.33, abs=0.01)
    assert worlds.get("star").describe()["corners"] == {
        "acute": 5,
        "right": 0,
        "obtuse": 0,
        "reflex": 5,
    }


def test_star_walls_are_solid_at_the_acute_tips():
    # A mitre join backs each tip with wall thickness/sin(19.17 deg) = 0.61 m of wall along
    # the bisector; a bevelled join would leave only about 0.07 m there.
    star = worlds.get("star")
    assert star.walls.contains(shapely.Point(0.0, 6.0 + 0.55))
    assert star.bounds[3] == pytest.approx(6.0 + 0.2 / math.sin(math.radians(19.1674)), abs=1e-3)


def test_star_robot_fits_well_into_each_point():
    # Clearance >= 0.26 m (the robot's radius) at 5.0 m from the centre along each tip's
    # axis: the robot gets 2.6 m past the inner circle.
    star = worlds.get("star")
    for k in range(5):
        angle = math.pi / 2 + k * 2 * math.pi / 5
        p = shapely.Point(5.0 * math.cos(angle), 5.0 * math.sin(angle))
        assert star.free.contains(p)
        assert star.free.boundary.distance(p) >= 0.26


# --- corners of the other worlds ------------------------------------------------------------


def test_corners_count_right_angles_and_holes():
    # A rectilinear polygon has 4 more convex than reflex corners, minus 4 per hole. The loop
    # is a rectangle with a rectangular hole: 4 right corners outside, 4 reflex (270 degrees
    # from free space) round the block.
    loop = worlds.get("loop").describe()["corners"]
    assert loop == {"acute": 0, "right": 4, "obtuse": 0, "reflex": 4}
    for k in worlds.get("loop").corners():
        assert k.angle_rad == pytest.approx(math.pi / 2 if k.kind == "right" else 1.5 * math.pi)
    # The maze is simply connected (a perfect maze's free space has no hole).
    maze = worlds.get("maze").describe()["corners"]
    assert maze["right"] - maze["reflex"] == 4
    # The corridor's two 45-degree bends: 135 degrees outside each, 225 inside.
    corridor = worlds.get("corridor").corners()
    assert sorted(round(math.degrees(k.angle_rad), 6) for k in corridor) == [
        90,
        90,
        90,
        90,
        135,
        135,
        225,
        225,
    ]


def test_collinear_points_are_not_corners():
    square = World.from_polygons(
        "sq",
        "",
        free=[[(0, 0), (0.5, 0), (1, 0), (1, 1), (0, 1), (0, 0.5)]],
        start=(0.5, 0.5, 0.0),
    )
    assert [(k.x_m, k.y_m) for k in square.corners()] == [(0, 0), (1, 0), (1, 1), (0, 1)]


# --- the maze ---------------------------------------------------------------------------

# The built-in maze, drawn from its passages (top row first). Every install must carve exactly
# this one; a change here is a change of the benchmark.
MAZE_8X8 = """\
+--+--+--+--+--+--+--+--+
|  |                 |  |
+  +  +--+--+  +--+  +  +
|  |     |  |  |        |
+  +--+  +  +  +--+--+  +
|     |     |        |  |
+  +  +--+  +--+--+  +  +
|  |           |     |  |
+--+--+--+--+--+  +--+  +
|        |        |     |
+  +--+  +  +--+--+  +--+
|  |     |     |  |  |  |
+  +  +--+--+  +  +  +  +
|  |           |     |  |
+  +--+--+--+--+  +--+  +
|  |                    |
+--+--+--+--+--+--+--+--+"""


def _draw_maze(passages, cols, rows):
    open_ = {frozenset(p) for p in passages}
    lines = ["+" + "--+" * cols]
    for r in range(rows - 1, -1, -1):
        walls = "".join(
            ("|" if c == 0 or frozenset({(c - 1, r), (c, r)}) not in open_ else " ") + "  "
            for c in range(cols)
        )
        lines.append(walls + "|")
        floor = "".join(
            "+" + ("  " if r > 0 and frozenset({(c, r - 1), (c, r)}) in open_ else "--")
            for c in range(cols)
        )
        lines.append(floor + "+")
    return "\n".join(lines)


def test_maze_is_perfect_and_pinned():
    passages = maze_passages(8, 8, MAZE_SEED)
    # A perfect maze is a spanning tree of the 64 cells: 63 passages, all cells reached.
    assert len(passages) == 63
    reached = {cell for p in passages for cell in p}
    assert reached == {(c, r) for c in range(8) for r in range(8)}
    assert _draw_maze(passages, 8, 8) == MAZE_8X8
    # Free space: 64 squares of 1 m^2 plus 63 openings of 0.2 m^2.
    assert worlds.get("maze").free_area_m2 == pytest.approx(64 + 63 * 0.2)


def test_maze_of_another_seed_differs():
    assert maze_passages(8, 8, 1) != maze_passages(8, 8, MAZE_SEED)
    assert maze_passages(8, 8, 1) == maze_passages(8, 8, 1)


# --- checks on input ----------------------------------------------------------------------


@pytest.mark.parametrize("bad", [0, 0.0, -0.1, math.nan, math.inf, -math.inf, True, "0.1", None])
def test_bad_resolutions_are_refused(bad):
    with pytest.raises(InvalidInputError, match="resolution_m"):
        worlds.get("star").rasterise(bad)
    grid = OccupancyGrid(np.zeros((4, 4)), GridSpec(0.1))
    if bad is not None:
        with pytest.raises(InvalidInputError, match="resolution_m"):
            MapWorld.from_grid("m", grid).rasterise(bad)


def test_too_large_a_grid_is_refused_before_allocating():
    star = worlds.get("star")
    with pytest.raises(InvalidInputError, match="max_cells=1000"):
        star.rasterise(0.05, max_cells=1000)
    # 12.6 m at 0.1 mm would be 1.6e10 cells: refused, not attempted.
    with pytest.raises(InvalidInputError, match="cells"):
        star.rasterise(1e-4)
    # Below the smallest cell GridSpec takes (0.1 mm): refused by its range.
    with pytest.raises(InvalidInputError, match=r"resolution_m must be in \[0.0001, 10000\]"):
        star.rasterise(1e-6)


def test_bad_worlds_are_refused():
    square = [(0, 0), (1, 0), (1, 1), (0, 1)]
    with pytest.raises(InvalidInputError, match="not inside free space"):
        World.from_polygons("w", "", free=[square], start=(2.0, 0.5, 0.0))
    with pytest.raises(InvalidInputError, match="not inside free space"):
        World.from_polygons(
            "w",
            "",
            free=[square],
            obstacles=[[(0.4, 0.4), (0.6, 0.4), (0.6, 0.6)]],
            start=(0.55, 0.45, 0.0),
        )
    with pytest.raises(InvalidInputError, match="simple polygon"):
        World.from_polygons("w", "", free=[[(0, 0), (1, 1), (1, 0), (0, 1)]], start=(0.5, 0.2, 0))
    with pytest.raises(InvalidInputError, match="at least 3"):
        World.from_polygons("w", "", free=[[(0, 0), (1, 1)]], start=(0.5, 0.5, 0))
    with pytest.raises(InvalidInputError, match="non-finite"):
        World.from_polygons("w", "", free=[[(0, 0), (math.nan, 0), (1, 1)]], start=(0.5, 0.5, 0))
    with pytest.raises(InvalidInputError, match="wall_thickness_m"):
        World.from_polygons("w", "", free=[square], wall_thickness_m=0, start=(0.5, 0.5, 0))
    with pytest.raises(InvalidInputError, match="start"):
        World.from_polygons("w", "", free=[square], start=(0.5, 0.5))
    with pytest.raises(InvalidInputError, match="at least one free polygon"):
        World.from_polygons("w", "", free=[], start=(0.5, 0.5, 0))


def test_inputs_are_never_modified():
    free = [[(0.0, 0.0), (2.0, 0.0), (2.0, 1.0), (0.0, 1.0)]]
    obstacles = [[(0.8, 0.4), (1.2, 0.4), (1.2, 0.6), (0.8, 0.6)]]
    start = [0.3, 0.5, 0.0]
    before = copy.deepcopy((free, obstacles, start))
    world = World.from_polygons("w", "", free=free, obstacles=obstacles, start=start)
    world.rasterise(0.1)
    assert (free, obstacles, start) == before

    data = np.array([[1, 1, 1, 1], [1, 0.2, 0.3, 1], [1, 0.5, 0.4, 1], [1, 1, 1, 1]], np.float32)
    kept = data.copy()
    grid = OccupancyGrid(data, GridSpec(0.1))
    mw = MapWorld.from_grid("m", grid)
    mw.rasterise(0.2)
    np.testing.assert_array_equal(data, kept)
    np.testing.assert_array_equal(grid.data, kept)

    # Worlds are values: frozen.
    with pytest.raises(dataclasses.FrozenInstanceError):
        world.start = (0.0, 0.0, 0.0)  # type: ignore[misc]


def test_describe_reports_the_summary():
    info = _square_room().describe()
    assert info["name"] == "room"
    assert info["width_m"] == pytest.approx(1.4)
    assert info["height_m"] == pytest.approx(1.4)
    assert info["free_area_m2"] == pytest.approx(1.0)
    assert info["perimeter_m"] == pytest.approx(4.0)
    assert info["start"] == (0.5, 0.5, 0.0)
    assert info["wall_thickness_m"] == 0.2
    assert info["corners"] == {"acute": 0, "right": 4, "obtuse": 0, "reflex": 0}


# --- map files as worlds --------------------------------------------------------------------

# A 7 x 7 map at 0.5 m whose origin is (1, 2): walls round the border, free inside. The centre
# cell [3, 3] is 3 cells (1.5 m) from the nearest wall cell; every other free cell is nearer.
ROOM_7X7 = np.ones((7, 7), np.float32)
ROOM_7X7[1:6, 1:6] = 0.0


def test_map_world_starts_at_the_cell_of_largest_clearance():
    grid = OccupancyGrid(ROOM_7X7, GridSpec(0.5, 1.0, 2.0, 0.0, rows=7, cols=7))
    world = MapWorld.from_grid("room", grid)
    # Centre of cell [3, 3]: x = 1 + 3.5 * 0.5, y = 2 + 3.5 * 0.5.
    assert world.start == (2.75, 3.75, 0.0)
    assert world.rasterise().same_cells(grid)
    assert world.rasterise(0.5).same_cells(grid)


def test_map_world_start_ties_go_to_the_lowest_index():
    # A 2 x 4 free block inside walls: every free cell is 1 cell from a wall, so the first
    # free cell in row-major order, [1, 1], wins.
    data = np.ones((4, 6), np.float32)
    data[1:3, 1:5] = 0.0
    world = MapWorld.from_grid("block", OccupancyGrid(data, GridSpec(1.0)))
    assert world.start == (1.5, 1.5, 0.0)


def test_map_world_counts_the_grid_edge_as_blocked():
    # All free, no wall at all: beyond the edge counts as non-free, so the middle cell wins.
    world = MapWorld.from_grid("open", OccupancyGrid(np.zeros((3, 3)), GridSpec(1.0)))
    assert world.start == (1.5, 1.5, 0.0)


def test_map_world_without_free_space_is_refused():
    with pytest.raises(MapbenchError, match="no free cell"):
        MapWorld.from_grid("solid", OccupancyGrid(np.full((3, 3), 0.5), GridSpec(1.0)))


def test_map_world_ideal_map_is_the_grid_thresholded():
    data = np.array([[0.2, 0.5, 0.7], [0.0, 1.0, 0.49]], np.float32)
    world = MapWorld.from_grid("p", OccupancyGrid(data, GridSpec(0.1)))
    np.testing.assert_array_equal(world.rasterise().data, [[0, 0.5, 1], [0, 1, 0]])
    assert world.describe()["free_area_m2"] == pytest.approx(3 * 0.01)
    assert "corners" not in world.describe()


def test_map_world_block_reduction_by_two_worked_by_hand():
    # Native 0.1 m, 4 rows x 6 cols (row 0 at the bottom, printed last):
    #   row 3:  .5 .5 |  1  0 |  0  0
    #   row 2:  .5 .5 | .5  1 |  0  0
    #   row 1:   0  0 | .5 .5 |  0  1
    #   row 0:   0 .5 |  0  0 |  0  0
    # 2 x 2 blocks, occupied before free before unknown:
    #   top:     all unknown -> 0.5 | holds 1 -> 1   | all free -> 0
    #   bottom:  free+unknown -> 0  | free+unknown -> 0 | holds 1 -> 1
    data = np.array(
        [
            [0, 0.5, 0, 0, 0, 0],
            [0, 0, 0.5, 0.5, 0, 1],
            [0.5, 0.5, 0.5, 1, 0, 0],
            [0.5, 0.5, 1, 0, 0, 0],
        ],
        np.float32,
    )
    spec = GridSpec(0.1, -1.0, 0.5, 0.0, rows=4, cols=6)
    coarse = MapWorld.from_grid("m", OccupancyGrid(data, spec)).rasterise(0.2)
    np.testing.assert_array_equal(coarse.data, [[0, 0, 1], [0.5, 1, 0]])
    assert coarse.spec == GridSpec(0.2, -1.0, 0.5, 0.0, rows=2, cols=3)

    # 3 x 3 native by 3 (0.3 m, not exactly 3 * 0.1 in floats): one block; by 2, padded with
    # unknown at the top and right to 2 x 2 blocks, each holding a free cell.
    free3 = MapWorld.from_grid("f", OccupancyGrid(np.zeros((3, 3)), GridSpec(0.1)))
    np.testing.assert_array_equal(free3.rasterise(0.3).data, [[0.0]])
    np.testing.assert_array_equal(free3.rasterise(0.2).data, [[0, 0], [0, 0]])


def test_block_reduction_keeps_a_watertight_map_watertight():
    # The star at 5 cm reduced by 2, 3 and 4 never opens a wall.
    star = MapWorld.from_grid("star", worlds.get("star").rasterise(0.05))
    for k in (2, 3, 4):
        coarse = star.rasterise(0.05 * k)
        assert coarse.free.any()
        assert not _touches_unknown(coarse).any()


@pytest.mark.parametrize("bad", [0.15, 0.05, 0.25])
def test_map_world_refuses_a_resolution_not_a_multiple_of_its_own(bad):
    world = MapWorld.from_grid("m", OccupancyGrid(np.zeros((4, 4)), GridSpec(0.1)))
    with pytest.raises(InvalidInputError, match=rf"resolution_m={bad:g}.*native resolution 0.1 m"):
        world.rasterise(bad)


def test_a_map_file_loads_as_a_world(tmp_path):
    pytest.importorskip(
        "mapbench.mapfiles", reason="mapbench.mapfiles (read_map/write_map) is not written yet"
    )
    ideal = worlds.get("loop").rasterise(0.1)
    ideal.write(tmp_path / "w.yaml")
    world = worlds.load(tmp_path / "w.yaml")
    assert isinstance(world, MapWorld)
    assert world.name == "w"
    back = worlds.ideal_map(str(tmp_path / "w.yaml"))
    assert back.shape == ideal.shape
    np.testing.assert_array_equal(back.data, ideal.data)
    assert world.rasterise(0.2).resolution_m == pytest.approx(0.2)


def test_a_path_that_is_not_a_map_file_is_refused(tmp_path):
    with pytest.raises(InvalidInputError, match="not a map file"):
        worlds.load(tmp_path / "w.png")
