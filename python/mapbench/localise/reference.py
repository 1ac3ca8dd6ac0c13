"""A plain numpy Monte Carlo localisation, vectorised over particles in the manner of ROS amcl:
the reference the Rust kernels are tested against on small inputs, and measured beside in
``benchmarks/localise.py``.

Each function restates one formula of :mod:`mapbench.localise.mcl`'s kernels (Probabilistic
Robotics table 5.6, tables 6.1 and 6.3, table 4.4; Fox 2003 equation 12) without sharing code
with them, so agreement is evidence that both follow the book.
"""

from __future__ import annotations

import math

import numpy as np

from mapbench.grid import OccupancyGrid
from mapbench.kernels import cast_rays, distance_transform
from mapbench.localise.mcl import BeamModel, LikelihoodField, _default_rays
from mapbench.logs.sensorlog import SensorLog, SensorRig

__all__ = [
    "beam_log_likelihood",
    "beam_probability",
    "field_log_likelihood",
    "field_table",
    "kld_bound",
    "low_variance_indices",
    "motion",
    "run",
]


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def motion(
    particles: np.ndarray,
    prev: tuple[float, float, float],
    cur: tuple[float, float, float],
    noise: tuple[float, float, float, float],
    min_translation_m: float,
    normals: np.ndarray,
) -> np.ndarray:
    """Particles moved by ``sample_motion_model_odometry`` (table 5.6) with the given standard
    normal draws ``(N, 3)`` for rot1, trans, rot2."""
    a1, a2, a3, a4 = noise
    dx, dy = cur[0] - prev[0], cur[1] - prev[1]
    trans = math.hypot(dx, dy)
    rot1 = 0.0 if trans < min_translation_m else float(_wrap(math.atan2(dy, dx) - prev[2]))
    rot2 = float(_wrap(cur[2] - prev[2] - rot1))

    def fold(r: float) -> float:
        a = abs(float(_wrap(r)))
        return min(a, math.pi - a)

    r1, r2 = fold(rot1), fold(rot2)
    sd1 = math.sqrt(a1 * r1 * r1 + a2 * trans * trans)
    sdt = math.sqrt(a3 * trans * trans + a4 * (r1 * r1 + r2 * r2))
    sd2 = math.sqrt(a1 * r2 * r2 + a2 * trans * trans)
    h1 = rot1 - normals[:, 0] * sd1
    ht = trans - normals[:, 1] * sdt
    h2 = rot2 - normals[:, 2] * sd2
    p = np.asarray(particles, np.float64)
    return np.stack(
        [
            p[:, 0] + ht * np.cos(p[:, 2] + h1),
            p[:, 1] + ht * np.sin(p[:, 2] + h1),
            _wrap(p[:, 2] + h1 + h2),
        ],
        axis=1,
    )


