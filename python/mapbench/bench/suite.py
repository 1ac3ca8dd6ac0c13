"""Benchmark suites: a TOML file of worlds x paradigms x seeds x localisation x settings,
checked when it is loaded, and its expansion into runs.

A suite file (the values shown in the ``[sim]``, ``[robot]``, ``[sonar]`` and ``[metrics]``
tables are the defaults, except where a comment says otherwise; leave out any key or table)::

    name = "tiny"                      # default: the file's name
    output = "mapbench-out"            # folder of results.sqlite and report/
    seeds = 2                          # a count (seeds 0..n-1) or a list: [0, 7, 11]
    localisation = ["true", "odometry"]

    [worlds]
    names = ["star", "maps/lab.yaml"]  # built-in names or map files (relative to this file)
    resolution_m = 0.05                # [m] ideal map, simulation and built maps
    [worlds.materials.cluttered]       # optional: sonar materials of a built-in world's walls
    walls = "default"                  # and obstacles ("obstacle 0", ...; see
    "obstacle 5" = "mirror"            # mapbench.worlds.World.with_materials), each a surface
                                       # name or a number as sonar.surface takes; the rest
                                       # have sonar.surface, and so do a map file's walls

    [paradigms]
    names = ["konolige", "konolige+lfp", "mypkg.builders:MyBuilder"]
    [paradigms.params."konolige+lfp"]  # optional, per paradigm
    min_segment_m = 0.5

    [sim]                              # how the robot drives (mapbench.sim.simulate)
    duration_s = 60.0                  # [s] robot time (default: one tour of the world, or
                                       # until the last waypoint); the tour repeats as needed
    odometry_noise = [0.002, 0.001, 0.002, 0.0005]   # a1..a4 of the odometry motion model
    speed_mps = 0.3                    # [m/s] driving speed
    turn_rate_radps = 0.6              # [rad/s] turning on the spot
    rate_hz = 10.0                     # [Hz] sensor readings (and poses) per second
    waypoints = [[1.0, 0.5], [3.0, -2.0]]  # optional: [x_m, y_m] world positions to drive
                                       # through in order from the start pose, by shortest
                                       # collision-free paths, instead of the Voronoi tour

    [robot]                            # default: the Pioneer 3-DX and its 16 sonars
    radius_m = 0.26                    # [m] body radius: the clearance the robot keeps
    beam_width_deg = 30.0              # full opening angle of every sonar's cone
    min_range_m = 0.1                  # [m] readings are clipped to [min, max]
    max_range_m = 5.0                  # [m] a reading with no echo reports this
    transducers = [[0.069, 0.136, 90], [0.114, 0.119, 50]]  # optional: [x_m, y_m, yaw_deg]
                                       # per sonar in the robot frame (x forward, y left,
                                       # yaw counter-clockwise), replacing the Pioneer's ring

    [sonar]                            # the sonar model (mapbench.sim.SonarModel)
    ray_step_deg = 1.0                 # angle between the rays traced across each cone
    critical_angle_deg = 22.5          # an echo returns when the angle of incidence is at
                                       # most this; beyond it the ray is mirrored
    max_bounces = 2                    # mirror reflections traced per ray (integer 0..16)
    noise_base_m = 0.01                # range noise: sd = noise_base_m + noise_per_m * range
    noise_per_m = 0.015
    crosstalk_probability = 0.0        # chance of a neighbouring sonar's echo, in [0, 1]
    normal_radius_cells = 3            # half width of the wall normal's window (integer >= 1)
    surface = "mirror"                 # the walls' roughness: "mirror", "smooth", "default",
                                       # "rough" (mapbench.sim.SURFACES) or the probability in
                                       # [0, 1] of a diffuse echo at normal incidence

    [metrics]                          # mapbench.metrics.score
    robot_radius_m = 0.26              # default: robot.radius_m
    detect_range_m = 5.0               # sensor range of the worst map; default robot.max_range_m
    min_branch_m = 0.5                 # Voronoi spurs shorter than this are pruned

    [run]                              # how each run is carried out (not part of its config)
    timeout_s = 3600.0                 # [s] wall clock; a run still going is stopped and
                                       # recorded as failed

    [sweep]                            # optional: settings to vary, each a list of values
    "sonar.surface" = ["smooth", "default", "rough"]
    "sim.odometry_noise" = [[0, 0, 0, 0], [0.004, 0.002, 0.004, 0.001]]
    "paradigms.params.konolige.hazard" = [0.1, 0.3]

A ``[sweep]`` table multiplies the runs: every combination of its values (the product over its
keys) is a setting of the whole suite, checked at load as if the file said it, and its runs
hold the values in their configs (``config["sweep"]`` names the swept keys and their values,
so their ids differ). A key is any dotted setting of ``worlds.resolution_m``, the ``sim``,
``robot``, ``sonar`` and ``metrics`` tables, or a paradigm parameter
``paradigms.params.NAME.KEY`` (quoted, as above, or as nested tables: ``[sweep.sonar]``,
``surface = [...]``); a mistake in a swept value names ``sweep.KEY``.

Angles are in degrees in the file (``_deg``) and in radians in the simulator. Integers must be
written as integers (``max_bounces = 2``, not ``2.0``). Waypoints must be at least 2 points.
Every world of the suite is planned when the suite is loaded, as the simulator will: its ideal
map at ``worlds.resolution_m`` (for a map file a whole multiple of the map's own resolution),
the start pose where the robot (of ``robot.radius_m``) fits, and the waypoints, each a cell the
robot fits in and can drive to from the previous one (the first from the start pose), or else
the Voronoi tour. Every mistake raises :class:`~mapbench.errors.FileFormatError` naming the
dotted key (``sonar.max_bounces``) and what was expected.

Limits. A suite is refused at load, naming the key, when a run would not finish or not fit:

- the file: at most :data:`MAX_SUITE_BYTES` of UTF-8 text, arrays and tables nested at most
  :data:`MAX_DEPTH` deep (checked before parsing), integers within 64 bits (as TOML defines
  them), at most :data:`MAX_SEEDS` seeds and :data:`MAX_RUNS` runs;
- every setting within its range in :data:`RANGES` (physical bounds wide enough for any
  robot a suite simulates: speeds, sensor rate, duration, ranges, noise); ``sonar.ray_step_deg``
  giving at most :data:`MAX_RAYS_PER_CONE` rays per cone and ``sonar.normal_radius_cells`` at
  most :data:`MAX_NORMAL_RADIUS_CELLS` (the simulator kernel's own limits), ``robot.transducers``
  at most :data:`MAX_TRANSDUCERS`;
- per world and run: at most :data:`MAX_GRID_CELLS` cells at ``worlds.resolution_m``; at most
  :data:`MAX_READINGS` readings (steps x transducers, the steps from ``sim.duration_s`` or the
  planned drive's duration, times ``sim.rate_hz``; about 200 bytes each in the simulator);
  at most :data:`MAX_RAY_CELLS` cells visited by the simulated rays, estimated from above as
  readings x rays per cone x (1 + ``max_bounces``) x (cells within ``robot.max_range_m`` +
  cells of the wall-normal window). On a 2-core machine under load about 2.4e8 such cells
  are simulated per second, so the cap is about an hour of simulation.

What a run does beyond these estimates is bounded by ``run.timeout_s``.

An optional ``[localise]`` table adds the localisation stage to every run (DESIGN section 12;
its keys and what a run records are in :mod:`mapbench.localise.bench`), and an optional
``[pursuit]`` table the pursuit-evasion stage (DESIGN section 13; :mod:`mapbench.pursuit.bench`).

Each run's resolved configuration (:attr:`RunSpec.config`, whose hash is the run id and which the
results database records) holds every setting above with its default filled in, in the file's
units; :func:`simulation_arguments` turns it into the arguments of
:func:`mapbench.sim.simulate`. The runs that share the world, seed, resolution and the
``sim``, ``robot`` and ``sonar`` settings share one simulated log (:attr:`RunSpec.log_key`);
the paradigm, localisation and metrics do not change the log.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import reprlib
import stat
import sys
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from mapbench.errors import FileFormatError, MapbenchError

__all__ = [
    "DEFAULT_SUITE",
    "RunSpec",
    "Suite",
    "default_suite",
    "expand",
    "load",
    "loads",
    "simulation_arguments",
]

LOCALISATIONS = ("true", "odometry")

#: The largest suite file [bytes], checked before it is read.
MAX_SUITE_BYTES = 1 << 20
#: The deepest nesting of arrays and tables in a suite file (a waypoint list is 2 deep).
MAX_DEPTH = 16
#: The most seeds and runs (worlds x paradigms x localisation x seeds) of one suite.
MAX_SEEDS = 10_000
MAX_RUNS = 100_000
#: Seeds are stored as SQLite integers: 64-bit signed.
MAX_SEED = 2**63 - 1
#: The most cells of one world's ideal map at the suite's resolution (4096 x 4096).
MAX_GRID_CELLS = 1 << 24
#: The most sonar readings (steps x transducers) of one run.
MAX_READINGS = 5_000_000
#: The most grid cells the simulated rays of one run may visit (an upper estimate).
MAX_RAY_CELLS = 10**12
#: The simulator kernel's limits (mapbench-core sonar.rs: MAX_RAYS, MAX_NORMAL_RADIUS).
MAX_RAYS_PER_CONE = 10_001
MAX_NORMAL_RADIUS_CELLS = 16
MAX_TRANSDUCERS = 1024
#: The default of ``run.timeout_s`` [s].
DEFAULT_TIMEOUT_S = 3600.0

#: The range of every number setting: ``(low, high, low is open)``, in the file's units.
RANGES: dict[str, tuple[float, float, bool]] = {
    "worlds.resolution_m": (0.0, 10.0, True),
    "sim.duration_s": (0.0, 86_400.0, True),
    "sim.odometry_noise": (0.0, 10.0, False),
    "sim.speed_mps": (0.01, 10.0, False),
    "sim.turn_rate_radps": (0.01, 10.0, False),
    "sim.rate_hz": (0.0, 100.0, True),
    "sim.waypoints": (-1e6, 1e6, False),
    "robot.radius_m": (0.0, 10.0, True),
    "robot.beam_width_deg": (0.0, 180.0, True),
    "robot.min_range_m": (0.0, 1000.0, False),
    "robot.max_range_m": (0.0, 1000.0, True),
    "robot.transducers.xy": (-10.0, 10.0, False),
    "robot.transducers.yaw": (-360.0, 360.0, False),
    "sonar.ray_step_deg": (0.0, 180.0, True),
    "sonar.critical_angle_deg": (0.0, 90.0, False),
    "sonar.noise_base_m": (0.0, 100.0, False),
    "sonar.noise_per_m": (0.0, 100.0, False),
    "sonar.crosstalk_probability": (0.0, 1.0, False),
    "sonar.surface": (0.0, 1.0, False),
    "metrics.robot_radius_m": (0.0, 10.0, True),
    "metrics.detect_range_m": (0.0, 1000.0, True),
    "metrics.min_branch_m": (0.0, 1000.0, True),
    "run.timeout_s": (0.0, 604_800.0, True),
}

#: The paper's experiment: every built-in world (star first), the three paradigms with and
#: without linear feature prediction, 5 seeds, true pose and odometry. Every run drives the
#: whole tour of its world (every corridor, 4 to 19 minutes of robot time), so that path
#: analysis scores mapped space rather than unexplored space. The ring is read at 2 Hz rather
#: than the simulator's default 10 Hz (one scan per 0.15 m at 0.3 m/s) so that the 360 runs
#: finish in minutes on 2 cores: a compromise for time, not a property of the robot.
DEFAULT_SUITE = """\
name = "default"
output = "mapbench-out"
seeds = 5
localisation = ["true", "odometry"]

