"""Numbers, sizes and allocations at their limits (issue 16): the validation layer
(:mod:`mapbench.checks`), GridSpec's ranges, and the kernels' checks before they copy or
allocate. Every case ends in one :class:`~mapbench.errors.MapbenchError`; those that would
allocate gigabytes if unchecked run in a memory-capped child (``tests/memcap.py``)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from mapbench import GridSpec, OccupancyGrid, checks, kernels, worlds
from mapbench.errors import InvalidInputError, MapbenchError, ResourceLimitError
from memcap import run_capped

# A view claiming 10^12 cells in one byte of memory: terabytes once copied, on any machine.
HUGE = np.broadcast_to(np.zeros(1, bool), (1_000_000, 1_000_000))

# --- checks ----------------------------------------------------------------------------------


def test_short_is_bounded_for_alias_bombs_and_huge_integers() -> None:
    level = ["lol"] * 9
    for _ in range(9):
        level = [level] * 9  # 9^10 strings once expanded, 10 lists in memory
    assert len(checks.short(level)) <= checks.MAX_MESSAGE_CHARS
    assert checks.short(10**5000) == "<an integer of about 5001 digits>"
    assert checks.short(-(10**200)).startswith("<an integer of about 201 digits")
    assert (
        checks.short(np.zeros((10**4, 10**4), bool)[:, :])
        == "<array of shape (10000, 10000), dtype bool>"
    )


@pytest.mark.parametrize(
    ("value", "kwargs", "reason"),
    [
        (True, {}, "must be a number, got True"),
        ("1", {}, "must be a number, got '1'"),
        (math.nan, {}, "must be finite, got nan"),
        (-math.inf, {}, "must be finite"),
        (10**400, {}, "must be finite"),
        (10**400, {"high": 1e9}, r"must be <= 1e\+09"),
        (-(10**400), {"low": 0.0}, "must be >= 0"),
        (0, {"low": 0.0, "low_open": True}, "must be > 0, got 0"),
        (2.0, {"low": 0.0, "high": 1.0}, r"must be in \[0, 1\], got 2.0"),
        (np.float32(np.inf), {}, "must be finite"),
        ([1.0], {}, r"must be a number, got \[1.0\]"),
    ],
)
def test_real_refuses_with_the_reason(value: object, kwargs: dict, reason: str) -> None:
    with pytest.raises(checks.NumberError, match=reason) as err:
        checks.real(value, "x", **kwargs)
    assert err.value.name == "x"
    assert str(err.value) == f"x {err.value.reason}"
    assert isinstance(err.value, InvalidInputError)


@given(st.integers() | st.floats(allow_nan=False, allow_infinity=False))
def test_real_accepts_every_finite_number_in_range_exactly(value: float) -> None:
    inside = -1e9 <= value <= 1e9
    if inside:
        assert checks.real(value, "x", low=-1e9, high=1e9) == float(value)
    else:
        with pytest.raises(checks.NumberError):
            checks.real(value, "x", low=-1e9, high=1e9)


def test_integer_and_finite_result_and_as_array() -> None:
    assert checks.integer(np.int64(5), "n", low=0) == 5
    for bad in (2.0, True, "3", None):
        with pytest.raises(checks.NumberError, match="must be an integer"):
            checks.integer(bad, "n")
    with pytest.raises(checks.NumberError, match="must be an integer <= 10, got 11"):
        checks.integer(11, "n", high=10)
    assert checks.finite_result(1e308 * 0.5, "x") == 5e307
    with pytest.raises(InvalidInputError, match=r"range / resolution is not finite \(inf\)"):
        checks.finite_result(1e308 / 1e-10, "range / resolution")
    with pytest.raises(InvalidInputError, match=r"is not finite \(nan\)"):
        checks.finite_result(np.array([1.0, np.nan]), "x")
    with pytest.raises(InvalidInputError, match="must be a rectangular array"):
        checks.as_array([[1, 0], [1]], "mask")
    with pytest.raises(InvalidInputError, match="must be a rectangular array of int64 values"):
        checks.as_array([2**63], "sources", np.int64)


def test_check_allocation_against_the_memory_limit() -> None:
    limit = checks.memory_limit_bytes()
    assert 0 < limit < 1 << 62
    checks.check_allocation(1 << 20, "a small array")
    with pytest.raises(ResourceLimitError, match=r"a huge array needs .* more than the"):
        checks.check_allocation(limit + 1, "a huge array")
    # ResourceLimitError is a MapbenchError (one line from the CLI) and still a MemoryError.
    assert issubclass(ResourceLimitError, MapbenchError) and issubclass(
        ResourceLimitError, MemoryError
    )


# --- GridSpec --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"rows": 2**70}, r"GridSpec.rows must be an integer <= 2147483647"),
        ({"cols": 2**31}, r"GridSpec.cols must be an integer <= 2147483647"),
        ({"resolution_m": 1.4e154}, r"resolution_m must be in \[0.0001, 10000\]"),
        ({"resolution_m": 5e-324}, r"resolution_m must be in \[0.0001, 10000\]"),
        ({"resolution_m": 10**400}, r"resolution_m must be in \[0.0001, 10000\]"),
        ({"origin_x_m": 1.7e308}, r"origin_x_m must be in \[-1e\+07, 1e\+07\]"),
        ({"origin_y_m": -(10**400)}, r"origin_y_m must be in \[-1e\+07, 1e\+07\]"),
        ({"origin_yaw_rad": 1e300}, r"origin_yaw_rad must be in \[-1000, 1000\]"),
    ],
)
def test_gridspec_ranges(kwargs: dict, match: str) -> None:
    args = {"resolution_m": 0.05, **kwargs}
    with pytest.raises(InvalidInputError, match=match):
        GridSpec(**args)


def test_gridspec_at_its_limits_keeps_its_arithmetic_finite() -> None:
    spec = GridSpec(1e4, 1e7, -1e7, 1e3, rows=2**31 - 1, cols=2**31 - 1)
    assert math.isfinite(spec.width_m * spec.height_m)
    assert math.isfinite(OccupancyGrid(np.zeros((1, 1)), GridSpec(1e4)).free_area_m2)
    # A point far beyond the grid in cells of 0.1 mm is still a finite local coordinate.
    u, v = GridSpec(1e-4).world_to_local(1e7, -1e7)
    assert math.isfinite(u) and math.isfinite(v)


def test_world_points_whose_local_coordinates_overflow() -> None:
    with pytest.raises(InvalidInputError, match=r"world_to_local: .* not finite"):
        GridSpec(1e-4).world_to_local(-1.7e308, 0.0)
    with pytest.raises(InvalidInputError, match="do not broadcast"):
        GridSpec(1.0).world_to_cell([1.0, 2.0], [1.0, 2.0, 3.0])
    with pytest.raises(InvalidInputError, match="rectangular array"):
        GridSpec(1.0).world_to_cell([[1.0], [1.0, 2.0]], 0.0)


# --- kernels ---------------------------------------------------------------------------------

ROOM = np.pad(np.ones((5, 5), bool), 1)  # 5 x 5 free cells inside a one-cell border


@pytest.mark.parametrize(
    "call",
    [
        pytest.param(lambda: kernels.distance_transform(HUGE), id="distance_transform"),
        pytest.param(lambda: kernels.distance_transform(HUGE, return_indices=True), id="edt-idx"),
        pytest.param(lambda: kernels.voronoi_graph(HUGE), id="voronoi_graph"),
        pytest.param(lambda: kernels.label(HUGE), id="label"),
        pytest.param(lambda: kernels.grid_distances(HUGE, [0]), id="grid_distances"),
        pytest.param(lambda: kernels.seen_from(HUGE, HUGE, range_m=1.0), id="seen_from"),
        pytest.param(lambda: OccupancyGrid(HUGE.view(np.uint8), GridSpec(1.0)), id="grid"),
    ],
)
def test_broadcast_views_claiming_huge_shapes_are_refused_before_copying(call) -> None:  # type: ignore[no-untyped-def]
    # 10^12 cells at 5 to 33 bytes each: more than any machine has, refused from the shape.
    with pytest.raises(ResourceLimitError, match=r"needs .* GiB"):
        call()


KERNEL_CALLS = """
    import sys
    import numpy as np
    from mapbench import GridSpec, _core, kernels
    n = 100_000
    huge = np.broadcast_to(np.zeros(1, bool), (n, n))
    calls = {
        "fill_polygons": lambda: kernels.fill_polygons(GridSpec(1.0, rows=n, cols=n), []),
        "fill_even_odd": lambda: _core.fill_even_odd((1.0, 0.0, 0.0, 0.0, n, n), []),
        "_core.label": lambda: _core.label(np.broadcast_to(np.zeros(1, np.uint8), (n, n)), True),
        "distance_transform": lambda: kernels.distance_transform(huge),
        "voronoi_graph": lambda: kernels.voronoi_graph(huge),
        "label": lambda: kernels.label(huge),
    }
    for name, call in calls.items():
        try:
            call()
        except Exception as e:
            print(name, type(e).__name__, str(e)[:120])
        else:
            print(name, "ran")
