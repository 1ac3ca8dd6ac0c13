"""The localisation stage of a suite run: the ``[localise]`` table of a suite file, and the
metrics a run records from it.

A suite with a ``[localise]`` table localises on every built map (DESIGN section 12)::

    [localise]
    mode = "tracking"            # or "global"
    particles = 2000             # default 2000 tracking, 50000 global
    min_particles = 300          # KLD-sampling's floor
    model = "likelihood_field"   # or "beam"
    sigma_hit_m = 0.15           # spread of a correct reading [m]

Each run then simulates a fresh run of its world (the run's seed plus
:data:`~mapbench.localise.stage.FRESH_SEED_OFFSET`, the other settings the same; cached like
the building log), localises on the built map and on the ideal map with it (filter seed: the
run's seed), and records under ``localise`` in its metrics the errors on the map
(``ate_position_m``, ...), on the ideal (``ideal_ate_position_m``, ...) and the gap
(``gap_ate_position_m``, ...). The ideal's run is the same for every paradigm and
localisation source of one world, seed and log settings, and is computed once: the runner
caches it (:mod:`mapbench.localise.ideal_cache`). Suites without the table are unchanged (and
keep their run ids).
The runner also saves each run's position error over time, on the map and on the ideal map
(:func:`error_series`, ``runs/RUN_ID/localise.npz``, read by :func:`read_series`), which the
report draws per world (:func:`mapbench.localise.figures.world_error_figure`).
"""

from __future__ import annotations

import math
import os
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from mapbench.errors import FileFormatError, InvalidInputError, MapbenchError
from mapbench.grid import OccupancyGrid
from mapbench.localise.ideal_cache import IdealRun
from mapbench.localise.mcl import (
    MODES,
    BeamModel,
    LikelihoodField,
    Localisation,
    MclSettings,
    localise,
)
from mapbench.localise.metrics import TrajectoryErrors, localisation_gap, trajectory_errors
from mapbench.localise.stage import FRESH_SEED_OFFSET, MapLocalisation
from mapbench.logs.sensorlog import SensorLog
from mapbench.mapfiles import _npz_header

__all__ = [
    "LOCALISE_KEYS",
    "SERIES_KEYS",
    "error_series",
    "fresh_seed",
    "read_series",
    "resolve",
    "stage_metrics",
    "stage_run",
    "write_series",
]

#: The arrays of a run's error series file, each of one value per step: the time since the
#: first step [s], and the position error of the estimate on the map and on the ideal map [m].
SERIES_KEYS = ("times_s", "map_error_m", "ideal_error_m")

#: Most steps a series file may hold (a day at 10 Hz); checked before its arrays are read.
MAX_SERIES_STEPS = 864_000

#: The keys of a suite's ``[localise]`` table.
LOCALISE_KEYS = {"mode", "particles", "min_particles", "model", "sigma_hit_m"}
_MODELS = ("likelihood_field", "beam")


def fresh_seed(seed: int) -> int:
    """The seed of the fresh run a run of ``seed`` localises with."""
    return (seed + FRESH_SEED_OFFSET) % 2**63


def resolve(table: dict[str, Any], fail: Callable[[str, str], Exception]) -> dict[str, Any]:
    """The ``[localise]`` table with its defaults filled in, checked; ``fail(key, message)``
    makes the error to raise for a bad value (the suite reader's, naming the dotted key)."""
    out: dict[str, Any] = {
        "mode": table.get("mode", "tracking"),
        "model": table.get("model", "likelihood_field"),
    }
    if out["mode"] not in MODES:
        raise fail("localise.mode", f"expected one of {', '.join(MODES)}, got {out['mode']!r}")
    if out["model"] not in _MODELS:
        raise fail("localise.model", f"expected one of {', '.join(_MODELS)}, got {out['model']!r}")
    default_n = 2000 if out["mode"] == "tracking" else 50_000
    for key, default in (("particles", default_n), ("min_particles", 300)):
        v = table.get(key, default)
        if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= 10_000_000:
            raise fail(f"localise.{key}", f"expected an integer in 1..10000000, got {v!r}")
        out[key] = v
    s = table.get("sigma_hit_m", 0.15)
    if isinstance(s, bool) or not isinstance(s, (int, float)) or not (math.isfinite(s) and s > 0):
        raise fail("localise.sigma_hit_m", f"expected a number > 0, got {s!r}")
    out["sigma_hit_m"] = float(s)
    return dict(sorted(out.items()))


def stage_metrics(
    grid: OccupancyGrid, ideal: OccupancyGrid, log: SensorLog, table: dict[str, Any], seed: int
) -> dict[str, Any]:
    """Localises with ``log`` on ``grid`` and ``ideal`` as a resolved ``[localise]`` table
    says; the flat metrics of the map, the ideal (``ideal_``) and the gap (``gap_``)."""
    return stage_run(grid, ideal, log, table, seed)[0]