[worlds]
names = ["star", "cluttered", "corridor", "loop", "maze", "office"]
resolution_m = 0.05

[paradigms]
names = [
    "moravec-elfes", "moravec-elfes+lfp",
    "matthies-elfes", "matthies-elfes+lfp",
    "konolige", "konolige+lfp",
]

[sim]
rate_hz = 2.0
"""

_TOP_KEYS = {
    "name",
    "output",
    "worlds",
    "paradigms",
    "seeds",
    "localisation",
    "sim",
    "robot",
    "sonar",
    "metrics",
    "localise",
    "pursuit",
    "run",
    "sweep",
}
_WORLD_KEYS = {"names", "resolution_m", "materials"}
_PARADIGM_KEYS = {"names", "params"}
_SIM_KEYS = {
    "duration_s",
    "odometry_noise",
    "speed_mps",
    "turn_rate_radps",
    "rate_hz",
    "waypoints",
}
_ROBOT_KEYS = {"radius_m", "beam_width_deg", "min_range_m", "max_range_m", "transducers"}
_SONAR_KEYS = {
    "ray_step_deg",
    "critical_angle_deg",
    "max_bounces",
    "noise_base_m",
    "noise_per_m",
    "crosstalk_probability",
    "normal_radius_cells",
    "surface",
}
_METRIC_KEYS = {"robot_radius_m", "detect_range_m", "min_branch_m"}
_RUN_KEYS = {"timeout_s"}
#: The keys of a run's config that decide its simulated log.
_LOG_KEYS = ("world", "world_digest", "materials", "seed", "resolution_m", "sim", "robot", "sonar")


def _deg(rad: float) -> float:
    # Degrees as a suite file writes them: 90.0, not 90.00000000000001 (and back to the same
    # radians: the default rig and sonar model round-trip exactly).
    return round(math.degrees(rad), 9)


def _defaults() -> dict[str, dict[str, Any]]:
    """The default ``sim``, ``robot`` and ``sonar`` settings, in the suite file's units."""
    from mapbench.logs.sensorlog import PIONEER_3DX as rig
    from mapbench.sim import OdometryNoise, SonarModel

    sonar = SonarModel()
    return {
        "sim": {
            "duration_s": None,
            "odometry_noise": list(OdometryNoise().as_tuple()),
            "speed_mps": 0.3,
            "turn_rate_radps": 0.6,
            "rate_hz": 10.0,
            "waypoints": None,
        },
        "robot": {
            "radius_m": rig.robot_radius_m,
            "beam_width_deg": _deg(rig.beam_width_rad),
            "min_range_m": rig.min_range_m,
            "max_range_m": rig.max_range_m,
            "transducers": [[t.x_m, t.y_m, _deg(t.yaw_rad)] for t in rig.transducers],
        },
        "sonar": {
            "ray_step_deg": _deg(sonar.ray_step_rad),
            "critical_angle_deg": _deg(sonar.critical_angle_rad),
            "max_bounces": sonar.max_bounces,
            "noise_base_m": sonar.noise_base_m,
            "noise_per_m": sonar.noise_per_m,
            "crosstalk_probability": sonar.crosstalk_probability,
            "normal_radius_cells": sonar.normal_radius_cells,
            "surface": sonar.surface,
        },
    }


