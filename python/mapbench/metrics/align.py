"""SE(2) registration of a generated map onto the ideal one (for maps from SLAM systems whose
frame differs from the ideal's)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mapbench.errors import MapbenchError
from mapbench.grid import UNKNOWN, OccupancyGrid
from mapbench.kernels import distance_transform
from mapbench.metrics.common import check_length

__all__ = ["Alignment", "align_to", "transform_onto"]

#: Coarse search grids are max-pooled to at most this many cells a side.
_COARSE_SIDE = 128
#: Points used for refinement at most (a deterministic stride over the occupied cells).
_MAX_POINTS = 20_000


@dataclass(frozen=True)
class Alignment:
    """An SE(2) transform ``ideal_from_generated`` and how well it fits.

    Attributes
    ----------
    x_m, y_m, yaw_rad : float
        The transform: a point ``p`` of the generated map's world frame lies at
        ``R(yaw) p + (x, y)`` in the ideal's.
    residual_m : float
        Root mean square distance from the transformed occupied cells of the generated map to
        the nearest occupied ideal cell, each distance capped at ``cap_m``.
    inlier_fraction : float
        Share of the generated map's occupied cells within two cells of an ideal wall.
    cap_m : float
        The cap on distances used in the residual.
    aligned : OccupancyGrid
        The generated map transformed onto the ideal grid (nearest cell; unknown outside).
    """

    x_m: float
    y_m: float
    yaw_rad: float
    residual_m: float
    inlier_fraction: float
    cap_m: float
    aligned: OccupancyGrid = field(repr=False)

    def to_dict(self) -> dict[str, Any]:
        """The transform and its fit as floats."""
        return {
            "x_m": self.x_m,
            "y_m": self.y_m,
            "yaw_rad": self.yaw_rad,
            "residual_m": self.residual_m,
            "inlier_fraction": self.inlier_fraction,
        }


def _rot(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def transform_onto(
    ideal: OccupancyGrid, generated: OccupancyGrid, x_m: float, y_m: float, yaw_rad: float
) -> OccupancyGrid:
    """The generated map moved by ``ideal_from_generated = (x_m, y_m, yaw_rad)`` onto the ideal
    grid: each ideal cell takes the generated cell under its centre (unknown outside)."""
    qx, qy = ideal.spec.cell_centres()
    q = np.stack([qx.ravel() - x_m, qy.ravel() - y_m])
    p = _rot(-yaw_rad) @ q
    rows, cols = generated.spec.world_to_cell(p[0], p[1])
    inside = generated.spec.contains(rows, cols)
    out = np.full(ideal.spec.cells, UNKNOWN, np.float32)
    out[inside] = generated.data[rows[inside], cols[inside]]
    return OccupancyGrid(out.reshape(ideal.shape), ideal.spec)


def align_to(
    ideal: OccupancyGrid,
    generated: OccupancyGrid,
    *,
    max_angle_deg: float = 180.0,
    angle_step_deg: float = 1.0,
    min_inlier_fraction: float = 0.5,
) -> Alignment:
    """Estimates the SE(2) transform that puts the generated map's walls on the ideal's.

    A coarse search over angles (every ``angle_step_deg`` within ``+-max_angle_deg``) finds, for
    each angle, the shift that best overlays the occupied cells on max-pooled copies of both
    maps (cross correlation by FFT); the best candidate is refined at full resolution by a
    pattern search that minimises the mean capped distance from the generated occupied cells to
    the nearest ideal occupied cell (chamfer matching on the ideal's distance transform).

    Raises
    ------
    MapbenchError
        A map has no occupied cell, or after the best transform fewer than
        ``min_inlier_fraction`` of the generated occupied cells lie within two cells of an
        ideal wall: the maps do not show the same place well enough to score.

    References
    ----------
    .. [1] H. G. Barrow, J. M. Tenenbaum, R. C. Bolles and H. C. Wolf, "Parametric
       correspondence and chamfer matching", IJCAI 1977, 659-663.
    """
    check_length(max_angle_deg, "max_angle_deg")
    check_length(angle_step_deg, "angle_step_deg", positive=True)
    if not 0.0 <= min_inlier_fraction <= 1.0:
        raise MapbenchError(f"min_inlier_fraction must lie in [0, 1], got {min_inlier_fraction}")
    if not ideal.occupied.any() or not generated.occupied.any():
        which = "ideal" if not ideal.occupied.any() else "generated"
        raise MapbenchError(f"cannot align: the {which} map has no occupied cell")
    spec = ideal.spec
    res = spec.resolution_m
    gr, gc = np.nonzero(generated.occupied)
    stride = max(1, len(gr) // _MAX_POINTS)
    gx, gy = generated.spec.cell_to_world(gr[::stride], gc[::stride])
    pts = np.stack([gx, gy])
    centre = pts.mean(axis=1, keepdims=True)
    local = pts - centre

    # Coarse: max-pooled ideal walls, one FFT cross correlation per angle.
    f = max(1, math.ceil(max(spec.rows, spec.cols) / _COARSE_SIDE))
    rc, cc = math.ceil(spec.rows / f), math.ceil(spec.cols / f)
    occ = np.zeros((rc * f, cc * f), bool)
    occ[: spec.rows, : spec.cols] = ideal.occupied
    a = occ.reshape(rc, f, cc, f).any(axis=(1, 3)).astype(np.float64)
    h, w = 2 * rc, 2 * cc
    fa = np.fft.rfft2(a, s=(h, w))
    best = (-1.0, 0.0, 0.0, 0.0)
    n_steps = math.floor(max_angle_deg / angle_step_deg)
    for k in range(-n_steps, n_steps + 1):
        theta = math.radians(k * angle_step_deg)
        p = _rot(theta) @ local + centre
        r, c = spec.world_to_cell(p[0], p[1])
        r, c = np.floor_divide(r, f) + rc // 2, np.floor_divide(c, f) + cc // 2
        ok = (r >= 0) & (r < h) & (c >= 0) & (c < w)
        b = np.zeros((h, w))
        b[r[ok], c[ok]] = 1.0
        corr = np.fft.irfft2(fa * np.conj(np.fft.rfft2(b)), s=(h, w))
        s = np.unravel_index(int(np.argmax(corr)), corr.shape)
        value = float(corr[s])
        if value > best[0] + 1e-9:
            sr = (s[0] + h // 2) % h - h // 2 + rc // 2
            sc = (s[1] + w // 2) % w - w // 2 + cc // 2
            # A shift of (sr, sc) coarse cells along the grid's axes, as a world vector.
            shift = _rot(spec.origin_yaw_rad) @ np.array([sc * f * res, sr * f * res])
            best = (value, theta, float(shift[0]), float(shift[1]))

    # Fine: pattern search on the capped chamfer distance.
    dist = distance_transform(ideal.occupied, resolution_m=res)
    cap = max(10 * res, 2 * f * res)

    def cost(theta: float, tx: float, ty: float) -> tuple[float, np.ndarray]:
        p = _rot(theta) @ local + centre + np.array([[tx], [ty]])
        r, c = spec.world_to_cell(p[0], p[1])
        inside = spec.contains(r, c)
        d = np.full(r.shape, cap)
        d[inside] = np.minimum(dist[r[inside], c[inside]], cap)
        return float(d.mean()), d

    theta, tx, ty = best[1], best[2], best[3]
    current, _ = cost(theta, tx, ty)
    step_t, step_a = f * res, math.radians(angle_step_deg)
    while step_t >= res / 8 or step_a >= math.radians(0.02):
        improved = False
        for dt, dx, dy in (
            (step_a, 0, 0),
            (-step_a, 0, 0),
            (0, step_t, 0),
            (0, -step_t, 0),
            (0, 0, step_t),
            (0, 0, -step_t),
        ):
            value, _ = cost(theta + dt, tx + dx, ty + dy)
            if value < current - 1e-12:
                current, theta, tx, ty, improved = value, theta + dt, tx + dx, ty + dy, True
                break
        if not improved:
            step_t, step_a = step_t / 2, step_a / 2
    _, d = cost(theta, tx, ty)
    inliers = float(np.mean(d <= 2 * res))
    residual = float(np.sqrt(np.mean(d**2)))
    # ideal_from_generated: R p + (c + t - R c).
    offset = centre[:, 0] + np.array([tx, ty]) - _rot(theta) @ centre[:, 0]
    yaw = math.atan2(math.sin(theta), math.cos(theta))
    if inliers < min_inlier_fraction:
        raise MapbenchError(
            f"alignment failed: after the best transform found (x {offset[0]:.3f} m, "
            f"y {offset[1]:.3f} m, yaw {math.degrees(yaw):.2f} deg) only {inliers:.0%} of the "
            f"generated map's occupied cells lie within two cells of an ideal wall (need "
            f"{min_inlier_fraction:.0%}); the maps may not show the same place"
        )
    aligned = transform_onto(ideal, generated, float(offset[0]), float(offset[1]), yaw)
    return Alignment(float(offset[0]), float(offset[1]), yaw, residual, inliers, cap, aligned)