def stage_run(
    grid: OccupancyGrid,
    ideal: OccupancyGrid,
    log: SensorLog,
    table: dict[str, Any],
    seed: int,
    *,
    ideal_cache: Callable[[Callable[[], IdealRun]], IdealRun] | None = None,
) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """As :func:`stage_metrics`, and the run's :func:`error_series` beside the metrics.

    ``ideal_cache(compute)``, when given, returns the ideal's run (its errors and error
    series, :class:`~mapbench.localise.ideal_cache.IdealRun`), calling ``compute()`` only when
    it does not hold it (the runner's, :func:`~mapbench.localise.ideal_cache.cached_ideal`):
    the same metrics and series as without it, as the ideal's run depends only on the ideal
    map, ``log``, ``table`` and ``seed``.
    """
    try:
        settings = MclSettings(
            mode=table["mode"], particles=table["particles"], min_particles=table["min_particles"]
        )
        cls = LikelihoodField if table["model"] == "likelihood_field" else BeamModel
        model = cls(sigma_hit_m=table["sigma_hit_m"])
    except KeyError as e:
        raise MapbenchError(f"the localise settings lack {e}") from None
    if log.true_poses is None:
        raise InvalidInputError("the log to localise with has no true poses to score against")
    truth = log.true_poses

    def run_on(g: OccupancyGrid) -> tuple[Localisation, TrajectoryErrors]:
        # As evaluate_map does, one map at a time.
        r = localise(g, log, settings=settings, model=model, seed=seed)
        return r, trajectory_errors(r.times_s, r.estimates, truth)

    built, built_errors = run_on(grid)

    def compute_ideal() -> IdealRun:
        r, errors = run_on(ideal)
        return IdealRun(errors, _position_error(r))

    ideal_run = compute_ideal() if ideal_cache is None else ideal_cache(compute_ideal)
    out: dict[str, Any] = dict(built_errors.to_dict())
    out.update({f"ideal_{k}": v for k, v in ideal_run.errors.to_dict().items()})
    out.update({f"gap_{k}": v for k, v in localisation_gap(built_errors, ideal_run.errors).items()})
    series = {
        "times_s": (built.times_s - built.times_s[0]).astype(np.float32),
        "map_error_m": _position_error(built),
        "ideal_error_m": np.asarray(ideal_run.error_m, np.float32),
    }
    return out, series


def _position_error(run: Localisation) -> np.ndarray:
    """The distance between estimate and true position after each step (float32)."""
    if run.true_poses is None:
        raise MapbenchError("the localisation has no true poses to measure the error against")
    return np.hypot(*(run.estimates[:, :2] - run.true_poses[:, :2]).T).astype(np.float32)


def error_series(result: MapLocalisation) -> dict[str, np.ndarray]:
    """The position error over time of a map's localisation stage: :data:`SERIES_KEYS`, the
    time since the first step and the distance between estimate and true position after each
    step, on the map and on the ideal map (float32)."""
    return {
        "times_s": (result.built.times_s - result.built.times_s[0]).astype(np.float32),
        "map_error_m": _position_error(result.built),
        "ideal_error_m": _position_error(result.ideal),
    }


def write_series(path: str | os.PathLike[str], series: dict[str, np.ndarray]) -> None:
    """Writes an :func:`error_series` to ``path`` (an uncompressed ``.npz``, whatever the
    name)."""
    with open(path, "wb") as f:
        np.savez(f, **{k: np.asarray(series[k], np.float32) for k in SERIES_KEYS})


def read_series(path: str | os.PathLike[str]) -> dict[str, np.ndarray]:
    """The series :func:`write_series` wrote, checked: the three arrays of
    :data:`SERIES_KEYS`, one-dimensional float32 of one length (at most
    :data:`MAX_SERIES_STEPS`), finite and >= 0, times non-decreasing.

    Raises
    ------
    FileFormatError
        Naming the file and the array, for anything else.
    """
    where = os.fspath(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in SERIES_KEYS if k not in z.files]
            if missing:
                raise FileFormatError(where, f"missing array {missing[0]!r}", field=missing[0])
            out = {}
            for k in SERIES_KEYS:
                shape, dtype = _npz_header(z, Path(where), k)
                if dtype != np.float32 or len(shape) != 1 or shape[0] > MAX_SERIES_STEPS:
                    raise FileFormatError(
                        where,
                        f"expected a float32 vector of at most {MAX_SERIES_STEPS} values, got "
                        f"{dtype} of shape {shape}",
                        field=k,
                    )
                out[k] = z[k]
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as e:
        raise FileFormatError(where, f"not an error series: {e}") from None
    n = len(out["times_s"])
    for k, v in out.items():
        if len(v) != n:
            raise FileFormatError(where, f"{len(v)} values, times_s has {n}", field=k)
        if not (np.isfinite(v).all() and (v >= 0).all()):
            raise FileFormatError(where, "values must be finite and >= 0", field=k)
    if (np.diff(out["times_s"]) < 0).any():
        raise FileFormatError(where, "times must not decrease", field="times_s")
    return out
