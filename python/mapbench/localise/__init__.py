"""Stage 2 of the framework: self-localisation on a built map (DESIGN section 12).

Monte Carlo localisation (:func:`localise`) with the odometry motion model, the likelihood
field or the beam model, low-variance resampling and KLD-sampling, in tracking or global mode;
trajectory metrics against the true poses (:func:`trajectory_errors`); the same run on the
ideal map and the localisation gap (:func:`evaluate_map`), by default with a fresh simulated
run of the map's world (:func:`fresh_log`); TUM export (:func:`write_tum`).
"""

from mapbench.localise.mcl import (
    MODES,
    BeamModel,
    LikelihoodField,
    Localisation,
    MclSettings,
    Snapshot,
    localise,
)
from mapbench.localise.metrics import (
    TrajectoryErrors,
    localisation_gap,
    summarise,
    trajectory_errors,
)
from mapbench.localise.stage import MapLocalisation, evaluate_map, fresh_log
from mapbench.localise.tum import read_tum, write_tum

__all__ = [
    "MODES",
    "BeamModel",
    "LikelihoodField",
    "Localisation",
    "MapLocalisation",
    "MclSettings",
    "Snapshot",
    "TrajectoryErrors",
    "evaluate_map",
    "fresh_log",
    "localisation_gap",
    "localise",
    "read_tum",
    "summarise",
    "trajectory_errors",
    "write_tum",
]
