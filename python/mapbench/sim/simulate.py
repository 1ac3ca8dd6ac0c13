"""Simulating a robot run in a known world: world -> ideal map -> trajectory -> SensorLog."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Any

import numpy as np

from mapbench import _core
from mapbench.errors import InvalidInputError, MapbenchError
from mapbench.grid import OccupancyGrid
from mapbench.kernels import traversable
from mapbench.logs.sensorlog import PIONEER_3DX, ReadingKind, SensorLog, SensorRig
from mapbench.sim.robot import OdometryNoise, drive, sample_odometry
from mapbench.sim.tour import path_between, voronoi_tour
from mapbench.worlds.materials import SURFACES as _SURFACES

if TYPE_CHECKING:
    from mapbench.worlds.geometry import MaterialMap

__all__ = ["SURFACES", "SonarModel", "simulate", "transducer_poses"]

#: Named surfaces (defined with the worlds' materials, :mod:`mapbench.worlds.materials`).
SURFACES = _SURFACES


@dataclass(frozen=True)
class SonarModel:
    """Parameters of the simulated sonar (DESIGN section 6).

    Attributes
    ----------
    ray_step_rad : float
        Angle between the rays traced across each cone (default 1 degree).
    critical_angle_rad : float
        An echo returns when the angle of incidence against the wall normal is at most this
        (default 22.5 degrees); beyond it the ray is reflected by the mirror law.
    max_bounces : int
        Mirror reflections traced per ray (default 2).
    noise_base_m, noise_per_m : float
        Range noise: zero-mean Gaussian with standard deviation ``base + per_m * r`` [m]
        (default 0.01 + 0.015 r, the Polaroid sensor's figures quoted by Konolige 1997).
    crosstalk_probability : float
        Chance that a reading is replaced by the echo of a neighbouring transducer's ping
        (default 0: off).
    normal_radius_cells : int
        Half width of the window used to estimate a wall's normal from the grid (default 3).
    surface : str or float
        The surfaces' roughness: a name of :data:`SURFACES` or the probability ``p0`` in
        [0, 1] of a diffuse echo at normal incidence (default ``"mirror"``, no diffuse echo).
        A first hit beyond the critical angle, at incidence ``phi``, echoes diffusely (a
        reading of kind direct, at the hit's range) with probability ``p0 ** (1 / cos(phi)**2)``,
        drawn per ray of the cone; otherwise the mirror law goes on. The law comes from
        Lambert's law of rough-surface backscatter (intensity falling as ``cos(phi)**2``) and
        Rayleigh-distributed echo amplitudes against a fixed detection threshold (see
        ``crates/mapbench-core/src/sonar.rs`` for the derivation and sources). It is the
        default material: a vector world's walls and obstacles can have their own
        (:meth:`mapbench.worlds.World.with_materials`), a map file's walls all have this one.
    """

    ray_step_rad: float = math.radians(1.0)
    critical_angle_rad: float = math.radians(22.5)
    max_bounces: int = 2
    noise_base_m: float = 0.01
    noise_per_m: float = 0.015
    crosstalk_probability: float = 0.0
    normal_radius_cells: int = 3
    surface: str | float = "mirror"

    @property
    def diffuse_probability(self) -> float:
        """``p0``: the probability of a diffuse echo at normal incidence."""
        return SURFACES[self.surface] if isinstance(self.surface, str) else float(self.surface)

    def __post_init__(self) -> None:
        if not (0 < self.ray_step_rad <= math.pi):
            raise InvalidInputError(f"ray_step_rad must lie in (0, pi], got {self.ray_step_rad}")
        if not (0 <= self.critical_angle_rad <= math.pi / 2):
            raise InvalidInputError("critical_angle_rad must lie in [0, pi/2]")
        if not (isinstance(self.max_bounces, int) and 0 <= self.max_bounces <= 16):
            raise InvalidInputError(
                f"max_bounces must be an integer in 0..16, got {self.max_bounces}"
            )
        if not (self.noise_base_m >= 0 and self.noise_per_m >= 0):
            raise InvalidInputError("range noise parameters must be >= 0")
        if not (0 <= self.crosstalk_probability <= 1):
            raise InvalidInputError("crosstalk_probability must lie in [0, 1]")
        if not (isinstance(self.normal_radius_cells, int) and self.normal_radius_cells >= 1):
            raise InvalidInputError("normal_radius_cells must be an integer >= 1")
        if isinstance(self.surface, str):
            if self.surface not in SURFACES:
                raise InvalidInputError(
                    f"surface must be one of {', '.join(SURFACES)} or a number in [0, 1], "
                    f"got {self.surface[:40]!r}"
                )
        elif isinstance(self.surface, bool) or not isinstance(self.surface, (int, float)):
            raise InvalidInputError("surface must be a name or a number in [0, 1]")
        elif not (0.0 <= self.surface <= 1.0):
            raise InvalidInputError(f"surface must lie in [0, 1], got {self.surface}")

    def to_dict(self) -> dict[str, Any]:
        """The settings as plain values (angles in radians), as a simulated log's
        ``meta["sonar"]`` records them; ``SonarModel(**model.to_dict()) == model``."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


def transducer_poses(poses: np.ndarray, rig: SensorRig) -> np.ndarray:
    """World poses ``(T, n, 3)`` of every transducer at every robot pose ``(T, 3)``
    (``world_from_sensor = world_from_robot * robot_from_sensor``)."""
    p = np.asarray(poses, np.float64)
    t = rig.poses()
    c, s = np.cos(p[:, 2])[:, None], np.sin(p[:, 2])[:, None]
    x = p[:, 0:1] + c * t[None, :, 0] - s * t[None, :, 1]
    y = p[:, 1:2] + s * t[None, :, 0] + c * t[None, :, 1]
    th = p[:, 2:3] + t[None, :, 2]
    return np.stack([x, y, th], axis=2)


@dataclass
class _Run:
    ideal: OccupancyGrid
    traversable: np.ndarray
    start: tuple[float, float, float]
    meta: dict[str, Any] = field(default_factory=dict)
    materials: MaterialMap | None = None


def _prepare(world: Any, resolution_m: float | None, rig: SensorRig) -> _Run:
    from mapbench.worlds import load

    if isinstance(world, OccupancyGrid):
        raise InvalidInputError("simulate takes a world (name, World, MapWorld or map file)")
    w = load(world) if isinstance(world, str) else world
    ideal = w.rasterise() if resolution_m is None else w.rasterise(resolution_m)
    materials = w.material_map() if resolution_m is None else w.material_map(resolution_m)
    meta: dict[str, Any] = {"world": w.name}
    given = _world_materials(w)
    if given:
        meta["materials"] = given
    return _Run(
        ideal,
        traversable(ideal, robot_radius_m=rig.robot_radius_m),
        tuple(float(v) for v in w.start),
        meta,
        materials,
    )


def _world_materials(world: Any) -> dict[str, Any]:
    """The sonar materials a vector world gives its walls and surfaces, as
    :meth:`~mapbench.worlds.World.with_materials` takes them (``{"walls": m, "obstacle 0":
    m, ...}``, only those that are set); empty for a world without any, and for a map file's
    world (its walls have the sonar's surface)."""
    out: dict[str, Any] = {}
    wall = getattr(world, "wall_material", None)
    if wall is not None:
        out["walls"] = wall
    for s in getattr(world, "surfaces", ()):
        if s.material is not None:
            out[s.name] = s.material
    return out


def turn_clearance(rig: SensorRig) -> float:
    """How much more clearance than at a dead end the tour keeps when it turns there [m]:
    enough that every sensor is at least its minimum range from every wall,
    ``max(0, min_range_m + farthest sensor from the centre - robot_radius_m)`` (0.096 m for the
    Pioneer 3-DX: its sonars sit up to 0.256 m from the centre, its radius is 0.26 m and its
    sonars cannot hear a wall nearer than 0.1 m). A sonar nearer a wall than that reports no
    echo (the receiver is still blanked when the echo comes back), which every map builder
    takes as free space to the maximum range: through the wall. At the acute points of the star
    a robot driven onto the dead ends, where its clearance is its radius, cleared wedges of the
    outside that way with a perfect sensor."""
    far = float(np.hypot(rig.poses()[:, 0], rig.poses()[:, 1]).max(initial=0.0))
    return max(0.0, rig.min_range_m + far - rig.robot_radius_m)


def _cells_to_world(ideal: OccupancyGrid, cells: np.ndarray) -> np.ndarray:
    x, y = ideal.spec.cell_to_world(cells[:, 0], cells[:, 1])
    return np.stack([x, y], axis=1)


def simulate(
    world: Any,
    *,
    rig: SensorRig = PIONEER_3DX,
    seed: int = 0,
    resolution_m: float | None = None,
    duration_s: float | None = None,
    waypoints: np.ndarray | None = None,
    speed_mps: float = 0.3,
    turn_rate_radps: float = 0.6,
    rate_hz: float = 10.0,
    odometry_noise: OdometryNoise | None = None,
    sonar: SonarModel | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> SensorLog:
    """Simulates a robot run in a world and returns its sensor log.

    The robot starts at the world's start pose and drives, by default, a seeded tour along
    every edge of the ideal map's Voronoi graph (or through the given waypoints, by shortest
    collision-free paths), turning on the spot and driving straight at fixed speeds, with its
    sensors read at ``rate_hz``. Every pose keeps the robot's clearance on the ideal grid, which
    is also the grid its sensors are traced on. Readings follow :class:`SonarModel` (a laser rig:
    one exact ray per beam, no specular rule); odometry follows the odometry motion model.

    Parameters
    ----------
    world : str or World or MapWorld
        A built-in world name, a map file, or a world object.
    rig : SensorRig
        Default the Pioneer 3-DX's 16 sonars.
    seed : int
        Seeds the tour, the range noise, the cross-talk and the odometry noise: the same inputs
        and seed give the same log, bit for bit.
    resolution_m : float, optional
        Simulation grid (default: the world's own, 0.05 m for built-in worlds).
    duration_s : float, optional
        Length of the run; the tour repeats as needed (default: one tour).
    waypoints : (N, 2) array of float, optional
        World positions [m] to drive through instead of the tour.
    speed_mps, turn_rate_radps, rate_hz : float
        Driving speed, turning rate and sensor rate.
    odometry_noise : OdometryNoise, optional
    sonar : SonarModel, optional
    progress : callable(done, total), optional
        Called as steps are simulated.

    Returns
    -------
    SensorLog
        With true poses, odometry poses, readings, reading kinds and true axis ranges.
    """
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InvalidInputError(f"seed must be an integer >= 0, got {seed!r}")
    if duration_s is not None and not (math.isfinite(duration_s) and duration_s > 0):
        raise InvalidInputError(f"duration_s must be finite and > 0, got {duration_s}")
    model = sonar or SonarModel()
    odo = odometry_noise or OdometryNoise()
    run = _prepare(world, resolution_m, rig)
    ideal, trav = run.ideal, run.traversable
    spec = ideal.spec
    sx, sy, sth = run.start
    start_cell = spec.world_to_cell(sx, sy)
    if not spec.contains(*start_cell):
        raise MapbenchError(f"the start pose ({sx:g}, {sy:g}) lies outside the map")
    if not trav[start_cell]:
        raise MapbenchError(
            f"the start pose ({sx:g}, {sy:g}) is inside a wall or closer to one than the robot "
            f"radius {rig.robot_radius_m:g} m"
        )
    rng = np.random.default_rng(seed)
    seeds = rng.integers(0, 2**63, size=4)
    if waypoints is None:
        cells = voronoi_tour(
            ideal,
            trav,
            start_cell,
            seed=int(seeds[0]),
            robot_radius_m=rig.robot_radius_m,
            turn_clearance_m=turn_clearance(rig),
        )
        if duration_s is not None:
            loop = cells[1:]
            t_one = max(len(cells), 1) * spec.resolution_m / speed_mps
            repeats = math.ceil(duration_s / max(t_one, 1e-9))
            cells = np.concatenate([cells, *([loop] * repeats)]) if len(loop) else cells
        path = _cells_to_world(ideal, cells)
        path[0] = (sx, sy)
    else:
        w = np.asarray(waypoints, np.float64)
        if w.ndim != 2 or w.shape[1] != 2 or not np.isfinite(w).all():
            raise InvalidInputError("waypoints must be a finite (N, 2) array of (x_m, y_m)")
        pieces = [np.array([start_cell])]
        prev = start_cell
        for i, (x, y) in enumerate(w):
            c = spec.world_to_cell(x, y)
            if not spec.contains(*c) or not trav[c]:
                raise MapbenchError(f"waypoint {i} ({x:g}, {y:g}) is not reachable by the robot")
            pieces.append(path_between(trav, prev, c)[1:])
            prev = c
        path = _cells_to_world(ideal, np.concatenate(pieces))
        path[0] = (sx, sy)
    times, poses = drive(
        path,
        start_theta_rad=sth,
        speed_mps=speed_mps,
        turn_rate_radps=turn_rate_radps,
        rate_hz=rate_hz,
        duration_s=duration_s,
    )
    ranges, kinds, axis = _read_sensors(
        ideal, rig, model, poses, np.random.default_rng(seeds[1]), progress, int(seeds[3]),
        run.materials,
    )  # fmt: skip
    odom = sample_odometry(poses, odo, np.random.default_rng(seeds[2]))
    meta = {
        **run.meta,
        "seed": seed,
        "resolution_m": spec.resolution_m,
        "speed_mps": speed_mps,
        "rate_hz": rate_hz,
        "odometry_noise": ",".join(f"{v:g}" for v in odo.as_tuple()),
        # The sonar model and (from _prepare) the world's materials: a fresh run of the world
        # (mapbench.localise.fresh_log) is simulated with the same.
        "sonar": model.to_dict(),
        "simulator": "mapbench",
    }
    return SensorLog(
        rig=rig,
        times_s=times,
        odom_poses=odom,
        ranges_m=ranges,
        true_poses=poses,
        no_echo=kinds == ReadingKind.NONE,
        kinds=kinds,
        true_ranges_m=axis,
        meta=meta,
    )


def _read_sensors(
    ideal: OccupancyGrid,
    rig: SensorRig,
    model: SonarModel,
    poses: np.ndarray,
    rng: np.random.Generator,
    progress: Callable[[int, int], None] | None,
    diffuse_seed: int = 0,
    materials: MaterialMap | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    spec = ideal.spec
    res = spec.resolution_m
    occ = np.ascontiguousarray(ideal.occupied, np.uint8)
    # The exact traversal alone is faster than marching on a distance field here (see
    # benchmarks.raycast), and gives the same readings.
    dist = None
    world = transducer_poses(poses, rig)  # (T, n, 3)
    steps, n = world.shape[:2]
    u, v = spec.world_to_local(world[..., 0].ravel(), world[..., 1].ravel())
    heading = (world[..., 2].ravel() - spec.origin_yaw_rad).astype(np.float64)
    local = np.ascontiguousarray(np.stack([u, v, heading], axis=1))
    chunk = max(1, 4096 // n) * n
    p0 = model.diffuse_probability
    # The world's own materials, cell by cell (index 0: the model's surface).
    index = table = None
    if materials is not None and rig.kind == "sonar":
        index = np.ascontiguousarray(materials.index, np.uint8)
        table = np.asarray(materials.p0, np.float64)
    rough = p0 > 0 or (table is not None and bool((table > 0).any()))
    # The diffuse draws have a stream of their own, drawn only for a rough surface: a mirror's
    # readings and noise are those of the model without surfaces, bit for bit.
    salts = (
        np.random.default_rng(diffuse_seed).integers(0, 2**63, size=len(local), dtype=np.uint64)
        if rough and rig.kind == "sonar"
        else None
    )
    rng_cells = np.empty(len(local))
    kinds = np.empty(len(local), np.uint8)
    axis = np.empty(len(local))
    for lo in range(0, len(local), chunk):
        hi = min(lo + chunk, len(local))
        if rig.kind == "sonar":
            r, k, a = _core.sonar_scan(
                occ, dist, local[lo:hi], rig.beam_width_rad, model.ray_step_rad,
                model.critical_angle_rad, model.max_bounces, rig.min_range_m / res,
                rig.max_range_m / res, model.normal_radius_cells, p0,
                None if salts is None else salts[lo:hi], index, table,
            )  # fmt: skip
        else:
            r, cell, _ = _core.cast_rays(occ, dist, local[lo:hi], rig.max_range_m / res)
            a = r
            k = np.where(cell < 0, ReadingKind.NONE, ReadingKind.DIRECT)
        rng_cells[lo:hi], kinds[lo:hi], axis[lo:hi] = r, k, a
        if progress is not None:
            progress(hi // n, steps)
    ranges = rng_cells * res
    echo = kinds != ReadingKind.NONE
    if model.crosstalk_probability > 0 and rig.kind == "sonar":
        grid = ranges.reshape(steps, n)
        kgrid = kinds.reshape(steps, n)
        hit = rng.random((steps, n)) < model.crosstalk_probability
        side = np.where(rng.random((steps, n)) < 0.5, -1, 1)
        idx = (np.arange(n)[None, :] + side) % n
        neighbour = np.take_along_axis(grid, idx, axis=1)
        neighbour_echo = np.take_along_axis(kgrid, idx, axis=1) != ReadingKind.NONE
        swap = hit & neighbour_echo & (neighbour < grid)
        grid[swap] = neighbour[swap]
        kgrid[swap] = ReadingKind.CROSSTALK
        ranges, kinds = grid.ravel(), kgrid.ravel()
        echo = kinds != ReadingKind.NONE
    sigma = model.noise_base_m + model.noise_per_m * ranges
    noisy = ranges + rng.standard_normal(len(ranges)) * sigma
    ranges = np.where(echo, np.clip(noisy, rig.min_range_m, rig.max_range_m), rig.max_range_m)
    return (
        ranges.reshape(steps, n).astype(np.float32),
        kinds.reshape(steps, n),
        (axis * res).reshape(steps, n).astype(np.float32),
    )
