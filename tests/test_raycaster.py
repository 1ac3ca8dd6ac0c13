"""The prepared ray caster (:class:`mapbench.kernels.RayCaster`) against the previous exact
kernel, which stays in ``mapbench._core.cast_rays`` as the reference, and the distance transform's
new passes against scipy on real maps."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage

import mapbench
from conftest import real_map_yamls
from mapbench import GridSpec, InvalidInputError, OccupancyGrid, _core
from mapbench.kernels import RayCaster, cast_rays, distance_transform


def _old(occ: np.ndarray, poses: np.ndarray, max_range: float) -> tuple[np.ndarray, ...]:
    """The previous kernel's hits with cells as (row, col)."""
    d, flat, normal = _core.cast_rays(np.ascontiguousarray(occ, np.uint8), None, poses, max_range)
    cols = occ.shape[1]
    cells = np.where(flat[:, None] >= 0, np.stack([flat // cols, flat % cols], axis=1), -1)
    return d, cells, normal


def _poses(rng: np.random.Generator, shape: tuple[int, int], n: int) -> np.ndarray:
    """Origins inside and around the grid, some on cell and block boundaries; angles uniform
    with the axes and diagonals mixed in."""
    rows, cols = shape
    u = rng.uniform(-0.2 * cols, 1.2 * cols, n)
    v = rng.uniform(-0.2 * rows, 1.2 * rows, n)
    on_line = rng.random(n) < 0.15
    u[on_line] = np.round(u[on_line])
    on_block = rng.random(n) < 0.15
    v[on_block] = 8 * rng.integers(0, rows // 8 + 1, int(on_block.sum()))
    a = rng.uniform(-math.pi, math.pi, n)
    axis = rng.random(n) < 0.1
    a[axis] = rng.integers(-4, 4, int(axis.sum())) * math.pi / 4
    return np.ascontiguousarray(np.stack([u, v, a], axis=1))


def test_ray_caster_by_hand() -> None:
    # 1 x 4 grid of 0.5 m cells, the last occupied: from x = 0.25 m along +x the ray enters the
    # occupied cell's west face at x = 1.5 m, 1.25 m away; its normal points back (-1, 0). Along
    # -x it leaves the grid: no hit, the range is max_range_m.
    g = OccupancyGrid([[0, 0, 0, 1]], GridSpec(0.5, rows=1, cols=4))
    hits = RayCaster(g).cast([(0.25, 0.25), (0.25, 0.25)], [0.0, math.pi], max_range_m=5.0)
    assert hits.ranges_m.tolist() == [1.25, 5.0]
    assert hits.cells.tolist() == [[0, 3], [-1, -1]]
    assert hits.normals.tolist()[0] == [-1.0, 0.0]
    # Within range 1.0 m it sees nothing.
    short = RayCaster(g).cast([(0.25, 0.25)], [0.0], max_range_m=1.0)
    assert short.ranges_m.tolist() == [1.0] and short.cells.tolist() == [[-1, -1]]


@settings(max_examples=60, deadline=None)
@given(
    st.integers(0, 2**32 - 1),
    st.integers(1, 70),
    st.integers(1, 70),
    st.sampled_from([0.0, 0.01, 0.05, 0.2, 0.5]),
)
def test_ray_caster_equals_the_old_kernel_on_random_grids(
    seed: int, rows: int, cols: int, density: float
) -> None:
    rng = np.random.default_rng(seed)
    occ = (rng.random((rows, cols)) < density).astype(np.uint8)
    before = occ.copy()
    poses = _poses(rng, (rows, cols), 300)
    caster = _core.RayCaster(occ)
    for max_range in (2.5, 40.0, 1e6):
        new = caster.cast(poses, max_range, 1)
        for got, want in zip(new, _old(occ, poses, max_range), strict=True):
            np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(occ, before)


@pytest.mark.parametrize("path", real_map_yamls(), ids=lambda p: p.stem)
def test_ray_caster_equals_the_old_kernel_on_real_maps(path: Path, shared_data: Path) -> None:
    grid = mapbench.read_map(path)
    occ = grid.occupied.astype(np.uint8)
    rng = np.random.default_rng(len(path.stem))
    poses = _poses(rng, occ.shape, 20_000)
    caster = _core.RayCaster(occ)
    assert caster.shape == occ.shape
    for max_range in (100.0, 1e5):
        for threads in (1, 2):
            new = caster.cast(poses, max_range, threads)
            for got, want in zip(new, _old(occ, poses, max_range), strict=True):
                np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("path", real_map_yamls(), ids=lambda p: p.stem)
def test_the_api_path_equals_the_old_kernel_on_real_maps(path: Path, shared_data: Path) -> None:
    # World coordinates (the maps' own origins), through RayCaster.cast and cast_rays, against
    # cast_rays(accelerated=True), which still runs the previous kernel (on a distance field,
    # bit-identical to its exact traversal).
    grid = mapbench.read_map(path)
    spec = grid.spec
    rng = np.random.default_rng(1)
    n = 5000
    origins = np.stack(
        [
            spec.origin_x_m + rng.uniform(0, spec.cols * spec.resolution_m, n),
            spec.origin_y_m + rng.uniform(0, spec.rows * spec.resolution_m, n),
        ],
        axis=1,
    )
    angles = rng.uniform(-math.pi, math.pi, n)
    old = cast_rays(grid, origins, angles, max_range_m=8.0, accelerated=True)
    for new in (
        RayCaster(grid).cast(origins, angles, max_range_m=8.0),
        cast_rays(grid, origins, angles, max_range_m=8.0),
    ):
        np.testing.assert_array_equal(new.ranges_m, old.ranges_m)
        np.testing.assert_array_equal(new.cells, old.cells)
        np.testing.assert_array_equal(new.normals, old.normals)


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    resolution=st.sampled_from([0.05, 0.1, 0.3, 1.0, 0.07]),
    yaw=st.one_of(st.just(0.0), st.floats(-4.0, 4.0, allow_nan=False)),
    origin=st.tuples(st.floats(-50.0, 50.0), st.floats(-50.0, 50.0)),
)
def test_the_world_frame_cast_is_the_python_conversion(
    seed: int, resolution: float, yaw: float, origin: tuple[float, float]
) -> None:
    # RayCaster.cast converts poses and hits in the kernel (cast_world); cast_rays still does it
    # in Python (_local_poses, _hits): the same ranges, cells and normals to the bit, on grids
    # with any resolution, origin and yaw (the normals turned by it).
    rng = np.random.default_rng(seed)
    occ = rng.random((37, 53)) < 0.08
    spec = GridSpec(resolution, origin[0], origin[1], yaw, rows=37, cols=53)
    grid = OccupancyGrid(occ.astype(np.float32), spec)
    n = 400
    local = _poses(rng, occ.shape, n)
    lx, ly = local[:, 0] * resolution, local[:, 1] * resolution
    x = origin[0] + math.cos(yaw) * lx - math.sin(yaw) * ly
    y = origin[1] + math.sin(yaw) * lx + math.cos(yaw) * ly
    origins = np.stack([x, y], axis=1)
    angles = local[:, 2] + yaw
    max_range = float(rng.uniform(0.0, 60.0)) * resolution
    want = cast_rays(grid, origins, angles, max_range_m=max_range)
    for threads in (1, 0):
        got = RayCaster(grid).cast(origins, angles, max_range_m=max_range, threads=threads)
        np.testing.assert_array_equal(got.ranges_m, want.ranges_m)
        np.testing.assert_array_equal(got.cells, want.cells)
        np.testing.assert_array_equal(got.normals, want.normals)
    # Inputs are not modified.
    np.testing.assert_array_equal(origins, np.stack([x, y], axis=1))


def test_the_world_frame_cast_on_two_threads_is_the_same() -> None:
    # 20 000 rays: two chunks of 10 000 on two threads, in input order, the same as on one.
    rng = np.random.default_rng(5)
    occ = rng.random((200, 300)) < 0.02
    spec = GridSpec(0.05, -3.0, 1.5, 0.3, rows=200, cols=300)
    caster = RayCaster(OccupancyGrid(occ.astype(np.float32), spec))
    origins = np.stack([rng.uniform(-5, 15, 20_000), rng.uniform(-2, 12, 20_000)], axis=1)
    angles = rng.uniform(-math.pi, math.pi, 20_000)
    one = caster.cast(origins, angles, max_range_m=6.0, threads=1)
    two = caster.cast(origins, angles, max_range_m=6.0, threads=2)
    for a, b in zip(
        (one.ranges_m, one.cells, one.normals), (two.ranges_m, two.cells, two.normals), strict=True
    ):
        np.testing.assert_array_equal(a, b)
    assert (one.cells[:, 0] >= 0).mean() > 0.3  # most rays hit something


def test_world_frame_overflow_is_named() -> None:
    # A point whose grid coordinates overflow (1e308 m on 1e-4 m cells) is refused, naming the
    # conversion, before any ray is cast; as cast_rays refuses it.
    grid = OccupancyGrid([[0, 1]], GridSpec(1e-4, rows=1, cols=2))
    for cast in (RayCaster(grid).cast, lambda o, a, **k: cast_rays(grid, o, a, **k)):
        with pytest.raises(InvalidInputError, match="world_to_local"):
            cast([(1e308, 0.0)], [0.0], max_range_m=1.0)


def test_the_caster_keeps_its_own_copy() -> None:
    p = np.zeros((4, 8), np.float32)
    p[:, 6] = 1.0
    grid = OccupancyGrid(p, GridSpec(1.0, rows=4, cols=8))
    caster = RayCaster(grid)
    p[:, 3] = 1.0  # the caller's array changes after the caster was made
    hits = caster.cast([(0.5, 1.5)], [0.0], max_range_m=20.0)
    assert hits.cells.tolist() == [[1, 6]] and hits.ranges_m.tolist() == [5.5]


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"threads": -1}, "threads"),
        ({"threads": 1.5}, "threads"),
        ({"threads": True}, "threads"),
        ({"max_range_m": -1.0}, "max_range_m"),
        ({"max_range_m": math.nan}, "max_range_m"),
    ],
)
def test_bad_cast_arguments_are_named(kwargs: dict[str, float], match: str) -> None:
    grid = OccupancyGrid([[0, 1]], GridSpec(1.0, rows=1, cols=2))
    args = {"max_range_m": 5.0, **kwargs}
    with pytest.raises(InvalidInputError, match=match):
        RayCaster(grid).cast([(0.5, 0.5)], [0.0], **args)