def _rig(robot: dict[str, Any]) -> Any:
    """The :class:`~mapbench.logs.sensorlog.SensorRig` of resolved ``robot`` settings: the
    Pioneer 3-DX (:data:`~mapbench.logs.sensorlog.PIONEER_3DX`) with the settings replaced."""
    from mapbench.logs.sensorlog import PIONEER_3DX, Transducer

    ring = tuple(Transducer(x, y, math.radians(yaw)) for x, y, yaw in robot["transducers"])
    return replace(
        PIONEER_3DX,
        name=PIONEER_3DX.name if ring == PIONEER_3DX.transducers else "custom",
        transducers=ring,
        beam_width_rad=math.radians(robot["beam_width_deg"]),
        min_range_m=robot["min_range_m"],
        max_range_m=robot["max_range_m"],
        robot_radius_m=robot["radius_m"],
    )


def _sonar_model(sonar: dict[str, Any]) -> Any:
    """The :class:`~mapbench.sim.SonarModel` of resolved ``sonar`` settings."""
    from mapbench.sim import SonarModel

    return SonarModel(
        ray_step_rad=math.radians(sonar["ray_step_deg"]),
        critical_angle_rad=math.radians(sonar["critical_angle_deg"]),
        max_bounces=sonar["max_bounces"],
        noise_base_m=sonar["noise_base_m"],
        noise_per_m=sonar["noise_per_m"],
        crosstalk_probability=sonar["crosstalk_probability"],
        normal_radius_cells=sonar["normal_radius_cells"],
        surface=sonar.get("surface", "mirror"),
    )


def simulation_arguments(config: dict[str, Any]) -> dict[str, Any]:
    """The keyword arguments of :func:`mapbench.sim.simulate` for a run's resolved config
    (:attr:`RunSpec.config`): world, seed, resolution, rig, sonar model, speeds, sensor rate,
    duration, waypoints and odometry noise; exactly the settings :attr:`RunSpec.log_key`
    hashes."""
    import numpy as np

    from mapbench.sim import OdometryNoise

    sim = config["sim"]
    waypoints = sim["waypoints"]
    world: Any = config["world"]
    if "materials" in config:
        from mapbench import worlds

        world = worlds.get(world).with_materials(config["materials"])
    return {
        "world": world,
        "seed": config["seed"],
        "resolution_m": config["resolution_m"],
        "rig": _rig(config["robot"]),
        "sonar": _sonar_model(config["sonar"]),
        "duration_s": sim["duration_s"],
        "waypoints": None if waypoints is None else np.array(waypoints, np.float64),
        "speed_mps": sim["speed_mps"],
        "turn_rate_radps": sim["turn_rate_radps"],
        "rate_hz": sim["rate_hz"],
        "odometry_noise": OdometryNoise(*sim["odometry_noise"]),
    }


@dataclass(frozen=True)
class RunSpec:
    """One run: simulate ``world`` with ``seed``, build with ``paradigm``, score.

    ``config`` is the fully resolved configuration (every setting, defaults filled in);
    ``run_id`` the first 16 hex digits of the SHA-256 of its canonical JSON, so the same run has
    the same id in every suite and session.
    """

    run_id: str
    world: str
    paradigm: str
    seed: int
    localisation: str
    config_json: str

    @property
    def config(self) -> dict[str, Any]:
        return json.loads(self.config_json)

    @property
    def log_key(self) -> str:
        """The simulation cache key: the runs sharing it share one simulated log. It hashes the
        world (and a map file's digest), seed, resolution and the ``sim``, ``robot`` and
        ``sonar`` settings (what
        :func:`simulation_arguments` passes to the simulator), not the paradigm, localisation
        or metrics."""
        c = self.config
        return _digest({k: c[k] for k in _LOG_KEYS if k in c})[:8]


@dataclass(frozen=True)
class Suite:
    """A loaded, checked suite; see the module docstring for the file's keys.

    ``sim``, ``robot`` and ``sonar`` hold the resolved settings of those tables (defaults
    filled in, in the file's units: degrees, lists); ``metrics`` the resolved metric settings,
    whose ``robot_radius_m`` defaults to ``robot["radius_m"]`` and ``detect_range_m`` to
    ``robot["max_range_m"]``. :attr:`rig` and :attr:`sonar_model` are the simulator's objects.
    ``run`` holds how each run is carried out (``timeout_s``), which is not part of the runs'
    configs: changing it changes no run id.
    """

    name: str
    output: Path
    worlds: tuple[str, ...]
    resolution_m: float
    paradigms: tuple[str, ...]
    params: dict[str, dict[str, Any]] = field(hash=False)
    seeds: tuple[int, ...]
    localisation: tuple[str, ...]
    sim: dict[str, Any] = field(hash=False)
    robot: dict[str, Any] = field(hash=False)
    sonar: dict[str, Any] = field(hash=False)
    metrics: dict[str, float] = field(hash=False)
    source: str = "<default suite>"
    #: The resolved ``[localise]`` table (see :mod:`mapbench.localise.bench`), None without.
    localise: dict[str, Any] | None = field(default=None, hash=False)
    #: The resolved ``[pursuit]`` table (see :mod:`mapbench.pursuit.bench`), None without.
    pursuit: dict[str, Any] | None = field(default=None, hash=False)
    run: dict[str, Any] = field(
        hash=False, default_factory=lambda: {"timeout_s": DEFAULT_TIMEOUT_S}
    )
    #: The ``[sweep]`` table as dotted keys and their values (empty without one).
    sweep: dict[str, list[Any]] = field(default_factory=dict, hash=False)
    #: One suite per combination of the sweep's values, with that combination.
    variants: tuple[tuple[dict[str, Any], Suite], ...] = field(default=(), hash=False)
    #: The ``[worlds.materials]`` table, checked: per world, its objects' materials.
    materials: dict[str, dict[str, Any]] = field(default_factory=dict, hash=False)

    @property
    def rig(self) -> Any:
        """The simulated robot's :class:`~mapbench.logs.sensorlog.SensorRig`."""
        return _rig(self.robot)

    @property
    def sonar_model(self) -> Any:
        """The simulator's :class:`~mapbench.sim.SonarModel`."""
        return _sonar_model(self.sonar)


