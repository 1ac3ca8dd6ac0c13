"""The pursuit stage of a suite run: the ``[pursuit]`` table of a suite file, and the
metrics a run records from it.

A suite with a ``[pursuit]`` table plays pursuit-evasion on every built map (DESIGN section
13)::

    [pursuit]
    pursuer = "greedy"           # or "random", "information", "module:Class"
    evader = "flee"              # or "random", "static", "module:Class"
    episodes = 50
    duration_s = 120.0
    rate_hz = 10.0
    pursuer_speed_mps = 0.3      # default: sim.speed_mps
    evader_speed_mps = 0.2
    sensor_range_m = 5.0         # default: robot.max_range_m
    tag_distance_m = 1.0
    min_separation_m = 5.0
    cell_m = 0.26                # game cell; default: robot.radius_m
    unknown_traversable = false

The robot's radius is ``robot.radius_m``. Each run plays the episodes with the pursuer on
the built map and on the ideal map (seed: the run's seed, so the same start cells), and
records under ``pursuit`` in its metrics the figures on the map (``tag_rate``, ...), on the
ideal (``ideal_tag_rate``, ...) and the gap (``gap_tag_rate``, ...). Suites without the table
are unchanged (and keep their run ids).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from mapbench.errors import MapbenchError
from mapbench.grid import OccupancyGrid
from mapbench.pursuit.game import MAX_EPISODES, PursuitSettings
from mapbench.pursuit.policies import policy
from mapbench.pursuit.stage import evaluate_map

__all__ = ["PURSUIT_KEYS", "resolve", "stage_metrics"]

_SETTINGS = (
    "duration_s",
    "rate_hz",
    "pursuer_speed_mps",
    "evader_speed_mps",
    "sensor_range_m",
    "tag_distance_m",
    "min_separation_m",
    "cell_m",
)
#: The keys of a suite's ``[pursuit]`` table.
PURSUIT_KEYS = {"pursuer", "evader", "episodes", "unknown_traversable", *_SETTINGS}


def resolve(
    table: dict[str, Any],
    fail: Callable[[str, str], Exception],
    defaults: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The ``[pursuit]`` table with its defaults filled in, checked; ``fail(key, message)``
    makes the error to raise for a bad value. ``defaults`` holds the suite's ``robot`` and
    ``sim`` tables (for the radius, the sensor range and the pursuer's speed)."""
    robot = (defaults or {}).get("robot", {})
    sim = (defaults or {}).get("sim", {})
    base = PursuitSettings()
    out: dict[str, Any] = {
        "pursuer": table.get("pursuer", "greedy"),
        "evader": table.get("evader", "flee"),
        "episodes": table.get("episodes", 50),
        "robot_radius_m": float(robot.get("radius_m", base.robot_radius_m)),
        "unknown_traversable": table.get("unknown_traversable", False),
    }
    for role in ("pursuer", "evader"):
        if not isinstance(out[role], str):
            raise fail(f"pursuit.{role}", f"expected a policy name, got {out[role]!r}")
        try:
            policy(out[role], role)
        except MapbenchError as e:
            raise fail(f"pursuit.{role}", str(e)) from None
    n = out["episodes"]
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_EPISODES:
        raise fail("pursuit.episodes", f"expected an integer in 1..{MAX_EPISODES}, got {n!r}")
    if not isinstance(out["unknown_traversable"], bool):
        raise fail("pursuit.unknown_traversable", "expected true or false")
    fallback = {
        "pursuer_speed_mps": sim.get("speed_mps", base.pursuer_speed_mps),
        "sensor_range_m": robot.get("max_range_m", base.sensor_range_m),
        "cell_m": out["robot_radius_m"],
    }
    for key in _SETTINGS:
        v = table.get(key, fallback.get(key, getattr(base, key)))
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise fail(f"pursuit.{key}", f"expected a number, got {v!r}")
        out[key] = float(v)
    try:
        PursuitSettings(**{k: out[k] for k in (*_SETTINGS, "robot_radius_m")})
    except MapbenchError as e:
        raise fail("pursuit", str(e)) from None
    return dict(sorted(out.items()))


def settings_of(table: dict[str, Any]) -> PursuitSettings:
    """The :class:`PursuitSettings` of a resolved table."""
    try:
        return PursuitSettings(
            **{k: table[k] for k in (*_SETTINGS, "robot_radius_m", "unknown_traversable")}
        )
    except KeyError as e:
        raise MapbenchError(f"the pursuit settings lack {e}") from None


def stage_metrics(
    grid: OccupancyGrid, ideal: OccupancyGrid, table: dict[str, Any], seed: int
) -> dict[str, Any]:
    """Plays on ``grid`` and ``ideal`` as a resolved ``[pursuit]`` table says; the flat
    figures of the map, the ideal (``ideal_``) and the gap (``gap_``)."""
    r = evaluate_map(
        grid,
        ideal,
        pursuer=table["pursuer"],
        evader=table["evader"],
        episodes=table["episodes"],
        seed=seed % 2**63,
        settings=settings_of(table),
    )
    out: dict[str, Any] = dict(r.built_metrics.to_dict())
    out.update({f"ideal_{k}": v for k, v in r.ideal_metrics.to_dict().items()})
    out.update({f"gap_{k}": v for k, v in r.gap.items()})
    return out