def _beam_ends(
    particles: np.ndarray, rig: SensorRig, rays: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World origins ``(N, n, 2)`` of the transducers and headings ``(N, n, rays)`` of the rays
    across each beam."""
    t = rig.poses()
    p = np.asarray(particles, np.float64)
    c, s = np.cos(p[:, 2])[:, None], np.sin(p[:, 2])[:, None]
    ox = p[:, 0:1] + c * t[None, :, 0] - s * t[None, :, 1]
    oy = p[:, 1:2] + s * t[None, :, 0] + c * t[None, :, 1]
    offsets = (
        np.zeros(1) if rays == 1 else rig.beam_width_rad * (np.arange(rays) / (rays - 1) - 0.5)
    )
    heading = p[:, 2:3, None] + t[None, :, 2:3] + offsets[None, None, :]
    return ox, oy, heading


def field_table(grid: OccupancyGrid, rig: SensorRig, model: LikelihoodField) -> np.ndarray:
    """``ln(z_hit N(d; 0, sigma²) + z_rand / max_range)`` per cell, ``d`` the cell's distance to
    the nearest occupied cell (table 6.3, line 8), as float32."""
    dist = distance_transform(grid.occupied, resolution_m=grid.resolution_m)
    rand = model.z_rand / rig.max_range_m
    norm = model.z_hit / (model.sigma_hit_m * math.sqrt(2 * math.pi))
    return np.log(norm * np.exp(-0.5 * (dist / model.sigma_hit_m) ** 2) + rand).astype(np.float32)


def field_log_likelihood(
    grid: OccupancyGrid,
    rig: SensorRig,
    model: LikelihoodField,
    particles: np.ndarray,
    ranges_m: np.ndarray,
    no_echo: np.ndarray,
    table: np.ndarray | None = None,
) -> np.ndarray:
    """``ln p(z | x, m)`` of one scan at each particle under the likelihood field (table 6.3),
    the beam's best-explained end point across its rays; no-echo readings skipped. ``table``:
    :func:`field_table` of the map, computed here when not given."""
    rays = _default_rays(rig, model.rays_per_beam)
    rand = model.z_rand / rig.max_range_m
    if table is None:
        table = field_table(grid, rig, model)
    ox, oy, heading = _beam_ends(particles, rig, rays)
    z = np.asarray(ranges_m, np.float64)[None, :, None]
    ex = ox[:, :, None] + z * np.cos(heading)
    ey = oy[:, :, None] + z * np.sin(heading)
    r, c = grid.spec.world_to_cell(ex, ey)
    inside = grid.spec.contains(r, c)
    vals = np.full(ex.shape, np.float32(math.log(rand)), np.float32)
    vals[inside] = table[r[inside], c[inside]]
    best = vals.max(axis=2).astype(np.float64)
    silent = np.asarray(no_echo, bool) | (np.asarray(ranges_m) >= rig.max_range_m)
    best[:, silent] = 0.0
    return best.sum(axis=1)


def beam_probability(
    z_m: np.ndarray, no_echo: np.ndarray, z_star_m: np.ndarray, model: BeamModel, max_range_m: float
) -> np.ndarray:
    """The beam model's density (echo) or no-echo mass (table 6.1, with the conventions of
    :class:`mapbench.localise.BeamModel`)."""
    z = np.clip(np.asarray(z_m, np.float64), 0.0, max_range_m)
    zs = np.asarray(z_star_m, np.float64)
    silent = np.asarray(no_echo, bool)
    none = zs >= max_range_m
    sigma = model.sigma_hit_m
    cdf = np.vectorize(lambda x: 0.5 * math.erfc(-x / math.sqrt(2)))
    mass = cdf((max_range_m - zs) / sigma) - cdf(-zs / sigma)
    z_hit = np.where(zs > 0, model.z_hit, model.z_hit + model.z_short)
    gauss = np.exp(-0.5 * ((z - zs) / sigma) ** 2) / (sigma * math.sqrt(2 * math.pi))
    q = model.z_rand / max_range_m + np.where(none | (mass <= 0), 0.0, z_hit * gauss / mass)
    zc = np.minimum(zs, max_range_m)
    lam = model.lambda_short_per_m
    with np.errstate(divide="ignore", invalid="ignore"):
        short = model.z_short * lam * np.exp(-lam * z) / (1 - np.exp(-lam * zc))
    q = q + np.where((z <= zc) & (zc > 0), short, 0.0)
    return np.where(silent, model.z_max + np.where(none, model.z_hit, 0.0), q)


def beam_log_likelihood(
    grid: OccupancyGrid,
    rig: SensorRig,
    model: BeamModel,
    particles: np.ndarray,
    ranges_m: np.ndarray,
    no_echo: np.ndarray,
) -> np.ndarray:
    """``ln p(z | x, m)`` of one scan at each particle under the beam model, the expected range
    of a beam the nearest hit of its rays, cast with :func:`mapbench.kernels.cast_rays`."""
    rays = _default_rays(rig, model.rays_per_beam)
    ox, oy, heading = _beam_ends(particles, rig, rays)
    n, k = ox.shape
    origins = np.stack([np.repeat(ox.ravel(), rays), np.repeat(oy.ravel(), rays)], axis=1)
    hits = cast_rays(grid, origins, heading.ravel(), max_range_m=rig.max_range_m)
    z_star = np.where(hits.cells[:, 0] >= 0, hits.ranges_m, rig.max_range_m)
    z_star = z_star.reshape(n, k, rays).min(axis=2)
    z = np.broadcast_to(np.asarray(ranges_m, np.float64)[None, :], (n, k))
    silent = np.asarray(no_echo, bool) | (np.asarray(ranges_m) >= rig.max_range_m)
    p = beam_probability(
        z.ravel(), np.broadcast_to(silent, (n, k)).ravel(), z_star.ravel(), model, rig.max_range_m
    )
    return np.log(p).reshape(n, k).sum(axis=1)


def low_variance_indices(weights: np.ndarray, n: int, u0: float) -> np.ndarray:
    """The low-variance sampler (table 4.4): pointers ``(u0 + m) / n`` into the cumulative
    normalised weights."""
    w = np.asarray(weights, np.float64)
    cdf = np.cumsum(w / w.sum())
    u = (u0 + np.arange(n)) / n
    return np.minimum(np.searchsorted(cdf, u, side="left"), len(w) - 1)


def kld_bound(k: int, epsilon: float, z_quantile: float) -> float:
    """Fox 2003, equation 12."""
    if k <= 1:
        return 0.0
    a = 2.0 / (9.0 * (k - 1))
    return (k - 1) / (2 * epsilon) * (1 - a + math.sqrt(a) * z_quantile) ** 3


def run(
    grid: OccupancyGrid,
    log: SensorLog,
    initial: np.ndarray,
    *,
    noise: tuple[float, float, float, float],
    model: LikelihoodField | None = None,
    seed: int = 0,
    min_translation_m: float = 0.005,
    resample_threshold: float = 0.5,
) -> np.ndarray:
    """MCL with a fixed particle count and the likelihood field, every step of the log: the
    reference of the Rust filter's loop for speed (``benchmarks/localise.py``). Returns the
    weighted-mean pose estimate ``(T, 3)`` after each step."""
    m = model or LikelihoodField()
    rng = np.random.default_rng(seed)
    p = np.asarray(initial, np.float64).copy()
    log_w = np.zeros(len(p))
    table = field_table(grid, log.rig, m)
    out = np.empty((log.steps, 3))
    odom = np.asarray(log.odom_poses)
    for t in range(log.steps):
        if t > 0:
            z = rng.standard_normal((len(p), 3))
            p = motion(p, tuple(odom[t - 1]), tuple(odom[t]), noise, min_translation_m, z)
        log_w += field_log_likelihood(grid, log.rig, m, p, log.ranges_m[t], log.no_echo[t], table)
        w = np.exp(log_w - log_w.max())
        w /= w.sum()
        out[t] = (
            w @ p[:, 0],
            w @ p[:, 1],
            math.atan2(float(w @ np.sin(p[:, 2])), float(w @ np.cos(p[:, 2]))),
        )
        if 1.0 / float(w @ w) < resample_threshold * len(p):
            p = p[low_variance_indices(w, len(p), float(rng.random()))]
            log_w = np.zeros(len(p))
        else:
            log_w = np.log(w)
    return out