def _stem(world: str) -> str:
    return Path(world).stem if is_map_file(world) else world


def is_map_file(world: str) -> bool:
    """Whether a resolved world names a map file rather than a built-in world."""
    return "/" in world or "." in world


def world_key(world: str) -> str:
    """A file-name-safe key of a resolved world: a built-in world's name, or a map file's stem
    and the first 8 hex digits of the SHA-256 of its path (two ``lab.yaml`` in different
    folders, or a ``star.yaml`` beside the built-in ``star``, get different keys). The runner
    names the saved ideal maps and logs with it and the report finds them by it."""
    if not is_map_file(world):
        return world
    return f"{_stem(world)}-{hashlib.sha256(world.encode('utf-8')).hexdigest()[:8]}"


def world_digest(world: str) -> str:
    """The SHA-256 of a map file's bytes (for ROS YAML, the YAML and the image it names), put
    in the config of its runs so that an edited map gets new run ids and a new simulation."""
    import yaml

    path = Path(world)
    h = hashlib.sha256()
    try:
        data = path.read_bytes()
        h.update(data)
        if path.suffix.lower() in (".yaml", ".yml"):
            meta = yaml.safe_load(data.decode("utf-8"))
            image = meta.get("image") if isinstance(meta, dict) else None
            if isinstance(image, str):
                h.update(b"\0")
                h.update((path.parent / image).read_bytes())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as e:
        raise FileFormatError(world, f"cannot read the map file: {e}", field="worlds.names") from e
    return h.hexdigest()


def _canonical(obj: Any) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


def _digest(obj: Any) -> str:
    return hashlib.sha256(_canonical(obj).encode("utf-8")).hexdigest()


def _toml() -> Any:
    if sys.version_info >= (3, 11):
        import tomllib

        return tomllib
    try:
        import tomli
    except ImportError:
        raise MapbenchError(
            "reading suite files on Python 3.10 needs the 'tomli' package (pip install tomli)"
        ) from None
    return tomli


def load(path: str | os.PathLike[str]) -> Suite:
    """Read and check a suite file; map files are found relative to the file's folder and
    recorded by absolute path (with the SHA-256 of their bytes in each run's config).

    The file must be a regular file of at most :data:`MAX_SUITE_BYTES` (checked before it is
    read: a device or a FIFO is refused, not read without end)."""
    try:
        # Non-blocking, so that opening a FIFO returns at once (to be refused below).
        with open(os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0)), "rb") as f:
            info = os.fstat(f.fileno())
            if not stat.S_ISREG(info.st_mode):
                raise FileFormatError(path, "not a regular file")
            if info.st_size > MAX_SUITE_BYTES:
                raise FileFormatError(
                    path, f"{info.st_size} bytes, more than the limit of {MAX_SUITE_BYTES}"
                )
            data = f.read(MAX_SUITE_BYTES + 1)
    except OSError as e:
        raise FileFormatError(path, f"cannot read: {e.strerror or e}") from e
    if len(data) > MAX_SUITE_BYTES:  # grown since the stat
        raise FileFormatError(path, f"more than the limit of {MAX_SUITE_BYTES} bytes")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise FileFormatError(path, f"not UTF-8 text: {e}") from e
    return loads(text, source=os.fspath(path), base=Path(path).parent)


#: What opens or closes a level of nesting in TOML, or hides brackets (strings, comments).
_TOML_TOKEN = re.compile(r"""\"\"\"|'''|["'#\[\]{}]""")
#: The rest of each string or comment, after its opening token.
_TOML_REST = {
    '"""': re.compile(r'(?:[^\\]|\\.)*?"""', re.DOTALL),
    "'''": re.compile(r".*?'''", re.DOTALL),
    '"': re.compile(r'(?:[^"\\\n]|\\.)*"'),
    "'": re.compile(r"[^'\n]*'"),
    "#": re.compile(r"[^\n]*"),
}


def _nesting_depth(text: str) -> int:
    """The deepest nesting of ``[`` and ``{`` in TOML ``text`` outside strings and comments (a
    table header counts as one level). An unterminated string ends the scan: the parser
    reports it."""
    depth = deepest = 0
    at = 0
    while (m := _TOML_TOKEN.search(text, at)) is not None:
        token, at = m.group(), m.end()
        if token in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif token in "]}":
            depth = max(depth - 1, 0)
        else:
            rest = _TOML_REST[token].match(text, at)
            if rest is None:
                break
            at = rest.end()
    return deepest


def _tree_error(data: dict[str, Any]) -> tuple[str, str] | None:
    """The first ``(dotted key, problem)`` of parsed TOML ``data``: a level deeper than
    :data:`MAX_DEPTH` (dotted keys nest without brackets) or an integer beyond 64 bits."""
    stack: list[tuple[str, Any, int]] = [(k, v, 1) for k, v in data.items()]
    while stack:
        key, value, depth = stack.pop()
        if depth > MAX_DEPTH:
            return key, f"nested more than {MAX_DEPTH} levels deep"
        if isinstance(value, dict):
            stack.extend((f"{key}.{k}", v, depth + 1) for k, v in value.items())
        elif isinstance(value, list):
            stack.extend((key, v, depth + 1) for v in value)
        elif isinstance(value, int) and not -(2**63) <= value < 2**63:
            return key, f"expected an integer within 64 bits, got {_show(value)}"
    return None


def loads(text: str, *, source: str = "<suite>", base: Path | None = None) -> Suite:
    """Parse and check the TOML text of a suite (``source`` names it in errors); the limits of
    the module docstring apply, the text's size and nesting checked before parsing."""
    size = len(text.encode("utf-8", "surrogatepass"))
    if size > MAX_SUITE_BYTES:
        raise FileFormatError(source, f"{size} bytes, more than the limit of {MAX_SUITE_BYTES}")
    depth = _nesting_depth(text)
    if depth > MAX_DEPTH:
        raise FileFormatError(
            source, f"arrays or tables nested {depth} deep, more than the limit of {MAX_DEPTH}"
        )
    toml = _toml()
    try:
        data = toml.loads(text)
    except (ValueError, RecursionError) as e:
        # TOMLDecodeError is a ValueError; so is the error of an integer of more than 4300
        # digits (sys.get_int_max_str_digits), which tomllib lets through unwrapped.
        raise FileFormatError(source, f"not valid TOML: {_cut(str(e))}") from None
    bad = _tree_error(data)
    if bad is not None:
        raise FileFormatError(source, bad[1], field=bad[0])
    return _Checker(source, base or Path.cwd()).suite(data)


_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxlist, _REPR.maxdict = 3, 6, 4
_REPR.maxstring = _REPR.maxother = 60


def _show(value: Any) -> str:
    """``repr(value)`` shortened for a message: a few entries of a list or table, strings cut,
    an integer of more than 64 bits by its size; a message never holds an unbounded value."""
    if isinstance(value, int) and not isinstance(value, bool) and value.bit_length() > 64:
        return f"an integer of {value.bit_length()} bits"
    return _REPR.repr(value)


def _cut(text: str, limit: int = 200) -> str:
    return text if len(text) <= limit else text[: limit - 3] + "..."


