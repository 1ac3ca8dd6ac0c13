"""Monte Carlo localisation on an occupancy grid map, over a sensor log.

The filter (Probabilistic Robotics, table 8.2) moves every particle by the odometry motion
model, weighs it by a measurement model of the rig's range readings on the map, and resamples by
the low-variance sampler, with KLD-sampling choosing the particle count. It runs in Rust
(:mod:`mapbench._core`, ``mcl_run``); this module checks the inputs, places the initial
particles and turns the output into a :class:`Localisation`.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from statistics import NormalDist
from typing import Any

import numpy as np

from mapbench import _core
from mapbench.errors import InvalidInputError, MapbenchError
from mapbench.grid import OccupancyGrid
from mapbench.kernels import distance_transform, traversable
from mapbench.logs.sensorlog import SensorLog, SensorRig
from mapbench.sim.robot import OdometryNoise

__all__ = [
    "MODES",
    "BeamModel",
    "LikelihoodField",
    "Localisation",
    "MclSettings",
    "Snapshot",
    "beam_probability",
    "initial_particles",
    "localise",
    "log_likelihood",
    "log_odometry_noise",
    "sample_motion",
]

#: The two ways to start: from a known, noisy start pose, or from nothing.
MODES = ("tracking", "global")


def _check_weight(name: str, v: float) -> None:
    if not (isinstance(v, (int, float)) and math.isfinite(v) and 0 <= v <= 1):
        raise InvalidInputError(f"{name} must lie in [0, 1], got {v!r}")


def _check_positive(name: str, v: float) -> None:
    if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
        raise InvalidInputError(f"{name} must be finite and > 0, got {v!r}")


def _check_rays(v: int | None) -> None:
    if v is not None and not (isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= 64):
        raise InvalidInputError(f"rays_per_beam must be an integer in 1..64, got {v!r}")


def _default_rays(rig: SensorRig, rays: int | None) -> int:
    # A sonar reading is the nearest surface in a 30-degree cone, not on its axis: sample the
    # cone every 7.5 degrees. A laser beam is a ray.
    if rays is not None:
        return rays
    return 5 if rig.kind == "sonar" and rig.beam_width_rad > 0 else 1


@dataclass(frozen=True)
class LikelihoodField:
    """The likelihood-field measurement model (Thrun, Burgard and Fox, "Probabilistic
    Robotics", MIT Press 2005, section 6.4, table 6.3): a reading's end point is scored by its
    distance ``d`` to the nearest occupied cell of the map, ``z_hit N(d; 0, sigma_hit_m²) +
    z_rand / max_range``; no-echo readings carry no information and are skipped (line 4 of the
    table). The distance field is the map's exact EDT (:func:`mapbench.kernels.distance_transform`
    of its occupied cells, ``p > 0.5``), and the per-cell log likelihoods are precomputed, as
    the book suggests.

    A sonar's reading is the nearest surface in its cone, so a sonar beam is sampled by
    ``rays_per_beam`` rays across its width (default 5 for a sonar, 1 for a laser) and the
    reading is scored at the best-explained of their end points.

    Attributes
    ----------
    z_hit, z_rand : float
        Mixture weights in [0, 1], ``z_hit + z_rand <= 1``, ``z_rand > 0`` (default 0.8, 0.2:
        sonar readings are often specular, so a fifth of them are taken as random).
    sigma_hit_m : float
        Spread of a correct reading's end point about the surface [m] (default 0.15: range
        noise, the map's cells and the cone's sampling together).
    rays_per_beam : int, optional
    """

    z_hit: float = 0.8
    z_rand: float = 0.2
    sigma_hit_m: float = 0.15
    rays_per_beam: int | None = None

    kind = "likelihood_field"

    def __post_init__(self) -> None:
        _check_weight("z_hit", self.z_hit)
        _check_weight("z_rand", self.z_rand)
        if self.z_rand <= 0 or self.z_hit + self.z_rand > 1 + 1e-9:
            raise InvalidInputError("likelihood field: need z_rand > 0 and z_hit + z_rand <= 1")
        _check_positive("sigma_hit_m", self.sigma_hit_m)
        _check_rays(self.rays_per_beam)

    def settings(self, rig: SensorRig) -> dict[str, float]:
        """The kernel's parameters by name."""
        return {
            "z_hit": float(self.z_hit),
            "z_rand": float(self.z_rand),
            "sigma_hit_m": float(self.sigma_hit_m),
            **_sensor_settings(rig, _default_rays(rig, self.rays_per_beam)),
        }