"""


def test_kernel_allocations_fail_as_errors_in_a_memory_capped_process() -> None:
    # fill_polygons on a 100000^2 spec aborted the interpreter (rc 134) when its allocation
    # failed; the kernels' own allocations are fallible now, or guarded by a probe first.
    done = run_capped(KERNEL_CALLS)
    assert done.returncode == 0, done.stderr[-2000:]
    lines = done.stdout.splitlines()
    assert len(lines) == 6, done.stdout
    for line in lines:
        assert line.split()[1] == "ResourceLimitError", line


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (
            lambda: kernels.distance_transform([[1, 0]], resolution_m=10**400),
            "resolution_m must be in",
        ),
        (
            lambda: kernels.distance_transform([[1, 0], [1]]),
            "obstacles must be a rectangular array",
        ),
        (lambda: kernels.label([[1, 0], [1]]), "mask must be a rectangular array"),
        (lambda: kernels.voronoi_graph([[1], [1, 0]]), "traversable mask must be a rectangular"),
        (
            lambda: kernels.grid_distances(ROOM, [2**63]),
            "cell index 9223372036854775808 lies outside",
        ),
        (lambda: kernels.grid_distances(ROOM, [10**30]), "lies outside the grid's 49 cells"),
        (lambda: kernels.grid_distances(ROOM, [-1]), "cell index -1 lies outside"),
        (lambda: kernels.grid_distances(ROOM, [1.5]), "must be whole cell indices"),
        (lambda: kernels.grid_distances_to(ROOM, [8], [2**64]), "targets: cell index"),
        (lambda: kernels.grid_distances(ROOM, [8], resolution_m=1e-320), "resolution_m must be in"),
        (
            lambda: kernels.seen_from(ROOM, ~ROOM, range_m=1.0, resolution_m=1e-320),
            "resolution_m must be in",
        ),
        (
            lambda: kernels.seen_from(ROOM, ~ROOM, range_m=1e308),
            r"range_m must be in \[0, 1e\+09\]",
        ),
        (lambda: kernels.check_length(1e308, "detect_range_m"), "detect_range_m must be in"),
        (lambda: kernels.check_length(10**400, "endpoint_tolerance_m"), "endpoint_tolerance_m"),
        (lambda: kernels.shortest_path(ROOM, (2**70, 0), (1, 1)), "source"),
        (lambda: kernels.fill_polygons(GridSpec(1.0, rows=3, cols=3), [[(0, 0), (1,)]]), "ring 0"),
    ],
)
def test_kernel_arguments_are_checked(call, match: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(InvalidInputError, match=match):
        call()


def test_cast_rays_from_a_point_whose_cell_coordinates_overflow() -> None:
    grid = OccupancyGrid(np.zeros((4, 4)), GridSpec(0.5))
    with pytest.raises(InvalidInputError, match="not finite"):
        kernels.cast_rays(grid, [(-1.7e308, 0.0)], [0.0], max_range_m=5.0)
    with pytest.raises(InvalidInputError, match=r"origins must be \(N, 2\)"):
        kernels.cast_rays(grid, [1.0, 2.0, 3.0], [0.0], max_range_m=5.0)
    with pytest.raises(InvalidInputError, match="rectangular"):
        kernels.cast_rays(grid, [(1.0, 2.0), (1.0,)], [0.0, 0.0], max_range_m=5.0)
    # The largest range allowed, on cells of 0.5 m: finite in cells, the ray leaves the grid.
    hits = kernels.cast_rays(grid, [(1.0, 1.0)], [0.0], max_range_m=1e9)
    assert hits.ranges_m.tolist() == [1e9]


def test_score_with_ranges_and_tolerances_that_overflowed() -> None:
    # detect_range_m / resolution_m and endpoint_tolerance_m / resolution_m were inf.
    from mapbench.metrics import score

    ideal = worlds.ideal_map("corridor", 0.1)
    for setting in ("detect_range_m", "endpoint_tolerance_m"):
        with pytest.raises(InvalidInputError, match=rf"{setting} must be in \[0, 1e\+09\]"):
            score(ideal, ideal, **{setting: 1e308})


def test_voronoi_graph_without_edges_to_dict() -> None:
    # No free cell: no node, no edge. edge_cells used to hold one empty edge, and to_dict's
    # strict zip raised.
    graph = kernels.voronoi_graph(np.zeros((3, 3), bool))
    assert graph.n_edges == 0 and graph.edge_cells == ()
    assert graph.to_dict() == {"nodes": [], "edges": []}
    # One free cell far from everything: an isolated node and no edge.
    lone = kernels.voronoi_graph(np.pad(np.ones((3, 3), bool), 2), robot_radius_m=0.0)
    data = lone.to_dict()
    assert data["edges"] == [] and [n["kind"] for n in data["nodes"]] == list(lone.node_kinds)


def test_kernel_errors_from_rust_are_mapbench_errors() -> None:
    # A kernel's InvalidArgument and TooLarge reach Python as InvalidInputError (a ValueError)
    # and ResourceLimitError (a MemoryError).
    from mapbench import _core

    with pytest.raises(InvalidInputError, match="resolution_m must be finite and > 0"):
        _core.world_to_cell((-1.0, 0.0, 0.0, 0.0, 1, 1), np.zeros(1), np.zeros(1))
    with pytest.raises(ResourceLimitError):
        _core.distance_transform(np.broadcast_to(np.zeros(1, np.uint8), (2**31, 2**31)), 1.0, False)


# --- worlds ----------------------------------------------------------------------------------


def test_coarse_map_world_needs_no_padded_copy() -> None:
    # --resolution 10000 on a 0.1 m map: k = 100000, and the padded copy of the old block
    # reduction was 100000 x 100000 float32 (37 GiB). Now 1 x 1, from the map's own cells.
    grid = OccupancyGrid(np.array([[0.0, 1.0, 0.5], [0.0, 0.0, 0.5]]), GridSpec(0.1))
    world = worlds.MapWorld.from_grid("tiny", grid)
    coarse = world.rasterise(10000.0)
    assert coarse.shape == (1, 1) and coarse.data.tolist() == [[1.0]]
    # Blocks cut at the edges reduce as the cells inside them do: 2 x 2 blocks of
    #   row 1: 0.0 0.0 | 0.5      -> free (no wall)  | unknown
    #   row 0: 0.0 1.0 | 0.5      -> occupied        | unknown
    assert world.rasterise(0.2).data.tolist() == [[1.0, 0.5]]


def test_world_settings_of_any_size_are_checked() -> None:
    square = [(0, 0), (4, 0), (4, 4), (0, 4)]
    with pytest.raises(InvalidInputError, match="start x_m must be in"):
        worlds.World.from_polygons("w", "", free=[square], start=(10**400, 1, 0))
    with pytest.raises(InvalidInputError, match="wall_thickness_m must be in"):
        worlds.World.from_polygons(
            "w", "", free=[square], start=(1, 1, 0), wall_thickness_m=10**400
        )
    with pytest.raises(InvalidInputError, match=r"start must be \(x_m, y_m, theta_rad\)"):
        worlds.World.from_polygons("w", "", free=[square], start=[[1] * 9] * 9)
