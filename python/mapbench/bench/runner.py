"""Running a suite: simulate (cached per world, seed and simulation settings), build, score,
record; in ``jobs`` local child processes or on a Dask cluster (:mod:`mapbench.bench.executors`).

The crash-safety contract:

- Workers only compute and write artefact files (under temporary names, then
  :func:`os.replace`, so a file is either whole or absent); the parent alone writes the
  database, one transaction per finished run, so a killed sweep loses no finished run and
  resumes by skipping the runs recorded ``ok``. An ``ok`` row is final: a later failed attempt
  of the same run never replaces it.
- Every run builds from the log as read back from the cache file and every random draw is
  seeded, so the rows do not depend on ``jobs`` or the executor.
- Every run executes in a child process, with ``jobs=1`` too: a run that raises (any
  exception, ``SystemExit``, ``KeyboardInterrupt``), ends its process (``os._exit``, a
  segfault, the out-of-memory killer) or outlives ``run.timeout_s`` of its suite is recorded
  as failed with what happened, and the suite goes on. Children exit when the runner does.
- One runner holds an output folder at a time (:func:`~mapbench.bench.store.folder_lock`): a
  second one fails at once, naming the holder.
- A database that cannot be written (a full disk, a read-only folder) stops the suite with one
  :class:`~mapbench.errors.MapbenchError`; the rows recorded before it are kept.
"""

from __future__ import annotations

import json
import os
import warnings
from collections.abc import Callable
from dataclasses import replace
from functools import lru_cache
from pathlib import Path
from time import perf_counter
from typing import Any

from mapbench.bench.store import Store, folder_lock, make_row, scalar_metrics
from mapbench.bench.suite import RunSpec, Suite, expand, simulation_arguments, world_key
from mapbench.errors import InvalidInputError
from mapbench.filecache import write_atomically

__all__ = ["execute", "run_suite"]

#: ``progress(done, failed, total)`` over the runs this call executes.
Progress = Callable[[int, int, int], None]


# Same folder (os.replace must not cross file systems) and the same ending (the writers pick
# the format from it); a unique name per writer.
_publish = write_atomically


def log_path(folder: Path, spec: RunSpec) -> Path:
    return folder / "logs" / f"{world_key(spec.world)}-{spec.seed}-{spec.log_key}.log.gz"


def ideal_path(folder: Path, world: str, resolution_m: float) -> Path:
    return folder / "worlds" / f"{world_key(world)}-{resolution_m:g}.npz"


@lru_cache(maxsize=8)
def _ideal(world: str, resolution_m: float) -> Any:
    from mapbench import worlds

    return worlds.ideal_map(world, resolution_m)


def _log(folder: Path, spec: RunSpec) -> Any:
    from mapbench.logs.carmen import write_carmen
    from mapbench.sim import simulate

    path = log_path(folder, spec)
    if not path.is_file():
        # World, seed, resolution, rig, sonar model, speeds, waypoints, odometry noise: the
        # settings spec.log_key hashes, so the cached log is the one these settings give.
        log = simulate(**simulation_arguments(spec.config))
        _publish(path, lambda tmp: write_carmen(log, tmp))
    stat = path.stat()
    return _read_log(str(path), stat.st_size, stat.st_mtime_ns)


@lru_cache(maxsize=4)
def _read_log(path: str, size: int, mtime_ns: int) -> Any:
    """The log file at ``path`` as every run reads it (``read_carmen``), kept for the next runs
    of the same log in this process: the runs of a suite that share a world and seed (its
    paradigms and localisations) read one log, and parsing its text was a tenth of a 10 Hz
    run. A :class:`~mapbench.logs.SensorLog` is immutable (read-only arrays), so the runs can
    share it; the file's size and modification time are part of the key, so a file written
    anew is read anew."""
    from mapbench.logs.carmen import read_carmen

    del size, mtime_ns  # in the cache's key only
    return read_carmen(path)


