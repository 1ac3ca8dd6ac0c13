"""Shared grid kernels against trusted references (scipy, brute force)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy import ndimage

from mapbench import GridSpec, InvalidInputError, OccupancyGrid, cast_rays, distance_transform
from mapbench.kernels import (
    fill_polygons,
    grid_distances,
    grid_distances_to,
    label,
    seen_from,
    voronoi_graph,
)


def test_edt_hand_worked() -> None:
    # One obstacle at [0, 0]; 0.5 m cells: d[r, c] = 0.5 * sqrt(r² + c²).
    d = distance_transform([[1, 0, 0], [0, 0, 0]], resolution_m=0.5)
    np.testing.assert_allclose(d, 0.5 * np.sqrt([[0, 1, 4], [1, 2, 5]]))


@settings(max_examples=200, deadline=None)
@given(arrays(np.bool_, st.tuples(st.integers(1, 40), st.integers(1, 40))))
def test_edt_equals_scipy_bit_for_bit(obstacles: np.ndarray) -> None:
    before = obstacles.copy()
    d, idx = distance_transform(obstacles, return_indices=True)
    np.testing.assert_array_equal(obstacles, before)  # input untouched
    if not obstacles.any():
        assert np.isinf(d).all() and (idx == -1).all()
        return
    ref = ndimage.distance_transform_edt(~obstacles)
    np.testing.assert_array_equal(d, ref)
    # The returned index is an obstacle at exactly that distance (ties may pick another one).
    assert obstacles[idx[0], idx[1]].all()
    rr, cc = np.indices(obstacles.shape)
    np.testing.assert_array_equal(np.sqrt((rr - idx[0]) ** 2 + (cc - idx[1]) ** 2), d)


@settings(max_examples=150, deadline=None)
@given(
    st.integers(1, 300),
    st.integers(1, 300),
    st.sampled_from([0.0, 0.0005, 0.01, 0.2, 0.7]),
    st.sampled_from([1.0, 0.05, 0.1, 0.3]),
    st.integers(0, 2**32 - 1),
)
def test_edt_distance_only_equals_scipy_bit_for_bit(
    rows: int, cols: int, density: float, resolution_m: float, seed: int
) -> None:
    # The distance-only path (strips of rows, rows split at obstacles, a square-root table)
    # on random masks of up to 300 x 300 (several strips), from empty to dense, sparse enough
    # for distances beyond the table: scipy's distances times the cell size, bit for bit.
    obstacles = np.random.default_rng(seed).random((rows, cols)) < density
    before = obstacles.copy()
    d = distance_transform(obstacles, resolution_m=resolution_m)
    np.testing.assert_array_equal(obstacles, before)  # read in place, not modified
    if not obstacles.any():
        assert np.isinf(d).all()
        return
    np.testing.assert_array_equal(d, ndimage.distance_transform_edt(~obstacles) * resolution_m)


def test_edt_distance_only_counts_every_non_zero_byte() -> None:
    # A boolean view of bytes other than 0 and 1 (read in place by the distance-only path),
    # an integer mask and a float mask give the same distances as the 0/1 mask.
    raw = np.zeros((6, 7), np.uint8)
    raw[1, 2], raw[4, 5], raw[0, 6] = 1, 2, 255
    want = distance_transform(raw != 0)
    np.testing.assert_array_equal(want, ndimage.distance_transform_edt(raw == 0))
    for mask in (raw.view(np.bool_), raw, raw.astype(np.float32) * 0.5):
        np.testing.assert_array_equal(distance_transform(mask), want)


def test_edt_memory_layout_does_not_matter() -> None:
    rng = np.random.default_rng(3)
    m = rng.random((30, 50)) < 0.1
    np.testing.assert_array_equal(distance_transform(m), distance_transform(np.asfortranarray(m)))
    np.testing.assert_array_equal(
        distance_transform(m[:, ::2]), distance_transform(m[:, ::2].copy())
    )


def test_edt_resolution_scales() -> None:
    m = np.zeros((20, 20), bool)
    m[5, 7] = True
    np.testing.assert_allclose(
        distance_transform(m, resolution_m=0.05),
        ndimage.distance_transform_edt(~m, sampling=0.05),
        rtol=1e-12,
    )


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_edt_bad_resolution(bad: float) -> None:
    with pytest.raises(InvalidInputError, match="resolution_m"):
        distance_transform(np.zeros((2, 2), bool), resolution_m=bad)


def test_edt_rejects_non_2d() -> None:
    with pytest.raises(InvalidInputError, match="2-D"):
        distance_transform(np.zeros(4, bool))


def test_fill_matches_brute_force_point_in_polygon() -> None:
    # A concave, rotated polygon on a grid with yaw: every cell centre tested by the even-odd
    # crossing rule written out in numpy.
    spec = GridSpec(0.1, -1.0, -0.5, 0.3, rows=40, cols=50)
    ring = np.array([(0.0, 0.0), (3.0, 0.2), (1.2, 1.0), (2.5, 2.7), (-0.4, 2.0)])
    got = fill_polygons(spec, [ring])
    x, y = spec.cell_centres()
    inside = np.zeros(spec.shape, bool)
    for (x0, y0), (x1, y1) in zip(ring, np.roll(ring, -1, axis=0), strict=True):
        crosses = (y0 <= y) != (y1 <= y)
        with np.errstate(divide="ignore", invalid="ignore"):
            xc = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
        inside ^= crosses & (x < xc)
    assert got.sum() > 100
    np.testing.assert_array_equal(got, inside)


def test_fill_shared_edge_gives_each_cell_to_one_polygon() -> None:
    spec = GridSpec(0.25, rows=8, cols=8)
    left = [(0.0, 0.0), (1.0, 0.0), (1.3, 2.0), (0.0, 2.0)]
    right = [(1.0, 0.0), (2.0, 0.0), (2.0, 2.0), (1.3, 2.0)]
    a, b = fill_polygons(spec, [left]), fill_polygons(spec, [right])
    assert not (a & b).any() and (a | b).all()


def test_fill_rejects_bad_rings() -> None:
    spec = GridSpec(1.0, rows=2, cols=2)
    with pytest.raises(InvalidInputError, match="ring 0"):
        fill_polygons(spec, [[(0.0, 0.0, 1.0)]])
    with pytest.raises(InvalidInputError, match="non-finite"):
        fill_polygons(spec, [[(0.0, 0.0), (np.nan, 1.0), (1.0, 1.0)]])


@settings(max_examples=100, deadline=None)
@given(arrays(np.bool_, st.tuples(st.integers(1, 30), st.integers(1, 30))))
def test_label_equals_scipy(mask: np.ndarray) -> None:
    for connectivity, structure in ((8, np.ones((3, 3))), (4, None)):
        got, n = label(mask, connectivity=connectivity)
        want, m = ndimage.label(mask, structure=structure)
        assert n == m
        np.testing.assert_array_equal(got, want)


def test_grid_distances_by_hand() -> None:
    # A 3 x 4 grid with a wall at [0, 1] and [1, 1]; from [0, 0] the way to [0, 2] goes up to
    # row 2, across and down: [0,0] -> [1,0] edge, -> [2,1] diagonal? Its edge neighbours are
    # [2,0] (free) and [1,1] (wall), so that diagonal is refused: up to [2,0] (edge), then
    # [2,1] edge, then [1,2] diagonal (neighbours [1,1] wall: refused) -> [2,2] edge, [1,2]
    # edge, [0,2] edge: 6 edge steps = 6 * 0.5 m.
    t = np.ones((3, 4), bool)
    t[0, 1] = t[1, 1] = False
    d = grid_distances(t, [0], resolution_m=0.5)
    assert d[0, 2] == pytest.approx(3.0)
    assert d[2, 1] == pytest.approx(1.5)
    assert np.isinf(d[0, 1]) and np.isinf(d[1, 1])
    with pytest.raises(InvalidInputError, match="not traversable"):
        grid_distances(t, [1])


def _reference_distances(t: np.ndarray, source: int) -> np.ndarray:
    """Dijkstra written out in Python with the same step rule, for comparison."""
    import heapq

    rows, cols = t.shape
    dist = np.full(t.shape, np.inf)
    r0, c0 = divmod(source, cols)
    dist[r0, c0] = 0.0
    heap = [(0.0, r0, c0)]
    while heap:
        d, r, c = heapq.heappop(heap)
        if d > dist[r, c]:
            continue
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                rr, cc = r + dr, c + dc
                if (dr, dc) == (0, 0) or not (0 <= rr < rows and 0 <= cc < cols) or not t[rr, cc]:
                    continue
                if dr and dc and not (t[r + dr, c] and t[r, c + dc]):
                    continue
                nd = d + (math.sqrt(2) if dr and dc else 1.0)
                if nd < dist[rr, cc]:
                    dist[rr, cc] = nd
                    heapq.heappush(heap, (nd, rr, cc))
    return dist


def _random_grid_and_source(
    rng: np.random.Generator,
) -> tuple[np.ndarray, int] | None:
    """A 12 x 15 grid, 75 % traversable, and a random traversable source (None if none)."""
    t = rng.random((12, 15)) < 0.75
    free = np.flatnonzero(t)
    return None if not free.size else (t, int(free[rng.integers(free.size)]))


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_grid_distances_match_a_python_dijkstra(seed: int) -> None:
    drawn = _random_grid_and_source(np.random.default_rng(seed))
    if drawn is None:
        return
    t, s = drawn
    np.testing.assert_allclose(grid_distances(t, [s]), _reference_distances(t, s), rtol=1e-12)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_grid_distances_to_equal_the_full_search_at_the_targets(seed: int) -> None:
    rng = np.random.default_rng(seed)
    drawn = _random_grid_and_source(rng)
    if drawn is None:
        return
    t, s = drawn
    targets = rng.integers(0, t.size, int(rng.integers(0, 6)))
    full = grid_distances(t, [s], resolution_m=0.05).ravel()[targets]
    assert np.array_equal(grid_distances_to(t, [s], targets, resolution_m=0.05), full)


def test_seen_from_a_room_with_a_pillar() -> None:
    # A 7 x 7 room (cells 1..7) inside a ring wall, the region one cell [1, 1] in a corner, a
    # pillar at [3, 3]. The wall cells straight along row 1 and column 1 are seen; the cell
    # diagonally behind the pillar, [5, 5], is in its shadow and so is the wall corner [8, 8].
    occ = np.zeros((9, 9), bool)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = True
    occ[3, 3] = True
    region = np.zeros_like(occ)
    region[1, 1] = True
    seen = seen_from(region, occ, range_m=20.0)
    assert seen[1, 8] and seen[8, 1] and seen[3, 3] and seen[1, 1]
    assert not seen[5, 5] and not seen[8, 8] and not seen[4, 4]
    # Within range only: 3 cells.
    near = seen_from(region, occ, range_m=3.0)
    assert near[1, 4] and not near[1, 5]


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_voronoi_skeleton_keeps_the_topology(seed: int) -> None:
    # Random rooms with pillars: the skeleton lies in the free space, has one 8-connected piece
    # per 8-connected piece of free space, and one hole per hole of it.
    rng = np.random.default_rng(seed)
    free = np.zeros((30, 40), bool)
    free[2:-2, 2:-2] = True
    for _ in range(rng.integers(0, 6)):
        r, c = rng.integers(4, 26), rng.integers(4, 36)
        free[r : r + rng.integers(1, 4), c : c + rng.integers(1, 4)] = False
    g = voronoi_graph(free, robot_radius_m=0.0, min_branch_m=0.0)
    skel = g.skeleton
    assert not (skel & ~free).any()
    eight = np.ones((3, 3))
    assert ndimage.label(skel, eight)[1] == ndimage.label(free, eight)[1]
    # Holes: 4-connected components of the complement, less the outside.
    assert ndimage.label(~skel)[1] == ndimage.label(~free)[1]
    assert g.n_cycles == ndimage.label(~free)[1] - 1


def test_voronoi_graph_of_a_corridor_by_hand() -> None:
    # A corridor 5 cells wide and 20 long: one edge between two dead ends once the corner
    # spurs (under 6 cells) are pruned; its cells keep a clearance of at least 1 cell.
    free = np.zeros((7, 22), bool)
    free[1:6, 1:21] = True
    g = voronoi_graph(free, robot_radius_m=0.0, min_branch_m=6.0, resolution_m=0.1)
    assert g.node_kinds == ("dead_end", "dead_end") and g.n_edges == 1
    assert 1.9 <= g.edge_lengths_m[0] <= 2.2
    assert g.edge_min_clearance_m[0] >= 0.1
    assert (g.skeleton[3, 4:18]).all()  # the middle row
    with pytest.raises(InvalidInputError, match="robot_radius_m"):
        voronoi_graph(free, robot_radius_m=-1.0)


def _first_occupied_by_sampling(occ: np.ndarray, u: float, v: float, a: float, rng: float):  # type: ignore[no-untyped-def]
    """Walks the ray in steps of 1e-3 cells: the first occupied cell it samples and the
    distance at which it does, or None."""
    t = np.arange(0.0, rng, 1e-3)
    uu, vv = u + t * math.cos(a), v + t * math.sin(a)
    c, r = np.floor(uu).astype(int), np.floor(vv).astype(int)
    inside = (r >= 0) & (r < occ.shape[0]) & (c >= 0) & (c < occ.shape[1])
    first_out = np.argmin(inside) if not inside.all() else len(t)
    r, c = r[:first_out], c[:first_out]
    hit = occ[r, c]
    if not hit.any():
        return None
    k = int(np.argmax(hit))
    return (int(r[k]), int(c[k])), float(t[k])


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_cast_rays_match_a_sampled_reference(seed: int) -> None:
    # The exact traversal finds the first occupied cell the ray touches. A sampler walking in
    # steps of 1e-3 cells finds the same cell at the same distance (to within a step), except
    # where the ray clips a corner of a cell over less than a step: then the caster's hit is an
    # occupied cell entered no later than the sampler's, within two steps of it.
    rng = np.random.default_rng(seed)
    occ = rng.random((25, 30)) < 0.08
    grid_ = OccupancyGrid(occ.astype(np.float32), GridSpec(1.0, rows=25, cols=30))
    origins = rng.uniform((0.0, 0.0), (30.0, 25.0), (50, 2))
    angles = rng.uniform(-math.pi, math.pi, 50)
    fast = cast_rays(grid_, origins, angles, max_range_m=15.0, accelerated=True)
    exact = cast_rays(grid_, origins, angles, max_range_m=15.0)
    np.testing.assert_array_equal(fast.cells, exact.cells)
    np.testing.assert_array_equal(fast.ranges_m, exact.ranges_m)
    for (u, v), a, cell, dist in zip(origins, angles, exact.cells, exact.ranges_m, strict=True):
        sampled = _first_occupied_by_sampling(occ, u, v, a, 15.0)
        if sampled is None:
            if tuple(cell) != (-1, -1) and dist < 15.0 - 2e-3:
                # A clipped corner the sampler stepped over (see below).
                t0, t1 = _slab(u, v, a, cell)
                assert t0 == pytest.approx(dist, abs=1e-9) and t1 - t0 < 2e-3
            continue
        want, t = sampled
        assert tuple(cell) != (-1, -1)
        assert occ[cell[0], cell[1]]
        if tuple(cell) == want:
            assert t - 2e-3 <= dist <= t + 1e-9
        else:
            # A clipped corner: the ray's chord through the caster's cell (slab test) starts at
            # the reported distance and is too short for the sampler to see.
            t0, t1 = _slab(u, v, a, cell)
            assert t0 == pytest.approx(dist, abs=1e-9) and t1 - t0 < 2e-3 and dist <= t


def _slab(u: float, v: float, a: float, cell: np.ndarray) -> tuple[float, float]:
    """Entry and exit parameters of the ray through the closed square of ``cell``."""
    lo, hi = [-math.inf], [math.inf]
    for o, d, c in ((u, math.cos(a), int(cell[1])), (v, math.sin(a), int(cell[0]))):
        if abs(d) < 1e-15:
            assert c <= o <= c + 1
            continue
        ta, tb = sorted(((c - o) / d, (c + 1 - o) / d))
        lo.append(ta)
        hi.append(tb)
    return max(lo), min(hi)


_coords = arrays(
    np.float64,
    st.tuples(st.integers(0, 30), st.just(2)),
    elements=st.floats(-10, 10, allow_nan=False, width=64),
)


@settings(max_examples=200, deadline=None)
@given(_coords, _coords, st.floats(0, 3))
def test_line_support_equals_numpy(points: np.ndarray, origins: np.ndarray, tol: float) -> None:
    # The RANSAC consensus count of the LFP filter: the kernel must count exactly the points
    # numpy finds within tol of each line (normals: the origins rotated and normalised).
    from mapbench import _core

    angle = np.arctan2(origins[:, 1], origins[:, 0])
    normals = np.stack([np.cos(angle), np.sin(angle)], axis=1)
    before = points.copy()
    counts = _core.line_support(points, origins, normals, tol)
    off = points[None, :, :] - origins[:, None, :]
    dist = np.abs(off[..., 0] * normals[:, None, 0] + off[..., 1] * normals[:, None, 1])
    np.testing.assert_array_equal(counts, (dist <= tol).sum(axis=1))
    np.testing.assert_array_equal(points, before)