def default_suite() -> Suite:
    """The built-in suite :data:`DEFAULT_SUITE`."""
    return loads(DEFAULT_SUITE, source="<default suite>")


class _Checker:
    def __init__(self, source: str, base: Path) -> None:
        self.source = source
        self.base = base
        #: The plans already checked (a sweep's settings repeat most of them).
        self.planned: set[str] = set()

    def fail(self, key: str, message: str) -> FileFormatError:
        return FileFormatError(self.source, message, field=key)

    def table(self, data: dict[str, Any], key: str, allowed: set[str]) -> dict[str, Any]:
        value = data.get(key, {})
        if not isinstance(value, dict):
            raise self.fail(key, f"expected a table [{key}], got {_show(value)}")
        for k in value:
            if k not in allowed:
                raise self.fail(
                    f"{key}.{k}", f"unknown key; expected one of {', '.join(sorted(allowed))}"
                )
        return value

    def number(self, value: Any, key: str, limits: str | None = None) -> float:
        """A finite number within ``RANGES[limits or key]``."""
        lo, hi, open_lo = RANGES[limits or key]
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        if not ok or not math.isfinite(value) or not (lo < value if open_lo else lo <= value):
            ok = False
        if not ok or value > hi:
            want = f"{'(' if open_lo else '['}{lo:g}, {hi:g}]"
            raise self.fail(key, f"expected a number in {want}, got {_show(value)}")
        return float(value)

    def integer(self, value: Any, key: str, lo: int, hi: int) -> int:
        ok = isinstance(value, int) and not isinstance(value, bool)
        if not ok or value < lo or value > hi:
            raise self.fail(key, f"expected an integer in {lo}..{hi}, got {_show(value)}")
        return value

    def points(
        self, value: Any, key: str, what: str, least: int, limits: tuple[str, ...]
    ) -> list[list[float]]:
        """A list of at least ``least`` points, coordinate ``i`` a number in
        ``RANGES[limits[i]]``; at most :data:`MAX_TRANSDUCERS` points of a ring."""
        if not (isinstance(value, list) and len(value) >= least):
            raise self.fail(
                key,
                f"expected a list of at least {least} point{'s' * (least != 1)} {what}, "
                f"got {_show(value)}",
            )
        out = []
        for i, v in enumerate(value):
            ok = isinstance(v, list) and len(v) == len(limits)
            ok = ok and all(
                isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
                for x in v
            )
            if not ok:
                raise self.fail(key, f"point {i}: expected {what} (finite numbers), got {_show(v)}")
            for x, name in zip(v, limits, strict=True):
                lo, hi, _ = RANGES[name]
                if not lo <= x <= hi:
                    raise self.fail(
                        key, f"point {i}: expected {what} within [{lo:g}, {hi:g}], got {_show(v)}"
                    )
            out.append([float(x) for x in v])
        return out

    def strings(self, value: Any, key: str) -> list[str]:
        if not (isinstance(value, list) and value and all(isinstance(v, str) for v in value)):
            raise self.fail(key, f"expected a non-empty list of strings, got {_show(value)}")
        if len(set(value)) != len(value):
            raise self.fail(key, f"expected distinct entries, got {_show(value)}")
        return value

    def suite(self, data: dict[str, Any]) -> Suite:
        for k in data:
            if k not in _TOP_KEYS:
                raise self.fail(k, f"unknown key; expected one of {', '.join(sorted(_TOP_KEYS))}")
        if "sweep" in data:
            return self.swept(data)
        name = data.get("name", Path(self.source).stem)
        if not isinstance(name, str) or not name:
            raise self.fail("name", f"expected a non-empty string, got {_show(name)}")
        output = data.get("output", "mapbench-out")
        if not isinstance(output, str) or not output:
            raise self.fail("output", f"expected a folder name, got {_show(output)}")

        w = self.table(data, "worlds", _WORLD_KEYS)
        if "names" not in w:
            raise self.fail("worlds.names", "missing; expected a list of worlds or map files")
        worlds = [self.world(v) for v in self.strings(w["names"], "worlds.names")]
        resolution_m = self.number(w.get("resolution_m", 0.05), "worlds.resolution_m")
        materials = self.materials(w.get("materials", {}), worlds)

        p = self.table(data, "paradigms", _PARADIGM_KEYS)
        if "names" not in p:
            raise self.fail("paradigms.names", "missing; expected a list of paradigms")
        paradigms = self.strings(p["names"], "paradigms.names")
        for v in paradigms:
            self.paradigm(v)
        params = p.get("params", {})
        if not isinstance(params, dict):
            raise self.fail("paradigms.params", f"expected a table, got {_show(params)}")
        for k, v in params.items():
            if k not in paradigms:
                raise self.fail(f"paradigms.params.{k}", "not a paradigm in paradigms.names")
            if not isinstance(v, dict):
                raise self.fail(f"paradigms.params.{k}", f"expected a table, got {_show(v)}")

        seeds = self.seeds(data.get("seeds", 1))
        loc = self.strings(data.get("localisation", list(LOCALISATIONS)), "localisation")
        for v in loc:
            if v not in LOCALISATIONS:
                raise self.fail("localisation", f"expected 'true' or 'odometry', got {_show(v)}")
        n_runs = len(worlds) * len(paradigms) * len(loc) * len(seeds)
        if n_runs > MAX_RUNS:
            raise self.fail(
                "seeds",
                f"{len(worlds)} worlds x {len(paradigms)} paradigms x {len(loc)} localisations "
                f"x {len(seeds)} seeds = {n_runs} runs, more than the limit of {MAX_RUNS}",
            )

        defaults = _defaults()
        sim = self.sim(self.table(data, "sim", _SIM_KEYS), defaults["sim"])
        robot = self.robot(self.table(data, "robot", _ROBOT_KEYS), defaults["robot"])
        sonar = self.sonar(self.table(data, "sonar", _SONAR_KEYS), defaults["sonar"], robot)
        for k, v in params.items():
            if ":" not in k:
                self.preset_params(k, v, _rig(robot), resolution_m)

        from mapbench.metrics import DEFAULT_MIN_BRANCH_M

        m = self.table(data, "metrics", _METRIC_KEYS)
        metrics = {
            "robot_radius_m": robot["radius_m"],
            "detect_range_m": robot["max_range_m"],
            "min_branch_m": DEFAULT_MIN_BRANCH_M,
        }
        metrics.update({k: self.number(v, f"metrics.{k}") for k, v in m.items()})
        from mapbench.bench.stages import STAGES

        # The later stages' tables (mapbench.bench.stages), resolved when present.
        stages = {
            st.name: st.resolve(
                self.table(data, st.name, st.keys()), self.fail, {"robot": robot, "sim": sim}
            )
            for st in STAGES
            if st.name in data
        }
        r = self.table(data, "run", _RUN_KEYS)
        run = {"timeout_s": self.number(r.get("timeout_s", DEFAULT_TIMEOUT_S), "run.timeout_s")}
        # Last, as it is the slowest check: every world planned as its runs will drive it.
        for world in worlds:
            self.plan(world, resolution_m, sim, robot, sonar)
        return Suite(
            name=name,
            output=Path(output),
            worlds=tuple(worlds),
            resolution_m=resolution_m,
            paradigms=tuple(paradigms),
            params={k: dict(v) for k, v in params.items()},
            seeds=seeds,
            localisation=tuple(loc),
            sim=sim,
            robot=robot,
            sonar=sonar,
            metrics=dict(sorted(metrics.items())),
            source=self.source,
            **stages,
            run=run,
            materials=materials,
        )

    def materials(self, table: Any, worlds: list[str]) -> dict[str, dict[str, Any]]:
        """The ``[worlds.materials]`` table, checked: each key a built-in world of the suite,
        each value a table of its objects and their materials (checked by
        :meth:`mapbench.worlds.World.with_materials`, whose message names the world and the
        object)."""
        from mapbench import worlds as builtin

        if not isinstance(table, dict):
            raise self.fail("worlds.materials", f"expected a table, got {_show(table)}")
        out: dict[str, dict[str, Any]] = {}
        for name, objects in table.items():
            key = f"worlds.materials.{name}"
            if is_map_file(name):
                raise self.fail(
                    key, "a map file's walls all have one material, sonar.surface; expected a "
                    "built-in world",
                )  # fmt: skip
            if name not in worlds:
                raise self.fail(key, "not a world in worlds.names")
            if not isinstance(objects, dict) or not objects:
                raise self.fail(key, f"expected a table of object = material, got {_show(objects)}")
            try:
                w = builtin.get(name).with_materials(objects)
            except MapbenchError as e:
                raise self.fail(key, str(e)) from e
            given = {s.name: s.material for s in w.surfaces}
            out[name] = {
                k: (w.wall_material if k == "walls" else given[k]) for k in sorted(objects)
            }
        return out

    def sim(self, s: dict[str, Any], defaults: dict[str, Any]) -> dict[str, Any]:
        out = dict(defaults)
        for k in ("duration_s", "speed_mps", "turn_rate_radps", "rate_hz"):
            if k in s:
                out[k] = self.number(s[k], f"sim.{k}")
        if "odometry_noise" in s:
            v = s["odometry_noise"]
            if not (isinstance(v, list) and len(v) == 4):
                raise self.fail(
                    "sim.odometry_noise", f"expected four numbers a1..a4, got {_show(v)}"
                )
            out["odometry_noise"] = [self.number(x, "sim.odometry_noise") for x in v]
        if "waypoints" in s:
            xy = ("sim.waypoints", "sim.waypoints")
            out["waypoints"] = self.points(s["waypoints"], "sim.waypoints", "[x_m, y_m]", 2, xy)
        return out

    def robot(self, r: dict[str, Any], defaults: dict[str, Any]) -> dict[str, Any]:
        out = dict(defaults)
        for k in ("radius_m", "beam_width_deg", "min_range_m", "max_range_m"):
            if k in r:
                out[k] = self.number(r[k], f"robot.{k}")
        if not out["max_range_m"] > out["min_range_m"]:
            key = "robot.max_range_m" if "max_range_m" in r else "robot.min_range_m"
            raise self.fail(
                key,
                f"expected min_range_m below max_range_m, got min_range_m "
                f"{out['min_range_m']:g} and max_range_m {out['max_range_m']:g}",
            )
        if "transducers" in r:
            ring = r["transducers"]
            if isinstance(ring, list) and len(ring) > MAX_TRANSDUCERS:
                raise self.fail(
                    "robot.transducers",
                    f"{len(ring)} transducers, more than the limit of {MAX_TRANSDUCERS}",
                )
            xy, yaw = "robot.transducers.xy", "robot.transducers.yaw"
            out["transducers"] = self.points(
                ring, "robot.transducers", "[x_m, y_m, yaw_deg]", 1, (xy, xy, yaw)
            )
        try:
            _rig(out)
        except MapbenchError as e:  # the rig's own checks; the ones above should catch all
            raise self.fail("robot", str(e)) from e
        return out

    def swept(self, data: dict[str, Any]) -> Suite:
        """A suite with a ``[sweep]``: each combination of the swept values set into the file's
        data and checked as a suite of its own."""
        import copy
        import itertools

        table = data["sweep"]
        if not isinstance(table, dict) or not table:
            raise self.fail("sweep", f"expected a table of settings, got {_show(table)}")
        sweep: dict[str, list[Any]] = {}
        stack = [(k, v) for k, v in table.items()]
        while stack:
            key, value = stack.pop(0)
            if isinstance(value, dict):
                stack.extend((f"{key}.{k}", v) for k, v in value.items())
                continue
            if not (isinstance(value, list) and value):
                raise self.fail(f"sweep.{key}", f"expected a list of values, got {_show(value)}")
            sweep[key] = value
        for key in sweep:
            path = key.split(".")
            settable = (
                (path[0] in ("sim", "robot", "sonar", "metrics") and len(path) == 2)
                or path == ["worlds", "resolution_m"]
                or (path[:2] == ["paradigms", "params"] and len(path) == 4)
            )
            if not settable:
                raise self.fail(
                    f"sweep.{key}",
                    "expected a setting sim.KEY, robot.KEY, sonar.KEY, metrics.KEY, "
                    "worlds.resolution_m or paradigms.params.NAME.KEY",
                )
        keys = list(sweep)
        size = math.prod(len(v) for v in sweep.values())
        if size > MAX_RUNS:
            raise self.fail("sweep", f"{size} settings, more than the limit of {MAX_RUNS} runs")
        base = {k: v for k, v in data.items() if k != "sweep"}
        variants = []
        for combo in itertools.product(*(sweep[k] for k in keys)):
            variant = copy.deepcopy(base)
            for key, value in zip(keys, combo, strict=True):
                node = variant
                *parents, leaf = key.split(".")
                for part in parents:
                    node = node.setdefault(part, {})
                    if not isinstance(node, dict):
                        raise self.fail(f"sweep.{key}", f"{part} is not a table in the file")
                node[leaf] = copy.deepcopy(value)
            try:
                suite = self.suite(variant)
            except FileFormatError as e:
                swept = next((k for k in keys if e.field in (k, k.rsplit(".", 1)[0])), None)
                if swept is None:
                    raise
                value = combo[keys.index(swept)]
                raise self.fail(f"sweep.{swept}", f"value {_show(value)}: {e.reason}") from e
            variants.append((dict(zip(keys, combo, strict=True)), suite))
        first = variants[0][1]
        per_setting = len(expand(first))
        n_runs = size * per_setting
        if n_runs > MAX_RUNS:
            raise self.fail(
                "sweep",
                f"{size} settings x {per_setting} runs = {n_runs} runs, more than the "
                f"limit of {MAX_RUNS}",
            )
        return replace(first, sweep=sweep, variants=tuple(variants))

    def sonar(
        self, s: dict[str, Any], defaults: dict[str, Any], robot: dict[str, Any]
    ) -> dict[str, Any]:
        out = dict(defaults)
        for k in (
            "ray_step_deg",
            "critical_angle_deg",
            "noise_base_m",
            "noise_per_m",
            "crosstalk_probability",
        ):
            if k in s:
                out[k] = self.number(s[k], f"sonar.{k}")
        if "max_bounces" in s:
            out["max_bounces"] = self.integer(s["max_bounces"], "sonar.max_bounces", 0, 16)
        if "normal_radius_cells" in s:
            out["normal_radius_cells"] = self.integer(
                s["normal_radius_cells"], "sonar.normal_radius_cells", 1, MAX_NORMAL_RADIUS_CELLS
            )
        if "surface" in s:
            from mapbench.sim import SURFACES

            v = s["surface"]
            if isinstance(v, str) and v in SURFACES:
                out["surface"] = v
            elif isinstance(v, (int, float)) and not isinstance(v, bool):
                out["surface"] = self.number(v, "sonar.surface")
            else:
                raise self.fail(
                    "sonar.surface",
                    f"expected one of {', '.join(SURFACES)} or a number in [0, 1], got {_show(v)}",
                )
        rays = _rays_per_cone(robot["beam_width_deg"], out["ray_step_deg"])
        if rays > MAX_RAYS_PER_CONE:
            raise self.fail(
                "sonar.ray_step_deg",
                f"{out['ray_step_deg']:g} degrees across a beam of {robot['beam_width_deg']:g} "
                f"gives {rays} rays per cone, more than the limit of {MAX_RAYS_PER_CONE}",
            )
        try:
            _sonar_model(out)
        except MapbenchError as e:  # the model's own checks; the ones above should catch all
            raise self.fail("sonar", str(e)) from e
        return out

    def plan(
        self,
        world: str,
        resolution_m: float,
        sim: dict[str, Any],
        robot: dict[str, Any],
        sonar: dict[str, Any],
    ) -> None:
        """:meth:`plan_once`, once per distinct world and simulation settings."""
        key = _canonical([world, resolution_m, sim, robot, sonar])
        if key not in self.planned:
            self.plan_once(world, resolution_m, sim, robot, sonar)
            self.planned.add(key)

    def plan_once(
        self,
        world: str,
        resolution_m: float,
        sim: dict[str, Any],
        robot: dict[str, Any],
        sonar: dict[str, Any],
    ) -> None:
        """What :func:`mapbench.sim.simulate` will do in ``world``, checked at load: the ideal
        map at ``resolution_m`` (at most :data:`MAX_GRID_CELLS`), the start pose where the
        robot fits, the drive (through the waypoints, each a cell the robot fits in and
        reachable from the previous one, or the Voronoi tour), and the run's cost. (The tour
        planned is one seed's: another seed changes only the order of its edges, so the turns,
        by a few percent of the drive's time.)"""
        from mapbench.kernels import traversable
        from mapbench.sim.simulate import turn_clearance
        from mapbench.sim.tour import path_between, voronoi_tour

        name = _stem(world)
        w, ideal = self.ideal(world, resolution_m)
        radius_m = robot["radius_m"]
        trav = traversable(ideal, robot_radius_m=radius_m)
        spec = ideal.spec
        prev = spec.world_to_cell(*w.start[:2])
        if not (spec.contains(*prev) and trav[prev]):
            raise self.fail(
                "robot.radius_m",
                f"world {name!r}: the start pose is inside a wall or closer to one than the "
                f"robot radius {radius_m:g} m; expected a smaller radius",
            )
        if sim["waypoints"] is None:
            try:
                cells = voronoi_tour(
                    ideal,
                    trav,
                    prev,
                    seed=0,
                    robot_radius_m=radius_m,
                    turn_clearance_m=turn_clearance(_rig(robot)),
                )
            except MapbenchError as e:
                raise self.fail(
                    "worlds.names", f"world {name!r} at {resolution_m:g} m: no tour: {e}"
                ) from e
        else:
            pieces = [[prev]]
            for i, (x, y) in enumerate(sim["waypoints"]):
                cell = spec.world_to_cell(x, y)
                if not (spec.contains(*cell) and trav[cell]):
                    raise self.fail(
                        "sim.waypoints",
                        f"point {i} ({x:g}, {y:g}): expected a free position in world {name!r} "
                        f"at least robot.radius_m = {radius_m:g} m from every wall",
                    )
                try:
                    pieces.append(path_between(trav, prev, cell)[1:].tolist())
                except MapbenchError:
                    raise self.fail(
                        "sim.waypoints",
                        f"point {i} ({x:g}, {y:g}): expected a position in world {name!r} that "
                        f"the robot can drive to from the previous one, found no collision-free "
                        f"path",
                    ) from None
                prev = cell
            cells = [c for piece in pieces for c in piece]
        self.cost(name, spec, _drive_s(cells, spec, w.start, sim), sim, robot, sonar)

    def ideal(self, world: str, resolution_m: float) -> tuple[Any, Any]:
        """The world and its ideal map at ``resolution_m``, whose size is checked before it is
        made."""
        from mapbench import worlds

        try:
            w = worlds.load(world)
        except MapbenchError as e:
            raise self.fail("worlds.names", str(e)) from e
        name = _stem(world)
        if isinstance(w, worlds.MapWorld):
            k = max(round(resolution_m / w.resolution_m), 1)
            cells = math.ceil(w.grid.spec.rows / k) * math.ceil(w.grid.spec.cols / k)
        else:
            x0, y0, x1, y1 = w.bounds
            cells = (math.ceil((x1 - x0) / resolution_m) + 3) * (
                math.ceil((y1 - y0) / resolution_m) + 3
            )
        if cells > MAX_GRID_CELLS:
            raise self.fail(
                "worlds.resolution_m",
                f"world {name!r} at {resolution_m:g} m has about {cells:.3g} cells, more than "
                f"the limit of {MAX_GRID_CELLS}; expected a coarser resolution",
            )
        try:
            return w, w.rasterise(resolution_m)
        except MapbenchError as e:  # a map file: not a whole multiple of its resolution
            raise self.fail("worlds.resolution_m", str(e)) from e

    def cost(
        self,
        name: str,
        spec: Any,
        drive_s: float,
        sim: dict[str, Any],
        robot: dict[str, Any],
        sonar: dict[str, Any],
    ) -> None:
        """The run's readings (as its drive gives them) and ray work (estimated from above)
        within the limits."""
        duration_s = sim["duration_s"]
        seconds = drive_s if duration_s is None else duration_s
        steps = math.floor(seconds * sim["rate_hz"]) + 1
        n = len(robot["transducers"])
        readings = steps * n
        if readings > MAX_READINGS:
            what = f"sim.duration_s {duration_s:g}" if duration_s else f"a drive of {seconds:g} s"
            raise self.fail(
                "sim.duration_s" if duration_s else "sim.rate_hz",
                f"world {name!r}: {what} at sim.rate_hz {sim['rate_hz']:g} gives {steps} steps "
                f"x {n} transducers = {readings} readings per run, more than the limit of "
                f"{MAX_READINGS}",
            )
        res = spec.resolution_m
        range_cells = min(robot["max_range_m"] / res, math.hypot(spec.rows, spec.cols))
        window = (2 * sonar["normal_radius_cells"] + 1) ** 2
        rays = _rays_per_cone(robot["beam_width_deg"], sonar["ray_step_deg"])
        work = readings * rays * (1 + sonar["max_bounces"]) * (range_cells + window)
        if work > MAX_RAY_CELLS:
            raise self.fail(
                "sonar",
                f"world {name!r}: the simulated rays of a run would visit up to {work:.3g} "
                f"cells ({readings} readings x {rays} rays x (1 + {sonar['max_bounces']} "
                f"bounces) x ({range_cells:.0f} cells of range + {window} of the normal window)), "
                f"more than the limit of {MAX_RAY_CELLS:.0e}; expected a larger "
                f"sonar.ray_step_deg, fewer sonar.max_bounces, a shorter robot.max_range_m "
                f"or fewer readings",
            )

    def world(self, value: str) -> str:
        from mapbench import worlds

        if value.lower().endswith(worlds.MAP_SUFFIXES):
            path = self.base / value
            if not path.exists():
                raise self.fail("worlds.names", f"map file {_show(value)} not found at {path}")
            if not path.is_file():
                raise self.fail("worlds.names", f"map file {path}: not a regular file")
            # Absolute, so that the run ids (and the workers of a cluster) do not depend on the
            # folder mapbench was started in or on how the suite's path was written.
            return path.resolve().as_posix()
        if value not in worlds.names():
            raise self.fail(
                "worlds.names",
                f"unknown world {_show(value)}; expected one of {', '.join(worlds.names())} "
                f"or a map file ending in {', '.join(worlds.MAP_SUFFIXES)}",
            )
        return value

    def preset_params(
        self, name: str, params: dict[str, Any], rig: Any, resolution_m: float
    ) -> None:
        """A preset's parameters, checked by making the preset on a small grid (the same
        checks as at run time, of names and values; a user class is only made at run time)."""
        from mapbench.builders import make
        from mapbench.grid import GridSpec

        try:
            make(name, GridSpec(resolution_m, rows=4, cols=4), rig, **params)
        except (MapbenchError, TypeError, ValueError, OverflowError) as e:
            raise self.fail(f"paradigms.params.{name}", _cut(str(e))) from e

    def paradigm(self, value: str) -> None:
        from mapbench import builders

        if ":" in value:
            try:
                builders.load_class(value)
            except MapbenchError as e:
                raise self.fail("paradigms.names", str(e)) from e
        elif value not in builders.names():
            raise self.fail(
                "paradigms.names",
                f"unknown paradigm {_show(value)}; expected one of "
                f"{', '.join(builders.names())} or 'module:Class'",
            )

    def seeds(self, value: Any) -> tuple[int, ...]:
        def is_seed(v: Any) -> bool:
            return isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= MAX_SEED

        if isinstance(value, int) and not isinstance(value, bool):
            if not 1 <= value <= MAX_SEEDS:
                raise self.fail(
                    "seeds",
                    f"expected a count in 1..{MAX_SEEDS} or a list of seeds, got {_show(value)}",
                )
            return tuple(range(value))
        if not (isinstance(value, list) and value and all(is_seed(v) for v in value)):
            raise self.fail(
                "seeds",
                f"expected a count in 1..{MAX_SEEDS} or a list of integers in 0..2**63-1, "
                f"got {_show(value)}",
            )
        if len(value) > MAX_SEEDS:
            raise self.fail("seeds", f"{len(value)} seeds, more than the limit of {MAX_SEEDS}")
        if len(set(value)) != len(value):
            raise self.fail("seeds", f"expected distinct seeds, got {_show(value)}")
        return tuple(value)


