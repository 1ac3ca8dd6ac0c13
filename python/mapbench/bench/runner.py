"""Running a suite: simulate (cached per world, seed and simulation settings), build, score,
record; in a local process pool, or inline with ``jobs=1``.

Workers only compute and write artefact files (under temporary names, then
:func:`os.replace`, so a file is either whole or absent); the parent alone writes the
database, one transaction per finished run. Every run builds from the log as read back from
the cache file and every random draw is seeded, so the rows do not depend on ``jobs``.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import uuid
import warnings
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import replace
from functools import lru_cache
from pathlib import Path
from time import perf_counter
from typing import Any

from mapbench.bench.store import Store, make_row, scalar_metrics
from mapbench.bench.suite import RunSpec, Suite, expand, simulation_arguments, world_key
from mapbench.errors import InvalidInputError, MapbenchError

__all__ = ["execute", "run_suite"]

_BLAS_THREAD_VARS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")

#: ``progress(done, failed, total)`` over the runs this call executes.
Progress = Callable[[int, int, int], None]


def _tmp_beside(path: Path) -> Path:
    # Same folder (os.replace must not cross file systems) and the same ending (the writers
    # pick the format from it); a unique name per writer.
    return path.with_name(f".tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}-{path.name}")


def _publish(path: Path, write: Callable[[Path], None]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _tmp_beside(path)
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def log_path(folder: Path, spec: RunSpec) -> Path:
    return folder / "logs" / f"{world_key(spec.world)}-{spec.seed}-{spec.log_key}.log.gz"


def ideal_path(folder: Path, world: str, resolution_m: float) -> Path:
    return folder / "worlds" / f"{world_key(world)}-{resolution_m:g}.npz"


@lru_cache(maxsize=8)
def _ideal(world: str, resolution_m: float) -> Any:
    from mapbench import worlds

    return worlds.ideal_map(world, resolution_m)


def _log(folder: Path, spec: RunSpec) -> Any:
    from mapbench.logs.carmen import read_carmen, write_carmen
    from mapbench.sim import simulate

    path = log_path(folder, spec)
    if not path.is_file():
        # World, seed, resolution, rig, sonar model, speeds, waypoints, odometry noise: the
        # settings spec.log_key hashes, so the cached log is the one these settings give.
        log = simulate(**simulation_arguments(spec.config))
        _publish(path, lambda tmp: write_carmen(log, tmp))
    return read_carmen(path)


def execute(spec: RunSpec, folder: str | os.PathLike[str]) -> dict[str, Any]:
    """Carry out one run and return its row (not yet recorded); never raises for a failing
    run: the row then has status ``failed`` and the error message."""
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
        # A figure undefined for this map is NaN, stored as null and counted apart in the
        # tables; its warning is the expected answer here, not a failure of the run.
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", MetricWarning)
            result = score(ideal, grid, **cfg["metrics"])
        timings["score"] = perf_counter() - t0
        metrics = scalar_metrics(result.to_dict())
        if cfg.get("localise") is not None:
            from mapbench.localise.bench import fresh_seed, stage_metrics

            t0 = perf_counter()
            fresh = {**cfg, "seed": fresh_seed(cfg["seed"])}
            log = _log(out, replace(spec, seed=fresh["seed"], config_json=json.dumps(fresh)))
            metrics["localise"] = stage_metrics(grid, ideal, log, cfg["localise"], cfg["seed"])
            timings["localise"] = perf_counter() - t0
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
        Worker processes (default :func:`os.cpu_count`); 1 runs inline in this process.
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
    with Store(folder) as store:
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
        if scheduler is not None or dask_local is not None:
            _dask(runs, folder, scheduler, dask_local, finished)
        elif jobs == 1 or len(runs) <= 1:
            for r in runs:
                finished(execute(r, folder))
        else:
            _pool(runs, folder, jobs, finished)
        return store.path


def _pool(
    runs: list[RunSpec], folder: Path, jobs: int, finished: Callable[[dict[str, Any]], None]
) -> None:
    """The runs in a pool of ``jobs`` spawned processes. When a worker process dies (killed,
    out of memory, a crash in native code), the pool breaks and every unfinished run fails
    with it; those runs are then done again each in a process of its own (``jobs`` at a time),
    so that the run that kills its process is recorded as failed and the rest finish."""
    context = multiprocessing.get_context("spawn")
    left = _pool_until_broken(runs, folder, jobs, finished, context)
    if left:
        _isolated(left, folder, jobs, finished, context)


def _pool_until_broken(
    runs: list[RunSpec],
    folder: Path,
    jobs: int,
    finished: Callable[[dict[str, Any]], None],
    context: Any,
) -> list[RunSpec]:
    """The runs in one pool; returns those it did not finish because the pool broke."""
    ex = ProcessPoolExecutor(max_workers=min(jobs, len(runs)), mp_context=context)
    done: set[str] = set()
    try:
        futures = {ex.submit(execute, r, folder): r for r in runs}
        for f in as_completed(futures):
            try:
                row = f.result()
            except BrokenProcessPool:
                continue
            finished(row)
            done.add(futures[f].run_id)
    finally:
        ex.shutdown(wait=True, cancel_futures=True)
    return [r for r in runs if r.run_id not in done]


def _died(spec: RunSpec, error: str) -> dict[str, Any]:
    """The failed row of a run whose worker died."""
    return _row(spec, error, None, {})


def _alone(spec: RunSpec, folder: Path, context: Any) -> dict[str, Any]:
    """One run in a process of its own: its row, or a failed row when the process died."""
    with ProcessPoolExecutor(max_workers=1, mp_context=context) as ex:
        try:
            return ex.submit(execute, spec, folder).result()
        except BrokenProcessPool as e:
            return _died(
                spec,
                f"the worker process died during this run (killed, out of memory or crashed): {e}",
            )


def _isolated(
    runs: list[RunSpec],
    folder: Path,
    jobs: int,
    finished: Callable[[dict[str, Any]], None],
    context: Any,
) -> None:
    # Threads only wait on the processes; rows are recorded here, in the calling thread (the
    # database connection belongs to it).
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=min(jobs, len(runs))) as threads:
        futures = [threads.submit(_alone, r, folder, context) for r in runs]
        for f in as_completed(futures):
            finished(f.result())


def _dask(
    runs: list[RunSpec],
    folder: Path,
    scheduler: str | None,
    dask_local: int | None,
    finished: Callable[[dict[str, Any]], None],
) -> None:
    import asyncio
    import gc

    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise MapbenchError(
            "the Dask executor needs dask.distributed (pip install 'dask[distributed]')"
        ) from None
    if not runs:
        return
    if scheduler is not None:
        # The connect timeout is Dask's own setting (distributed.comm.timeouts.connect, 30 s
        # by default; DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT=5s in the environment).
        try:
            client = Client(scheduler)
        except (OSError, TimeoutError, asyncio.TimeoutError, ValueError) as e:
            # OSError: refused, unresolvable or timed out (distributed raises OSError("Timed
            # out trying to connect ...") from the last CommClosedError, an OSError too);
            # asyncio.TimeoutError (the builtin TimeoutError since 3.11): no handshake reply;
            # ValueError: a malformed address (unknown scheme, missing or non-numeric port).
            #
            # The half-built Client is left to the garbage collector, and its __del__ takes the
            # lock that every Client holds while it starts its event loop (distributed's
            # LoopRunner): collected while the next Client starts, the process deadlocks. So
            # free it here: drop the tracebacks that hold its frames, and collect now.
            seen: set[int] = set()
            link: BaseException | None = e
            while link is not None and id(link) not in seen:
                seen.add(id(link))
                link.__traceback__ = None
                link = link.__cause__ or link.__context__
            gc.collect()
            raise MapbenchError(f"cannot reach the Dask scheduler at {scheduler}: {e}") from e
        cluster = None
    else:
        import dask

        # Dask's nanny caps BLAS at one thread per worker; numpy's float64 dot product sums in
        # an order that depends on the BLAS thread count, so the map score would differ from a
        # local run in the last bits. Local workers keep this process's BLAS settings instead.
        environ = {
            k: v
            for k, v in dask.config.get("distributed.nanny.pre-spawn-environ", {}).items()
            if k not in _BLAS_THREAD_VARS
        }
        environ.update({k: os.environ[k] for k in _BLAS_THREAD_VARS if k in os.environ})
        with dask.config.set({"distributed.nanny.pre-spawn-environ": environ}):
            cluster = LocalCluster(
                n_workers=dask_local, threads_per_worker=1, processes=True, dashboard_address=None
            )
        client = Client(cluster)
    try:
        # pure=False: every run is submitted once; its key must not be shared with a
        # cached result from another client.
        futures = {client.submit(execute, r, str(folder), pure=False): r for r in runs}
        for f in as_completed(futures):
            try:
                row = f.result()
            except Exception as e:
                # execute() returns a failed row for anything a run raises; what arrives here
                # is Dask's own: a worker that died on this run more often than the
                # scheduler allows (KilledWorker), a lost connection. Recorded, and the
                # suite goes on.
                row = _died(
                    futures[f], f"the Dask worker failed on this run: {type(e).__name__}: {e}"
                )
            finished(row)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
