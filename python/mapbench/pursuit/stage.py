"""The pursuit stage: a map is played on by the pursuer, and so is the ideal map, with the
same seeds (so the same start cells); the difference is the map's pursuit gap."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from mapbench.grid import OccupancyGrid
from mapbench.pursuit.game import Episodes, PursuitSettings, play
from mapbench.pursuit.metrics import PursuitMetrics, pursuit_gap, summarise
from mapbench.pursuit.policies import Policy

__all__ = ["MapPursuit", "evaluate_map"]


@dataclass(frozen=True, eq=False)
class MapPursuit:
    """A map's pursuit stage: the episodes on the map and on the ideal, their figures and the
    gap (map minus ideal)."""

    built: Episodes
    ideal: Episodes
    built_metrics: PursuitMetrics
    ideal_metrics: PursuitMetrics
    gap: dict[str, float]

    def to_dict(self) -> dict[str, Any]:
        """Plain values (for JSON)."""
        return {
            "pursuer": self.built.pursuer,
            "evader": self.built.evader,
            "seed": self.built.seed,
            "episodes": self.built.count,
            "built": self.built_metrics.to_dict(),
            "ideal": self.ideal_metrics.to_dict(),
            "gap": self.gap,
            "settings": self.built.settings.to_dict(),
        }


def evaluate_map(
    grid: OccupancyGrid,
    ideal: OccupancyGrid,
    *,
    pursuer: str | Policy = "greedy",
    evader: str | Policy = "flee",
    episodes: int = 100,
    seed: int = 0,
    settings: PursuitSettings | None = None,
) -> MapPursuit:
    """Plays ``episodes`` episodes with the pursuer on ``grid`` and on ``ideal`` (same
    settings, seed and start cells; the evader always on the ideal) and returns both runs'
    :func:`~mapbench.pursuit.summarise` and the gap."""
    runs = [
        play(
            g,
            ideal,
            pursuer=pursuer,
            evader=evader,
            episodes=episodes,
            seed=seed,
            settings=settings,
        )
        for g in (grid, ideal)
    ]
    m = [summarise(r) for r in runs]
    return MapPursuit(runs[0], runs[1], m[0], m[1], pursuit_gap(runs[0], runs[1], m[0], m[1]))
