"""The localisation stage: a map is localised on with a fresh run of its world, and so is the
ideal map; the difference is the map's localisation gap."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from mapbench.errors import InvalidInputError, MapbenchError
from mapbench.grid import OccupancyGrid
from mapbench.localise.mcl import BeamModel, LikelihoodField, Localisation, MclSettings, localise
from mapbench.localise.metrics import TrajectoryErrors, localisation_gap, trajectory_errors
from mapbench.logs.sensorlog import SensorLog
from mapbench.sim.robot import OdometryNoise

if TYPE_CHECKING:
    from mapbench.sim import SonarModel

__all__ = [
    "MapLocalisation",
    "evaluate_map",
    "fresh_log",
    "recorded_materials",
    "recorded_sonar",
]

#: Added to a log's seed for the fresh run to localise with, so that the map built from the
#: run of seed s is localised with the run of seed s + FRESH_SEED_OFFSET, not its own log, nor
#: the log of the map of seed s + 1 in the same suite.
FRESH_SEED_OFFSET = 1_000_003


def fresh_log(
    log: SensorLog,
    *,
    seed: int | None = None,
    world: Any = None,
    sonar: SonarModel | None = None,
    materials: dict[str, Any] | None = None,
) -> SensorLog:
    """A second simulated run of the world ``log`` was simulated in, with another seed (so
    another tour, readings and odometry), the same rig and the recorded settings: resolution,
    speed, rate, odometry noise, the sonar model (surface, critical angle, ...) and the world's
    sonar materials, as :func:`mapbench.sim.simulate` records them in ``meta["sonar"]`` and
    ``meta["materials"]``. The returned log's meta records the ones it was simulated with.

    Parameters
    ----------
    log : SensorLog
        A log written by :func:`mapbench.sim.simulate` (its ``meta`` names the world and seed).
    seed : int, optional
        Default the log's seed plus :data:`FRESH_SEED_OFFSET`.
    world : str or World or MapWorld, optional
        The world to simulate in, when the log's ``meta["world"]`` does not load (a map file
        world moved elsewhere, say).
    sonar : SonarModel, optional
        Default the model the log records (``meta["sonar"]``); the model's defaults for a log
        that records none (one written before mapbench recorded it).
    materials : dict, optional
        Materials of the world's walls and surfaces, as
        :meth:`mapbench.worlds.World.with_materials` takes them, over those the log records
        (``meta["materials"]``); default those.

    Raises
    ------
    MapbenchError
        The log names no world or seed and none is given, or its recorded sonar settings or
        materials are not valid (naming the meta entry).
    """
    from mapbench import worlds
    from mapbench.sim import simulate

    meta = log.meta
    if world is None:
        world = meta.get("world")
        if not isinstance(world, str):
            raise MapbenchError(
                "the log does not name the world it was simulated in (meta 'world'); "
                "give the world, or a log to localise with"
            )
    if seed is None:
        base = meta.get("seed")
        if not isinstance(base, int):
            raise MapbenchError("the log does not record its seed (meta 'seed'); give a seed")
        seed = (base + FRESH_SEED_OFFSET) % 2**63
    if sonar is None:
        sonar = recorded_sonar(log)
    given = {**recorded_materials(log), **(materials or {})}
    if given:
        w = worlds.load(world) if isinstance(world, str) else world
        if not hasattr(w, "with_materials"):
            raise MapbenchError(
                f"world {w.name!r} is a map file's: its walls take the sonar's surface, not "
                "materials"
            )
        world = w.with_materials(given)
    noise = meta.get("odometry_noise")
    kwargs: dict[str, Any] = {}
    for key in ("resolution_m", "speed_mps", "rate_hz"):
        if isinstance(meta.get(key), (int, float)):
            kwargs[key] = float(meta[key])
    return simulate(
        world,
        rig=log.rig,
        seed=seed,
        odometry_noise=OdometryNoise.parse(noise) if isinstance(noise, str) else None,
        sonar=sonar,
        **kwargs,
    )


def recorded_sonar(log: SensorLog) -> SonarModel | None:
    """The sonar model a simulated log records (``meta["sonar"]``), or ``None`` when it
    records none.

    Raises
    ------
    MapbenchError
        The entry is not a valid :class:`~mapbench.sim.SonarModel`'s settings.
    """
    from mapbench.sim import SonarModel

    value = log.meta.get("sonar")
    if value is None:
        return None
    if not isinstance(value, dict):
        raise MapbenchError("the log's meta 'sonar' must be an object of sonar model settings")
    try:
        return SonarModel(**value)
    except TypeError as e:
        raise MapbenchError(f"the log's meta 'sonar': {e}") from None
    except InvalidInputError as e:
        raise MapbenchError(f"the log's meta 'sonar': {e}") from None


def recorded_materials(log: SensorLog) -> dict[str, Any]:
    """The world's sonar materials a simulated log records (``meta["materials"]``), empty
    when it records none (checked when they are given to the world)."""
    value = log.meta.get("materials")
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise MapbenchError("the log's meta 'materials' must be an object of object: material")
    return dict(value)


@dataclass(frozen=True, eq=False)
class MapLocalisation:
    """A map's localisation stage: the run on the map, the run on the ideal map with the same
    log, settings and seed, their errors and the gap (map minus ideal)."""

    built: Localisation
    ideal: Localisation
    built_errors: TrajectoryErrors
    ideal_errors: TrajectoryErrors
    gap: dict[str, float]

    def to_dict(self) -> dict[str, Any]:
        """Plain values (for JSON)."""
        return {
            "mode": self.built.mode,
            "seed": self.built.seed,
            "built": self.built_errors.to_dict(),
            "ideal": self.ideal_errors.to_dict(),
            "gap": self.gap,
            "settings": self.built.settings,
        }


def evaluate_map(
    grid: OccupancyGrid,
    ideal: OccupancyGrid,
    log: SensorLog,
    *,
    settings: MclSettings | None = None,
    model: LikelihoodField | BeamModel | None = None,
    seed: int = 0,
    snapshot_steps: tuple[int, ...] = (),
    threads: int = 0,
) -> MapLocalisation:
    """Localises with ``log`` on ``grid`` and on ``ideal`` (same settings and seed) and
    returns both runs' :func:`~mapbench.localise.trajectory_errors` and the gap.

    ``log`` should be a fresh run (:func:`fresh_log`), not the one the map was built from: a
    map must not be graded on the data that made it. It needs true poses.
    """
    if log.true_poses is None:
        raise InvalidInputError("the log to localise with has no true poses to score against")
    runs = [
        localise(
            g,
            log,
            settings=settings,
            model=model,
            seed=seed,
            snapshot_steps=snapshot_steps,
            threads=threads,
        )
        for g in (grid, ideal)
    ]
    errors = [trajectory_errors(r.times_s, r.estimates, log.true_poses) for r in runs]
    return MapLocalisation(runs[0], runs[1], errors[0], errors[1], localisation_gap(*errors))