def test_bad_caster_inputs_are_named() -> None:
    grid = OccupancyGrid([[0, 1]], GridSpec(1.0, rows=1, cols=2))
    with pytest.raises(InvalidInputError, match="OccupancyGrid"):
        RayCaster(np.zeros((2, 2)))  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match="finite"):
        RayCaster(grid).cast([(math.inf, 0.5)], [0.0], max_range_m=5.0)
    with pytest.raises(InvalidInputError, match="angles"):
        RayCaster(grid).cast([(0.5, 0.5)], [0.0, 1.0], max_range_m=5.0)


@pytest.mark.parametrize("path", real_map_yamls(), ids=lambda p: p.stem)
def test_edt_equals_scipy_on_real_maps(path: Path, shared_data: Path) -> None:
    # The distance-only path (its own pass 1, the square root fused into pass 2) and the path
    # with nearest obstacles, both against scipy, on the non-free cells of every real map.
    obstacles = ~mapbench.read_map(path).free
    ref, ref_idx = ndimage.distance_transform_edt(~obstacles, return_indices=True)
    np.testing.assert_array_equal(distance_transform(obstacles), ref)
    d, idx = distance_transform(obstacles, return_indices=True)
    np.testing.assert_array_equal(d, ref)
    # Nearest obstacles may differ from scipy's in ties; each is an obstacle at that distance.
    rows, cols = np.indices(obstacles.shape)
    assert obstacles[idx[0], idx[1]].all()
    np.testing.assert_array_equal(np.sqrt((idx[0] - rows) ** 2 + (idx[1] - cols) ** 2), ref)
    assert ref_idx.shape == idx.shape