def _rays_per_cone(beam_width_deg: float, ray_step_deg: float) -> int:
    """The rays the simulator traces across a cone: every multiple of the step within half the
    beam either side of the axis (mapbench-core ``SonarParams::ray_offsets``)."""
    half = beam_width_deg / 2 / ray_step_deg * (1 + 1e-9)
    return 2 * math.floor(half) + 1 if half < MAX_RAYS_PER_CONE else 2 * MAX_RAYS_PER_CONE + 1


def _drive_s(cells: Any, spec: Any, start: Any, sim: dict[str, Any]) -> float:
    """The time [s] the robot takes to drive from ``start`` through the centres of ``cells``
    (the first is the start's cell), turning on the spot to face each next one, as
    :func:`mapbench.sim.robot.drive` drives it."""
    import numpy as np

    c = np.asarray(cells, np.int64).reshape(-1, 2)
    x, y = spec.cell_to_world(c[:, 0], c[:, 1])
    path = np.stack([np.asarray(x, np.float64), np.asarray(y, np.float64)], axis=1)
    path[0] = start[:2]
    step = np.diff(path, axis=0)
    length = np.hypot(step[:, 0], step[:, 1])
    moves = length >= 1e-9
    headings = np.concatenate([[start[2]], np.arctan2(step[moves, 1], step[moves, 0])])
    turns = np.abs((np.diff(headings) + np.pi) % (2 * np.pi) - np.pi)
    return float(length[moves].sum() / sim["speed_mps"] + turns.sum() / sim["turn_rate_radps"])


