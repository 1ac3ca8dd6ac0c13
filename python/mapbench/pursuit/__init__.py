"""Stage 3 of the framework: pursuit-evasion with a map a priori (DESIGN section 13).

A pursuer that plans on a built map (or the ideal, as the reference) chases an evader that
moves on the ideal map, in seeded episodes on the ideal geometry (:func:`play`; the game in
Rust, policies pluggable as ``"module:Class"``, :mod:`mapbench.pursuit.policies`); the
pursuer keeps a grid belief over the evader's position and its Shannon entropy is recorded.
:func:`summarise` gives tag rate, Kaplan-Meier median time to tag, entropy and bumps with
intervals; :func:`evaluate_map` plays the map and the ideal and gives the pursuit gap.
"""

from mapbench.pursuit.game import Episodes, PursuitSettings, Trace, make_game, play, trace
from mapbench.pursuit.metrics import (
    PursuitMetrics,
    kaplan_meier_median,
    pursuit_gap,
    summarise,
)
from mapbench.pursuit.policies import EVADERS, PURSUERS, Policy, View, policy
from mapbench.pursuit.stage import MapPursuit, evaluate_map

__all__ = [
    "EVADERS",
    "PURSUERS",
    "Episodes",
    "MapPursuit",
    "Policy",
    "PursuitMetrics",
    "PursuitSettings",
    "Trace",
    "View",
    "evaluate_map",
    "kaplan_meier_median",
    "make_game",
    "play",
    "policy",
    "pursuit_gap",
    "summarise",
    "trace",
]
