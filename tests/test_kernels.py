"""Shared grid kernels against trusted references (scipy, brute force)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy import ndimage

from mapbench import GridSpec, InvalidInputError, distance_transform
from mapbench.kernels import fill_polygons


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