def expand(suite: Suite) -> list[RunSpec]:
    """Every run of ``suite``, in suite order (sweep setting, world, paradigm, localisation,
    seed)."""
    if suite.variants:
        return [r for sweep, v in suite.variants for r in _expand(v, sweep)]
    return _expand(suite, None)


def _stage_configs(suite: Suite) -> dict[str, Any]:
    """The resolved tables of the suite's later stages, by name (see
    :mod:`mapbench.bench.stages`)."""
    from mapbench.bench.stages import STAGES

    return {
        st.name: getattr(suite, st.name) for st in STAGES if getattr(suite, st.name) is not None
    }


def _expand(suite: Suite, sweep: dict[str, Any] | None) -> list[RunSpec]:
    runs = []
    for world in suite.worlds:
        digest = {"world_digest": world_digest(world)} if is_map_file(world) else {}
        for paradigm in suite.paradigms:
            for loc in suite.localisation:
                for seed in suite.seeds:
                    config = {
                        "world": world,
                        "resolution_m": suite.resolution_m,
                        "paradigm": paradigm,
                        "params": suite.params.get(paradigm, {}),
                        "seed": seed,
                        "localisation": loc,
                        "sim": suite.sim,
                        "robot": suite.robot,
                        "sonar": suite.sonar,
                        "metrics": suite.metrics,
                        **digest,
                        # Only when asked for, so suites without them keep their run ids.
                        **(
                            {"materials": suite.materials[world]}
                            if world in suite.materials
                            else {}
                        ),
                        **_stage_configs(suite),
                        **({"sweep": sweep} if sweep is not None else {}),
                    }
                    try:
                        text = _canonical(config)
                    except (TypeError, ValueError) as e:
                        raise FileFormatError(
                            suite.source,
                            f"parameters must be plain numbers, strings or bools: {e}",
                            field=f"paradigms.params.{paradigm}",
                        ) from e
                    runs.append(
                        RunSpec(
                            run_id=_digest(config)[:16],
                            world=world,
                            paradigm=paradigm,
                            seed=seed,
                            localisation=loc,
                            config_json=text,
                        )
                    )
    return runs
