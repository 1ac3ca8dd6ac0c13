"""Benchmark suites: a TOML file of worlds x paradigms x seeds x localisation x settings,
checked when it is loaded, and its expansion into runs.

A suite file::

    name = "tiny"
    output = "mapbench-out"            # folder of results.sqlite and report/ (default)
    seeds = 2                          # or a list: [0, 7, 11]
    localisation = ["true", "odometry"]

    [worlds]
    names = ["star", "maps/lab.yaml"]  # built-in names or map files (relative to this file)
    resolution_m = 0.05                # [m] ideal map, simulation and built maps

    [paradigms]
    names = ["konolige", "konolige+lfp", "mypkg.builders:MyBuilder"]
    [paradigms.params."konolige+lfp"]  # optional, per paradigm
    min_segment_m = 0.5

    [sim]
    duration_s = 60.0                  # [s] robot time (default: one tour of the world)
    odometry_noise = [0.002, 0.001, 0.002, 0.0005]   # a1, a2, a3, a4

    [metrics]
    robot_radius_m = 0.26
    detect_range_m = 5.0
    min_branch_m = 0.5

Every mistake raises :class:`~mapbench.errors.FileFormatError` naming the key and what was
expected.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mapbench.errors import FileFormatError, MapbenchError

__all__ = ["DEFAULT_SUITE", "RunSpec", "Suite", "default_suite", "expand", "load", "loads"]

LOCALISATIONS = ("true", "odometry")

#: The paper's experiment: every built-in world (star first), the three paradigms with and
#: without linear feature prediction, 5 seeds, true pose and odometry. The robot time per run
#: is cut to 60 s so that the 360 runs finish in minutes on 2 cores rather than hours.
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
duration_s = 60.0
"""

_TOP_KEYS = {"name", "output", "worlds", "paradigms", "seeds", "localisation", "sim", "metrics"}
_WORLD_KEYS = {"names", "resolution_m"}
_PARADIGM_KEYS = {"names", "params"}
_SIM_KEYS = {"duration_s", "odometry_noise"}
_METRIC_KEYS = {"robot_radius_m", "detect_range_m", "min_branch_m"}


@dataclass(frozen=True)
class RunSpec:
    """One run: simulate ``world`` with ``seed``, build with ``paradigm``, score.

    ``config`` is the fully resolved configuration; ``run_id`` the first 16 hex digits of the
    SHA-256 of its canonical JSON, so the same run has the same id in every suite and session.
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
        """The simulation cache key: the runs sharing it share one simulated log."""
        c = self.config
        sim = {"world": c["world"], "seed": c["seed"], "resolution_m": c["resolution_m"]}
        sim.update(c["sim"])
        return _digest(sim)[:8]


@dataclass(frozen=True)
class Suite:
    """A loaded, checked suite; see the module docstring for the file's keys."""

    name: str
    output: Path
    worlds: tuple[str, ...]
    resolution_m: float
    paradigms: tuple[str, ...]
    params: dict[str, dict[str, Any]] = field(hash=False)
    seeds: tuple[int, ...]
    localisation: tuple[str, ...]
    duration_s: float | None
    odometry_noise: tuple[float, float, float, float] | None
    metrics: dict[str, float] = field(hash=False)
    source: str = "<default suite>"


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
    """Read and check a suite file; map files are found relative to the file's folder."""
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

        s = self.table(data, "sim", _SIM_KEYS)
        duration_s = None
        if "duration_s" in s:
            duration_s = self.number(s["duration_s"], "sim.duration_s")
        noise = None
        if "odometry_noise" in s:
            v = s["odometry_noise"]
            if not (isinstance(v, list) and len(v) == 4):
                raise self.fail("sim.odometry_noise", f"expected four numbers a1..a4, got {v!r}")
            noise = tuple(self.number(x, "sim.odometry_noise", positive=False) for x in v)

        m = self.table(data, "metrics", _METRIC_KEYS)
        metrics = {k: self.number(v, f"metrics.{k}") for k, v in sorted(m.items())}
        return Suite(
            name=name,
            output=Path(output),
            worlds=tuple(worlds),
            resolution_m=resolution_m,
            paradigms=tuple(paradigms),
            params={k: dict(v) for k, v in params.items()},
            seeds=seeds,
            localisation=tuple(loc),
            duration_s=duration_s,
            odometry_noise=noise,  # type: ignore[arg-type]
            metrics=metrics,
            source=self.source,
        )

    def world(self, value: str) -> str:
        from mapbench import worlds

        if value.lower().endswith(worlds.MAP_SUFFIXES):
            path = self.base / value
            if not path.is_file():
                raise self.fail("worlds.names", f"map file {value!r} not found at {path}")
            return path.as_posix()
        if value not in worlds.names():
            raise self.fail(
                "worlds.names",
                f"unknown world {value!r}; expected one of {', '.join(worlds.names())} "
                f"or a map file ending in {', '.join(worlds.MAP_SUFFIXES)}",
            )
        return value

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
    sim: dict[str, Any] = {
        "duration_s": suite.duration_s,
        "odometry_noise": None if suite.odometry_noise is None else list(suite.odometry_noise),
    }
    runs = []
    for world in suite.worlds:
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
                        "sim": sim,
                        "metrics": suite.metrics,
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
