"""The stages after map building that a suite can turn on, one table each (DESIGN section
2): ``[localise]`` (:mod:`mapbench.localise.bench`) and ``[pursuit]``
(:mod:`mapbench.pursuit.bench`).

A stage is resolved from its table once, when the suite is read (defaults filled in, values
checked; the result goes into each run's config under the stage's name, only when the table
is there, so suites without it keep their run ids), and run after scoring on the built map
and the ideal map; its flat metrics go into the run's metrics under its name, its time into
the run's timings.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = ["STAGES", "Stage", "StageContext"]


@dataclass(frozen=True)
class StageContext:
    """What a stage gets to run on: the built map, the ideal, the run's resolved config, a
    way to get the log of another simulated run of the same world (``fresh_log(seed)``,
    cached like the building log) and a way to keep an artifact beside the run's row
    (``publish``)."""

    grid: Any
    ideal: Any
    config: dict[str, Any]
    fresh_log: Callable[[int], Any]
    #: ``publish(name, write)`` writes an artifact of the run into its folder
    #: (``runs/RUN_ID/name``) atomically: ``write(path)`` writes a temporary file first.
    publish: Callable[[str, Callable[[Any], None]], None] = lambda name, write: None
    #: ``fresh_log_id(seed)``: the name of that log's cache file (one name, one log), and
    #: ``cache_folder``, where a stage may cache what the runs sharing a log share (the output
    #: folder's ``worlds/``); without them a stage computes everything itself.
    fresh_log_id: Callable[[int], str] | None = None
    cache_folder: Path | None = None


@dataclass(frozen=True)
class Stage:
    """A stage: its table's ``name`` (also its key in configs and metrics) and ``keys``, how
    its table is resolved (``resolve(table, fail, defaults)``, ``defaults`` holding the
    suite's ``robot`` and ``sim`` tables) and how a run runs it (``run(ctx)`` -> flat
    metrics)."""

    name: str
    keys: Callable[[], set[str]]
    resolve: Callable[[dict[str, Any], Callable[[str, str], Exception], dict[str, Any]], Any]
    run: Callable[[StageContext], dict[str, Any]]


def _localise_keys() -> set[str]:
    from mapbench.localise.bench import LOCALISE_KEYS

    return set(LOCALISE_KEYS)


def _localise_resolve(table: dict[str, Any], fail: Any, defaults: dict[str, Any]) -> Any:
    from mapbench.localise.bench import resolve

    return resolve(table, fail)


def _localise_run(ctx: StageContext) -> dict[str, Any]:
    from mapbench.localise.bench import fresh_seed, stage_run, write_series
    from mapbench.localise.ideal_cache import cached_ideal, ideal_key

    cfg = ctx.config
    seed = fresh_seed(cfg["seed"])
    log = ctx.fresh_log(seed)
    cache = None
    if ctx.fresh_log_id is not None and ctx.cache_folder is not None:
        # The ideal's run is the same for every paradigm of this world, seed and log settings.
        key = ideal_key(ctx.fresh_log_id(seed), cfg["localise"], cfg["seed"])
        folder = ctx.cache_folder

        def cache(compute: Any) -> Any:
            return cached_ideal(folder, key, log.steps, compute)[0]

    metrics, series = stage_run(
        ctx.grid, ctx.ideal, log, cfg["localise"], cfg["seed"], ideal_cache=cache
    )
    # The error over time, for the report's figure of each world.
    ctx.publish("localise.npz", lambda path: write_series(path, series))
    return metrics


def _pursuit_keys() -> set[str]:
    from mapbench.pursuit.bench import PURSUIT_KEYS

    return set(PURSUIT_KEYS)


def _pursuit_resolve(table: dict[str, Any], fail: Any, defaults: dict[str, Any]) -> Any:
    from mapbench.pursuit.bench import resolve

    return resolve(table, fail, defaults)


def _pursuit_run(ctx: StageContext) -> dict[str, Any]:
    from mapbench.pursuit.bench import stage_metrics

    return stage_metrics(ctx.grid, ctx.ideal, ctx.config["pursuit"], ctx.config["seed"])


#: The stages, in the order a run runs them.
STAGES: tuple[Stage, ...] = (
    Stage("localise", _localise_keys, _localise_resolve, _localise_run),
    Stage("pursuit", _pursuit_keys, _pursuit_resolve, _pursuit_run),
)
