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

    [metrics]                          # mapbench.metrics.score
    robot_radius_m = 0.26              # default: robot.radius_m
    detect_range_m = 5.0               # sensor range of the worst map; default robot.max_range_m
    min_branch_m = 0.5                 # Voronoi spurs shorter than this are pruned

Angles are in degrees in the file (``_deg``) and in radians in the simulator. Integers must be
written as integers (``max_bounces = 2``, not ``2.0``). Waypoints must be at least 2 points and
are checked in every world of the suite when it is loaded: each one must be a cell where the
robot (of ``robot.radius_m``) fits and that it can drive to from the previous one (the first
from the world's start pose). Every mistake raises :class:`~mapbench.errors.FileFormatError`
naming the dotted key (``sonar.max_bounces``) and what was expected.

An optional ``[localise]`` table adds the localisation stage to every run (DESIGN section 12;
its keys and what a run records are in :mod:`mapbench.localise.bench`).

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
}
_WORLD_KEYS = {"names", "resolution_m"}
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
}
_METRIC_KEYS = {"robot_radius_m", "detect_range_m", "min_branch_m"}
#: The keys of a run's config that decide its simulated log.
_LOG_KEYS = ("world", "world_digest", "seed", "resolution_m", "sim", "robot", "sonar")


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
    return {
        "world": config["world"],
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
    recorded by absolute path (with the SHA-256 of their bytes in each run's config)."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as e:
        raise FileFormatError(path, f"cannot read: {e.strerror or e}") from e
    except UnicodeDecodeError as e:
        raise FileFormatError(path, f"not UTF-8 text: {e}") from e
    return loads(text, source=os.fspath(path), base=Path(path).parent)


def loads(text: str, *, source: str = "<suite>", base: Path | None = None) -> Suite:
    """Parse and check the TOML text of a suite (``source`` names it in errors)."""
    toml = _toml()
    try:
        data = toml.loads(text)
    except toml.TOMLDecodeError as e:
        raise FileFormatError(source, f"not valid TOML: {e}") from e
    return _Checker(source, base or Path.cwd()).suite(data)


def default_suite() -> Suite:
    """The built-in suite :data:`DEFAULT_SUITE`."""
    return loads(DEFAULT_SUITE, source="<default suite>")


class _Checker:
    def __init__(self, source: str, base: Path) -> None:
        self.source = source
        self.base = base

    def fail(self, key: str, message: str) -> FileFormatError:
        return FileFormatError(self.source, message, field=key)

    def table(self, data: dict[str, Any], key: str, allowed: set[str]) -> dict[str, Any]:
        value = data.get(key, {})
        if not isinstance(value, dict):
            raise self.fail(key, f"expected a table [{key}], got {value!r}")
        for k in value:
            if k not in allowed:
                raise self.fail(
                    f"{key}.{k}", f"unknown key; expected one of {', '.join(sorted(allowed))}"
                )
        return value

    def number(self, value: Any, key: str, *, positive: bool = True) -> float:
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        if not ok or not math.isfinite(value) or (value <= 0 if positive else value < 0):
            want = "a number > 0" if positive else "a number >= 0"
            raise self.fail(key, f"expected {want}, got {value!r}")
        return float(value)

    def within(self, value: Any, key: str, lo: float, hi: float, *, open_lo: bool = False) -> float:
        """A number in ``[lo, hi]`` (``(lo, hi]`` with ``open_lo``)."""
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        if (
            not ok
            or not math.isfinite(value)
            or value > hi
            or value < lo
            or (open_lo and value == lo)
        ):
            want = f"{'(' if open_lo else '['}{lo:g}, {hi:g}]"
            raise self.fail(key, f"expected a number in {want}, got {value!r}")
        return float(value)

    def integer(self, value: Any, key: str, lo: int, hi: int | None = None) -> int:
        ok = isinstance(value, int) and not isinstance(value, bool)
        if not ok or value < lo or (hi is not None and value > hi):
            want = f"an integer >= {lo}" if hi is None else f"an integer in {lo}..{hi}"
            raise self.fail(key, f"expected {want}, got {value!r}")
        return value

    def points(self, value: Any, key: str, dims: int, what: str, least: int) -> list[list[float]]:
        """A list of at least ``least`` points of ``dims`` finite numbers each."""
        if not (isinstance(value, list) and len(value) >= least):
            raise self.fail(
                key,
                f"expected a list of at least {least} point{'s' * (least != 1)} {what}, "
                f"got {value!r}",
            )
        out = []
        for i, v in enumerate(value):
            ok = isinstance(v, list) and len(v) == dims
            ok = ok and all(
                isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
                for x in v
            )
            if not ok:
                raise self.fail(key, f"point {i}: expected {what} (finite numbers), got {v!r}")
            out.append([float(x) for x in v])
        return out

    def strings(self, value: Any, key: str) -> list[str]:
        if not (isinstance(value, list) and value and all(isinstance(v, str) for v in value)):
            raise self.fail(key, f"expected a non-empty list of strings, got {value!r}")
        if len(set(value)) != len(value):
            raise self.fail(key, f"expected distinct entries, got {value!r}")
        return value

    def suite(self, data: dict[str, Any]) -> Suite:
        for k in data:
            if k not in _TOP_KEYS:
                raise self.fail(k, f"unknown key; expected one of {', '.join(sorted(_TOP_KEYS))}")
        name = data.get("name", Path(self.source).stem)
        if not isinstance(name, str) or not name:
            raise self.fail("name", f"expected a non-empty string, got {name!r}")
        output = data.get("output", "mapbench-out")
        if not isinstance(output, str) or not output:
            raise self.fail("output", f"expected a folder name, got {output!r}")

        w = self.table(data, "worlds", _WORLD_KEYS)
        if "names" not in w:
            raise self.fail("worlds.names", "missing; expected a list of worlds or map files")
        worlds = [self.world(v) for v in self.strings(w["names"], "worlds.names")]
        resolution_m = self.number(w.get("resolution_m", 0.05), "worlds.resolution_m")

        p = self.table(data, "paradigms", _PARADIGM_KEYS)
        if "names" not in p:
            raise self.fail("paradigms.names", "missing; expected a list of paradigms")
        paradigms = self.strings(p["names"], "paradigms.names")
        for v in paradigms:
            self.paradigm(v)
        params = p.get("params", {})
        if not isinstance(params, dict):
            raise self.fail("paradigms.params", f"expected a table, got {params!r}")
        for k, v in params.items():
            if k not in paradigms:
                raise self.fail(f"paradigms.params.{k}", "not a paradigm in paradigms.names")
            if not isinstance(v, dict):
                raise self.fail(f"paradigms.params.{k}", f"expected a table, got {v!r}")

        seeds = self.seeds(data.get("seeds", 1))
        loc = self.strings(data.get("localisation", list(LOCALISATIONS)), "localisation")
        for v in loc:
            if v not in LOCALISATIONS:
                raise self.fail("localisation", f"expected 'true' or 'odometry', got {v!r}")

        defaults = _defaults()
        sim = self.sim(self.table(data, "sim", _SIM_KEYS), defaults["sim"])
        robot = self.robot(self.table(data, "robot", _ROBOT_KEYS), defaults["robot"])
        sonar = self.sonar(self.table(data, "sonar", _SONAR_KEYS), defaults["sonar"])
        if sim["waypoints"] is not None:
            for world in worlds:
                self.waypoints(world, resolution_m, robot["radius_m"], sim["waypoints"])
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
        localise = None
        if "localise" in data:
            from mapbench.localise.bench import LOCALISE_KEYS, resolve

            localise = resolve(self.table(data, "localise", LOCALISE_KEYS), self.fail)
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
            localise=localise,
        )

    def sim(self, s: dict[str, Any], defaults: dict[str, Any]) -> dict[str, Any]:
        out = dict(defaults)
        for k in ("duration_s", "speed_mps", "turn_rate_radps", "rate_hz"):
            if k in s:
                out[k] = self.number(s[k], f"sim.{k}")
        if "odometry_noise" in s:
            v = s["odometry_noise"]
            if not (isinstance(v, list) and len(v) == 4):
                raise self.fail("sim.odometry_noise", f"expected four numbers a1..a4, got {v!r}")
            out["odometry_noise"] = [
                self.number(x, "sim.odometry_noise", positive=False) for x in v
            ]
        if "waypoints" in s:
            out["waypoints"] = self.points(s["waypoints"], "sim.waypoints", 2, "[x_m, y_m]", 2)
        return out

    def robot(self, r: dict[str, Any], defaults: dict[str, Any]) -> dict[str, Any]:
        out = dict(defaults)
        if "radius_m" in r:
            out["radius_m"] = self.number(r["radius_m"], "robot.radius_m")
        if "beam_width_deg" in r:
            out["beam_width_deg"] = self.within(
                r["beam_width_deg"], "robot.beam_width_deg", 0, 180, open_lo=True
            )
        if "min_range_m" in r:
            out["min_range_m"] = self.number(r["min_range_m"], "robot.min_range_m", positive=False)
        if "max_range_m" in r:
            out["max_range_m"] = self.number(r["max_range_m"], "robot.max_range_m")
        if not out["max_range_m"] > out["min_range_m"]:
            key = "robot.max_range_m" if "max_range_m" in r else "robot.min_range_m"
            raise self.fail(
                key,
                f"expected min_range_m below max_range_m, got min_range_m "
                f"{out['min_range_m']:g} and max_range_m {out['max_range_m']:g}",
            )
        if "transducers" in r:
            out["transducers"] = self.points(
                r["transducers"], "robot.transducers", 3, "[x_m, y_m, yaw_deg]", 1
            )
        try:
            _rig(out)
        except MapbenchError as e:  # the rig's own checks; the ones above should catch all
            raise self.fail("robot", str(e)) from e
        return out

    def sonar(self, s: dict[str, Any], defaults: dict[str, Any]) -> dict[str, Any]:
        out = dict(defaults)
        if "ray_step_deg" in s:
            out["ray_step_deg"] = self.within(
                s["ray_step_deg"], "sonar.ray_step_deg", 0, 180, open_lo=True
            )
        if "critical_angle_deg" in s:
            out["critical_angle_deg"] = self.within(
                s["critical_angle_deg"], "sonar.critical_angle_deg", 0, 90
            )
        if "max_bounces" in s:
            out["max_bounces"] = self.integer(s["max_bounces"], "sonar.max_bounces", 0, 16)
        for k in ("noise_base_m", "noise_per_m"):
            if k in s:
                out[k] = self.number(s[k], f"sonar.{k}", positive=False)
        if "crosstalk_probability" in s:
            out["crosstalk_probability"] = self.within(
                s["crosstalk_probability"], "sonar.crosstalk_probability", 0, 1
            )
        if "normal_radius_cells" in s:
            out["normal_radius_cells"] = self.integer(
                s["normal_radius_cells"], "sonar.normal_radius_cells", 1
            )
        try:
            _sonar_model(out)
        except MapbenchError as e:  # the model's own checks; the ones above should catch all
            raise self.fail("sonar", str(e)) from e
        return out

    def waypoints(
        self, world: str, resolution_m: float, radius_m: float, points: list[list[float]]
    ) -> None:
        """The checks :func:`mapbench.sim.simulate` makes, at load: every waypoint is a cell the
        robot fits in, reachable from the previous one (the first from the start pose)."""
        from mapbench import worlds
        from mapbench.kernels import traversable
        from mapbench.sim.tour import path_between

        w = worlds.load(world)
        ideal = w.rasterise(resolution_m)
        trav = traversable(ideal, robot_radius_m=radius_m)
        spec = ideal.spec
        name = _stem(world)
        prev = spec.world_to_cell(*w.start[:2])
        if not (spec.contains(*prev) and trav[prev]):
            raise self.fail(
                "robot.radius_m",
                f"world {name!r}: the start pose is inside a wall or closer to one than the "
                f"robot radius {radius_m:g} m; expected a smaller radius",
            )
        for i, (x, y) in enumerate(points):
            cell = spec.world_to_cell(x, y)
            if not (spec.contains(*cell) and trav[cell]):
                raise self.fail(
                    "sim.waypoints",
                    f"point {i} ({x:g}, {y:g}): expected a free position in world {name!r} at "
                    f"least robot.radius_m = {radius_m:g} m from every wall",
                )
            try:
                path_between(trav, prev, cell)
            except MapbenchError:
                raise self.fail(
                    "sim.waypoints",
                    f"point {i} ({x:g}, {y:g}): expected a position in world {name!r} that the "
                    f"robot can drive to from the previous one, found no collision-free path",
                ) from None
            prev = cell

    def world(self, value: str) -> str:
        from mapbench import worlds

        if value.lower().endswith(worlds.MAP_SUFFIXES):
            path = self.base / value
            if not path.is_file():
                raise self.fail("worlds.names", f"map file {value!r} not found at {path}")
            # Absolute, so that the run ids (and the workers of a cluster) do not depend on the
            # folder mapbench was started in or on how the suite's path was written.
            return path.resolve().as_posix()
        if value not in worlds.names():
            raise self.fail(
                "worlds.names",
                f"unknown world {value!r}; expected one of {', '.join(worlds.names())} "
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
        except (MapbenchError, TypeError, ValueError) as e:
            raise self.fail(f"paradigms.params.{name}", str(e)) from e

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
                f"unknown paradigm {value!r}; expected one of {', '.join(builders.names())} "
                "or 'module:Class'",
            )

    def seeds(self, value: Any) -> tuple[int, ...]:
        def is_int(v: Any) -> bool:
            return isinstance(v, int) and not isinstance(v, bool)

        if is_int(value):
            if value < 1:
                raise self.fail("seeds", f"expected a count >= 1 or a list of seeds, got {value}")
            return tuple(range(value))
        if not (isinstance(value, list) and value and all(is_int(v) and v >= 0 for v in value)):
            raise self.fail(
                "seeds", f"expected a count >= 1 or a list of integers >= 0, got {value!r}"
            )
        if len(set(value)) != len(value):
            raise self.fail("seeds", f"expected distinct seeds, got {value!r}")
        return tuple(value)


def expand(suite: Suite) -> list[RunSpec]:
    """Every run of ``suite``, in suite order (world, paradigm, localisation, seed)."""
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
                        # Only when asked for, so suites without it keep their run ids.
                        **({"localise": suite.localise} if suite.localise is not None else {}),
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