@dataclass(frozen=True)
class BeamModel:
    """The beam measurement model (Thrun, Burgard and Fox, "Probabilistic Robotics", MIT Press
    2005, section 6.3, tables 6.1-6.2): a mixture of a correct reading ``N(z; z*, sigma_hit²)``
    renormalised on ``[0, max_range]``, an unexpected short one (exponential, rate
    ``lambda_short_per_m``, on ``[0, z*]``), a no-echo reading (mass ``z_max`` at max range) and
    a random one (uniform), where ``z*`` is the range the map predicts, found by exact ray
    casting (the same ray caster as the simulator's, :func:`mapbench.kernels.cast_rays`). A beam
    expected to return nothing within range puts its hit weight on the no-echo reading too (see
    ``beam_probability`` in ``crates/mapbench-core/src/localise.rs``); density plus mass
    integrate to 1 for every ``z*``.

    A sonar beam is sampled by ``rays_per_beam`` rays across its width (default 5 for a sonar,
    1 for a laser); its ``z*`` is the nearest of their hits.

    Attributes
    ----------
    z_hit, z_short, z_max, z_rand : float
        Mixture weights in [0, 1] summing to 1, ``z_rand > 0`` (default 0.6, 0.1, 0.1, 0.2).
    sigma_hit_m : float
        Default 0.15 m.
    lambda_short_per_m : float
        Default 0.5 per m.
    rays_per_beam : int, optional
    """

    z_hit: float = 0.6
    z_short: float = 0.1
    z_max: float = 0.1
    z_rand: float = 0.2
    sigma_hit_m: float = 0.15
    lambda_short_per_m: float = 0.5
    rays_per_beam: int | None = None

    kind = "beam"

    def __post_init__(self) -> None:
        for name in ("z_hit", "z_short", "z_max", "z_rand"):
            _check_weight(name, getattr(self, name))
        total = self.z_hit + self.z_short + self.z_max + self.z_rand
        if self.z_rand <= 0 or abs(total - 1) > 1e-6:
            raise InvalidInputError(
                f"beam model: the weights must sum to 1 with z_rand > 0, got sum {total:g}"
            )
        _check_positive("sigma_hit_m", self.sigma_hit_m)
        _check_positive("lambda_short_per_m", self.lambda_short_per_m)
        _check_rays(self.rays_per_beam)

    def settings(self, rig: SensorRig) -> dict[str, float]:
        """The kernel's parameters by name."""
        return {
            "z_hit": float(self.z_hit),
            "z_short": float(self.z_short),
            "z_max": float(self.z_max),
            "z_rand": float(self.z_rand),
            "sigma_hit_m": float(self.sigma_hit_m),
            "lambda_short_per_m": float(self.lambda_short_per_m),
            **_sensor_settings(rig, _default_rays(rig, self.rays_per_beam)),
        }


def _sensor_settings(rig: SensorRig, rays: int) -> dict[str, float]:
    return {
        "beam_width_rad": float(rig.beam_width_rad),
        "rays_per_beam": float(rays),
        "max_range_m": float(rig.max_range_m),
    }