def execute(spec: RunSpec, folder: str | os.PathLike[str]) -> dict[str, Any]:
    """Carry out one run in this process and return its row (not yet recorded); never raises
    an :class:`Exception` for a failing run: the row then has status ``failed`` and the error
    message. (:func:`run_suite` calls this in a child process, which also turns a
    ``SystemExit``, a ``KeyboardInterrupt``, a crash and a timeout into a failed row.)"""
    from mapbench.bench.prepared import cached_analysis
    from mapbench.builders import build_map
    from mapbench.metrics import MetricWarning, score

    out = Path(folder)
    cfg = spec.config
    timings: dict[str, float] = {}
    metrics = None
    error = None
    try:
        t0 = perf_counter()
        log = _log(out, spec)
        timings["simulate"] = perf_counter() - t0
        ideal = _ideal(cfg["world"], cfg["resolution_m"])
        ideal_file = ideal_path(out, cfg["world"], cfg["resolution_m"])
        if not ideal_file.is_file():
            _publish(ideal_file, ideal.write)
        t0 = perf_counter()
        grid = build_map(
            log,
            cfg["paradigm"],
            resolution_m=cfg["resolution_m"],
            pose=cfg["localisation"],
            params=cfg["params"],
        )
        timings["build"] = perf_counter() - t0
        _publish(out / "runs" / spec.run_id / "map.npz", grid.write)
        t0 = perf_counter()
        # The ideal's part of the score, once per world and metric settings (bench/prepared.py).
        analysis, _ = cached_analysis(ideal, ideal_file, cfg["metrics"])
        timings["prepare"] = perf_counter() - t0
        t0 = perf_counter()
        # A figure undefined for this map is NaN, stored as null and counted apart in the
        # tables; its warning is the expected answer here, not a failure of the run.
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", MetricWarning)
            result = score(analysis, grid, **cfg["metrics"])
        timings["score"] = perf_counter() - t0
        metrics = scalar_metrics(result.to_dict())
        from mapbench.bench.stages import STAGES, StageContext

        def fresh_spec(seed: int) -> RunSpec:
            fresh = {**cfg, "seed": seed}
            return replace(spec, seed=seed, config_json=json.dumps(fresh))

        def fresh_log(seed: int) -> Any:
            return _log(out, fresh_spec(seed))

        def publish(name: str, write: Callable[[Path], None]) -> None:
            _publish(out / "runs" / spec.run_id / name, write)

        ctx = StageContext(
            grid,
            ideal,
            cfg,
            fresh_log,
            publish,
            fresh_log_id=lambda seed: log_path(out, fresh_spec(seed)).name,
            cache_folder=out / "worlds",
        )
        for stage in STAGES:
            if cfg.get(stage.name) is not None:
                t0 = perf_counter()
                metrics[stage.name] = stage.run(ctx)
                timings[stage.name] = perf_counter() - t0
    except Exception as e:
        error = f"{type(e).__name__}: {e}"
    return _row(spec, error, metrics, timings)


def _row(
    spec: RunSpec,
    error: str | None,
    metrics: dict[str, Any] | None,
    timings: dict[str, float],
) -> dict[str, Any]:
    """The row of ``spec``: ``failed`` with ``error`` when there is one, else ``ok``."""
    return make_row(
        run_id=spec.run_id,
        world=spec.world,
        paradigm=spec.paradigm,
        seed=spec.seed,
        localisation=spec.localisation,
        config_json=spec.config_json,
        status="failed" if error else "ok",
        error=error,
        metrics=metrics,
        timings=timings,
    )


def run_suite(
    suite: Suite,
    *,
    jobs: int | None = None,
    output: str | os.PathLike[str] | None = None,
    progress: Progress | None = None,
    scheduler: str | None = None,
    dask_local: int | None = None,
) -> Path:
    """Run every run of ``suite`` not yet recorded as ``ok`` in its output folder and return
    the path of the results database.

    Parameters
    ----------
    suite : Suite
    jobs : int, optional
        Child processes that carry out the runs, at most ``jobs`` at a time (default
        :func:`os.cpu_count`); each run has ``suite.run["timeout_s"]`` of wall clock.
    output : path-like, optional
        The output folder (default ``suite.output``).
    progress : callable(done, failed, total), optional
        Called after each finished run, counting the runs this call executes.
    scheduler : str, optional
        Run on an existing Dask cluster, e.g. ``"tcp://host:8786"`` (``jobs`` is then
        ignored). The workers write the artefacts, so the output folder must be on a file
        system they share with this process.
    dask_local : int, optional
        Run on a Dask ``LocalCluster`` of this many single-threaded worker processes.

    Raises
    ------
    MapbenchError
        Another runner holds the output folder, or the folder or its database cannot be
        written (the rows recorded before stay).
    """
    if jobs is None:
        jobs = os.cpu_count() or 1
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise InvalidInputError(f"jobs must be an integer >= 1, got {jobs!r}")
    if scheduler is not None and dask_local is not None:
        raise InvalidInputError("give a Dask scheduler address or dask_local, not both")
    if dask_local is not None and (
        isinstance(dask_local, bool) or not isinstance(dask_local, int) or dask_local < 1
    ):
        raise InvalidInputError(f"dask_local must be an integer >= 1, got {dask_local!r}")
    # Absolute, so that workers with another working folder write to the same place.
    folder = Path(suite.output if output is None else output).resolve()
    timeout_s = suite.run["timeout_s"]
    with folder_lock(folder), Store(folder) as store:
        done = store.done_ids()
        runs = [r for r in expand(suite) if r.run_id not in done]
        # Runs sharing a log one after the other: the cache is mostly hit, not raced.
        first = {}
        for r in runs:
            first.setdefault(r.log_key, len(first))
        runs.sort(key=lambda r: first[r.log_key])
        counts = [0, 0]

        def finished(row: dict[str, Any]) -> None:
            store.record(row)
            counts[0] += 1
            counts[1] += row["status"] == "failed"
            if progress is not None:
                progress(counts[0], counts[1], len(runs))

        if progress is not None:
            progress(0, 0, len(runs))
        from mapbench.bench import executors

        if scheduler is not None or dask_local is not None:
            executors.run_dask(runs, folder, scheduler, dask_local, timeout_s, finished)
        else:
            executors.run_local(runs, folder, jobs, timeout_s, finished)
        return store.path
