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
(``gap_ate_position_m``, ...). Suites without the table are unchanged (and keep their run ids).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from mapbench.errors import MapbenchError
from mapbench.grid import OccupancyGrid
from mapbench.localise.mcl import MODES, BeamModel, LikelihoodField, MclSettings
from mapbench.localise.stage import FRESH_SEED_OFFSET, evaluate_map
from mapbench.logs.sensorlog import SensorLog

__all__ = ["LOCALISE_KEYS", "fresh_seed", "resolve", "stage_metrics"]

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
    try:
        settings = MclSettings(
            mode=table["mode"], particles=table["particles"], min_particles=table["min_particles"]
        )
        cls = LikelihoodField if table["model"] == "likelihood_field" else BeamModel
        model = cls(sigma_hit_m=table["sigma_hit_m"])
    except KeyError as e:
        raise MapbenchError(f"the localise settings lack {e}") from None
    r = evaluate_map(grid, ideal, log, settings=settings, model=model, seed=seed)
    out: dict[str, Any] = dict(r.built_errors.to_dict())
    out.update({f"ideal_{k}": v for k, v in r.ideal_errors.to_dict().items()})
    out.update({f"gap_{k}": v for k, v in r.gap.items()})
    return out