@dataclass(frozen=True)
class MclSettings:
    """Settings of a Monte Carlo localisation run.

    Attributes
    ----------
    mode : {"tracking", "global"}
        Tracking starts from the log's first true pose (or the given start) with Gaussian noise
        ``init_sigma_xy_m``, ``init_sigma_theta_rad``; global spreads the particles uniformly
        over the map's traversable space (free cells at least the robot's radius from any other
        cell) with uniform headings.
    particles : int, optional
        The initial count, and the most KLD-sampling may draw (default 2000 for tracking,
        50000 for global: a uniform cloud over an office needs tens of thousands before one
        particle lies near enough to the true pose for the first scans to pick it; KLD-sampling
        then shrinks the set within seconds).
    min_particles : int
        The fewest KLD-sampling may draw (default 300; ``particles`` when that is fewer).
    kld : bool
        Adapt the count by KLD-sampling (D. Fox, "Adapting the Sample Size in Particle Filters
        Through KLD-Sampling", IJRR 22(12) 2003) with error bound ``kld_epsilon``, confidence
        ``1 - kld_delta`` and histogram bins ``kld_bin_xy_m`` x ``kld_bin_theta_rad``
        (defaults 0.05, 0.01, 0.5 m, 10 degrees); off keeps ``particles`` throughout.
    resample_threshold : float
        Resample when the effective sample size ``1 / sum w²`` falls below this share of the
        count (default 0.5; J. S. Liu and R. Chen, "Sequential Monte Carlo methods for dynamic
        systems", JASA 93 (1998)); 1 resamples after every update.
    update_min_m, update_min_rad : float
        The measurement update waits until the odometry has moved or turned this much since the
        last one (defaults 0.2 m and pi/6, ROS amcl's ``update_min_d`` and ``update_min_a``;
        0 and 0 update at every step of the log). Successive sonar scans from nearly the same
        pose are far from independent, and weighing every one of them as if they were makes
        the filter overconfident: on office tours at 0.05 m, updating at every 10 Hz step
        lost track on one fresh run of two (ATE 0.74 m, 81 % of the time within tolerance),
        and gating as amcl does kept both (0.078 m and 0.056 m, 99.7 % and 100 %).
    min_translation_m : float
        Steps shorter than this are turns on the spot (default 0.005 m, see the motion model).
    odometry_noise : OdometryNoise, optional
        The motion model's a1..a4 (Probabilistic Robotics table 5.6); default the log's own,
        as the simulator records it, else the simulator's defaults.
    noise_scale : float
        Multiplies a1..a4 (default 2: a filter is safer with more motion noise than the truth).
    init_sigma_xy_m, init_sigma_theta_rad : float
        Tracking's initial spread (default 0.1 m, 5 degrees).
    cluster_xy_m, cluster_theta_rad : float
        Bins of the pose estimate's cluster (default 0.5 m, 20 degrees): the estimate is the
        weighted mean of the heaviest bin and its neighbours.
    """

    mode: str = "tracking"
    particles: int = None  # type: ignore[assignment]
    min_particles: int = 300
    kld: bool = True
    kld_epsilon: float = 0.05
    kld_delta: float = 0.01
    kld_bin_xy_m: float = 0.5
    kld_bin_theta_rad: float = math.radians(10.0)
    resample_threshold: float = 0.5
    update_min_m: float = 0.2
    update_min_rad: float = math.pi / 6
    min_translation_m: float = 0.005
    odometry_noise: OdometryNoise | None = None
    noise_scale: float = 2.0
    init_sigma_xy_m: float = 0.1
    init_sigma_theta_rad: float = math.radians(5.0)
    cluster_xy_m: float = 0.5
    cluster_theta_rad: float = math.radians(20.0)

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise InvalidInputError(f"mode must be one of {', '.join(MODES)}, got {self.mode!r}")
        if self.particles is None:
            object.__setattr__(self, "particles", 2000 if self.mode == "tracking" else 50_000)
        for name in ("particles", "min_particles"):
            v = getattr(self, name)
            if not (isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= 10_000_000):
                raise InvalidInputError(f"{name} must be an integer in 1..1e7, got {v!r}")
        for name in ("kld_epsilon", "kld_bin_xy_m", "kld_bin_theta_rad", "noise_scale",
                     "init_sigma_xy_m", "init_sigma_theta_rad", "cluster_xy_m",
                     "cluster_theta_rad"):  # fmt: skip
            _check_positive(name, getattr(self, name))
        if not (0 < self.kld_delta < 1):
            raise InvalidInputError(f"kld_delta must lie in (0, 1), got {self.kld_delta!r}")
        _check_weight("resample_threshold", self.resample_threshold)
        for name in ("update_min_m", "update_min_rad", "min_translation_m"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise InvalidInputError(f"{name} must be finite and >= 0, got {v!r}")

    def to_dict(self) -> dict[str, Any]:
        """Plain values (for JSON)."""
        d = asdict(self)
        noise = self.odometry_noise
        d["odometry_noise"] = None if noise is None else noise.as_tuple()
        return d


@dataclass(frozen=True)
class Snapshot:
    """The particles at one step (after its measurement update, before resampling)."""

    step: int
    time_s: float
    particles: np.ndarray
    weights: np.ndarray


@dataclass(frozen=True, eq=False)
class Localisation:
    """What a localisation run produced.

    Attributes
    ----------
    times_s : (T,) ndarray
    estimates : (T, 3) ndarray
        The pose estimate ``(x_m, y_m, theta_rad)`` after each step, in the map's world frame.
    true_poses : (T, 3) ndarray or None
        The log's true poses, for the metrics.
    counts : (T,) ndarray of int64
        Particles after each step.
    updated : (T,) ndarray of bool
        Steps with a measurement update.
    neff : (T,) ndarray
        Effective sample size after each step.
    snapshots : tuple of Snapshot
    mode : str
    seed : int
    settings : dict
        The resolved settings (filter, model), for the record.
    """

    times_s: np.ndarray
    estimates: np.ndarray
    true_poses: np.ndarray | None
    counts: np.ndarray
    updated: np.ndarray
    neff: np.ndarray
    snapshots: tuple[Snapshot, ...]
    mode: str
    seed: int
    settings: dict[str, Any] = field(default_factory=dict)


def log_odometry_noise(log: SensorLog) -> OdometryNoise:
    """The odometry noise the simulator recorded in the log's meta (``"a1,a2,a3,a4"``), else
    the simulator's defaults."""
    text = log.meta.get("odometry_noise")
    return OdometryNoise.parse(text) if isinstance(text, str) else OdometryNoise()


def initial_particles(
    grid: OccupancyGrid,
    settings: MclSettings,
    rng: np.random.Generator,
    *,
    start_pose: tuple[float, float, float] | None,
    robot_radius_m: float,
) -> np.ndarray:
    """The initial particle set ``(N, 3)``: Gaussian about ``start_pose`` (tracking) or uniform
    over the map's traversable cells, uniform within each cell, with uniform headings
    (global)."""
    n = settings.particles
    if settings.mode == "tracking":
        if start_pose is None:
            raise InvalidInputError("tracking mode needs a start pose (or a log with true poses)")
        sx = np.array(start_pose, np.float64)
        sd = np.array([settings.init_sigma_xy_m] * 2 + [settings.init_sigma_theta_rad])
        p = sx[None, :] + rng.standard_normal((n, 3)) * sd[None, :]
        p[:, 2] = (p[:, 2] + np.pi) % (2 * np.pi) - np.pi
        return p
    cells = np.argwhere(traversable(grid, robot_radius_m=robot_radius_m))
    if not len(cells):
        cells = np.argwhere(grid.free)
    if not len(cells):
        raise MapbenchError("global localisation needs free cells in the map; it has none")
    pick = cells[rng.integers(0, len(cells), size=n)]
    u = pick[:, 1] + rng.random(n)
    v = pick[:, 0] + rng.random(n)
    spec = grid.spec
    res, c, s = spec.resolution_m, math.cos(spec.origin_yaw_rad), math.sin(spec.origin_yaw_rad)
    x = spec.origin_x_m + res * (c * u - s * v)
    y = spec.origin_y_m + res * (s * u + c * v)
    theta = rng.uniform(-np.pi, np.pi, size=n)
    return np.stack([x, y, theta], axis=1)


def localise(
    grid: OccupancyGrid,
    log: SensorLog,
    *,
    settings: MclSettings | None = None,
    model: LikelihoodField | BeamModel | None = None,
    seed: int = 0,
    start_pose: tuple[float, float, float] | None = None,
    snapshot_steps: tuple[int, ...] = (),
    threads: int = 0,
) -> Localisation:
    """Localises the robot of ``log`` on ``grid`` with Monte Carlo localisation.

    Parameters
    ----------
    grid : OccupancyGrid
        The map, in the frame of the poses to estimate (a map built with true poses is in the
        world frame; the simulator's odometry frame starts at the first true pose).
    log : SensorLog
        Odometry and range readings; true poses, when present, start tracking mode and feed the
        metrics (:func:`mapbench.localise.trajectory_errors`).
    settings : MclSettings, optional
    model : LikelihoodField or BeamModel, optional
        Default the likelihood field.
    seed : int
        Seeds the initial particles and every draw of the filter: the same inputs and seed give
        bit-identical estimates, whatever ``threads``.
    start_pose : (x_m, y_m, theta_rad), optional
        Tracking's start (default the log's first true pose).
    snapshot_steps : tuple of int
        Steps whose particles to keep (for figures).
    threads : int
        Threads of the kernel (0: all cores).

    Returns
    -------
    Localisation

    References
    ----------
    .. [1] S. Thrun, W. Burgard and D. Fox, "Probabilistic Robotics", MIT Press 2005, table 8.2
       (MCL), table 5.6 (odometry motion model), sections 6.3-6.4 (measurement models),
       table 4.4 (low-variance sampler).
    .. [2] D. Fox, "Adapting the Sample Size in Particle Filters Through KLD-Sampling", IJRR
       22(12) 2003 985-1003.
    """
    if not isinstance(grid, OccupancyGrid):
        raise InvalidInputError(f"grid must be an OccupancyGrid, got {type(grid).__name__}")
    if not isinstance(log, SensorLog):
        raise InvalidInputError(f"log must be a SensorLog, got {type(log).__name__}")
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**63:
        raise InvalidInputError(f"seed must be an integer in [0, 2**63), got {seed!r}")
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 0:
        raise InvalidInputError(f"threads must be an integer >= 0, got {threads!r}")
    if log.steps == 0:
        raise InvalidInputError("the log has no steps")
    s = settings or MclSettings()
    m = model or LikelihoodField()
    steps = sorted({int(t) for t in snapshot_steps})
    if steps and not (steps[0] >= 0 and steps[-1] < log.steps):
        raise InvalidInputError(f"snapshot steps must lie in 0..{log.steps - 1}")
    if start_pose is None and log.true_poses is not None:
        first = log.true_poses[0]
        start_pose = None if np.isnan(first).any() else tuple(float(v) for v in first)
    # The initial particles and the kernel's streams come from one seed, through separate
    # children, so neither depends on how many draws the other takes.
    init_seed, run_seed = np.random.SeedSequence(seed).generate_state(2, np.uint64)
    initial = initial_particles(
        grid,
        s,
        np.random.default_rng(int(init_seed)),
        start_pose=start_pose,
        robot_radius_m=log.rig.robot_radius_m,
    )
    noise = s.odometry_noise or log_odometry_noise(log)
    a = [v * s.noise_scale for v in noise.as_tuple()]
    kernel = {
        **m.settings(log.rig),
        "a1": a[0],
        "a2": a[1],
        "a3": a[2],
        "a4": a[3],
        "kld": float(s.kld),
        "kld_epsilon": s.kld_epsilon,
        "kld_z_quantile": NormalDist().inv_cdf(1 - s.kld_delta),
        "kld_bin_xy_m": s.kld_bin_xy_m,
        "kld_bin_theta_rad": s.kld_bin_theta_rad,
        "min_particles": float(min(s.min_particles, s.particles)),
        "max_particles": float(s.particles),
        "min_translation_m": s.min_translation_m,
        "resample_threshold": s.resample_threshold,
        "update_min_m": s.update_min_m,
        "update_min_rad": s.update_min_rad,
        "cluster_xy_m": s.cluster_xy_m,
        "cluster_theta_rad": s.cluster_theta_rad,
    }
    spec, occ, dist = _kernel_map(grid)
    est, counts, updated, neff, snaps = _core.mcl_run(
        spec,
        occ,
        dist,
        m.kind,
        kernel,
        np.ascontiguousarray(log.rig.poses()),
        np.ascontiguousarray(log.odom_poses, np.float64),
        np.ascontiguousarray(log.ranges_m, np.float64),
        np.ascontiguousarray(log.no_echo, np.bool_),
        np.ascontiguousarray(initial),
        steps,
        int(run_seed),
        threads,
    )
    times = np.asarray(log.times_s)
    return Localisation(
        times_s=times,
        estimates=est,
        true_poses=None if log.true_poses is None else np.asarray(log.true_poses),
        counts=counts,
        updated=updated,
        neff=neff,
        snapshots=tuple(Snapshot(t, float(times[t]), p, w) for t, p, w in snaps),
        mode=s.mode,
        seed=seed,
        settings={"filter": s.to_dict(), "model": {"kind": m.kind, **asdict(m)}},
    )


def _kernel_map(
    grid: OccupancyGrid,
) -> tuple[tuple[float, float, float, float, int, int], np.ndarray, np.ndarray]:
    occ = np.ascontiguousarray(grid.occupied, np.uint8)
    dist = np.ascontiguousarray(
        distance_transform(grid.occupied, resolution_m=grid.resolution_m), np.float64
    )
    return grid.spec._tuple(), occ, dist


def _poses(a: Any, name: str) -> np.ndarray:
    p = np.ascontiguousarray(a, np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or not np.isfinite(p).all():
        raise InvalidInputError(f"{name} must be a finite (N, 3) array of (x_m, y_m, theta_rad)")
    return p


def log_likelihood(
    grid: OccupancyGrid,
    rig: SensorRig,
    particles: Any,
    ranges_m: Any,
    no_echo: Any,
    *,
    model: LikelihoodField | BeamModel | None = None,
) -> np.ndarray:
    """``ln p(z | x, m)`` of one scan (one reading per transducer of ``rig``) at each particle
    pose ``(N, 3)``, under the likelihood field or the beam model (see their classes).

    Returns
    -------
    (N,) ndarray of float64
    """
    m = model or LikelihoodField()
    p = _poses(particles, "particles")
    r = np.ascontiguousarray(ranges_m, np.float64).ravel()
    f = np.ascontiguousarray(no_echo, np.bool_).ravel()
    if len(r) != rig.n or len(f) != rig.n or not np.isfinite(r).all() or (r < 0).any():
        raise InvalidInputError(f"one finite range >= 0 and one flag per transducer ({rig.n})")
    spec, occ, dist = _kernel_map(grid)
    return _core.mcl_log_likelihood(
        spec, occ, dist, m.kind, m.settings(rig), np.ascontiguousarray(rig.poses()), p, r, f
    )


def beam_probability(
    z_m: Any, z_star_m: Any, *, no_echo: Any, model: BeamModel, max_range_m: float
) -> np.ndarray:
    """The beam model's density of echo readings ``z_m`` [1/m] and probability of no-echo ones
    given the expected ranges ``z_star_m`` (see :class:`BeamModel`), elementwise."""
    z = np.ascontiguousarray(z_m, np.float64).ravel()
    zs = np.ascontiguousarray(z_star_m, np.float64).ravel()
    f = np.ascontiguousarray(np.broadcast_to(no_echo, z.shape), np.bool_)
    if z.shape != zs.shape or not (np.isfinite(z).all() and np.isfinite(zs).all()):
        raise InvalidInputError("z_m and z_star_m must be finite and of one length")
    if (zs < 0).any():
        raise InvalidInputError("z_star_m must be >= 0")
    _check_positive("max_range_m", max_range_m)
    settings = {k: v for k, v in asdict(model).items() if k != "rays_per_beam"}
    return _core.mcl_beam_probability(z, f, zs, {**settings, "max_range_m": float(max_range_m)})


def sample_motion(
    particles: Any,
    prev: tuple[float, float, float],
    cur: tuple[float, float, float],
    noise: OdometryNoise,
    *,
    seed: int = 0,
    step: int = 0,
    normals: Any = None,
    min_translation_m: float = 0.005,
) -> np.ndarray:
    """Particles ``(N, 3)`` moved by ``sample_motion_model_odometry`` (Probabilistic Robotics,
    table 5.6) for the odometry step ``prev -> cur``: the step's rotation, translation and
    rotation, each corrupted by zero-mean normal noise of the table's variance, drawn from the
    filter's streams of ``(seed, step, particle)`` or taken from ``normals`` ``(N, 3)``
    (standard normal draws, scaled here)."""
    p = _poses(particles, "particles")
    z = None if normals is None else _poses(normals, "normals")
    a, b = tuple(float(v) for v in prev), tuple(float(v) for v in cur)
    if len(a) != 3 or len(b) != 3:
        raise InvalidInputError("prev and cur are (x_m, y_m, theta_rad)")
    return _core.mcl_motion(
        p, a, b, noise.as_tuple(), float(min_translation_m), z, int(seed), int(step)
    )
