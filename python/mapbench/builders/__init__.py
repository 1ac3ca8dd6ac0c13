"""Map builders: the plugin protocol, the built-in paradigms and linear feature prediction.

>>> from mapbench import builders
>>> builders.names()[:3]
['konolige', 'konolige+lfp', 'log-odds']
"""

from __future__ import annotations

from mapbench.builders.build import build_map, grid_for, paradigm_table, parse_params
from mapbench.builders.lfp import Lfp, LfpAssessment, LfpFilter, LfpParams
from mapbench.builders.preprocess import Preprocess
from mapbench.builders.presets import PRESETS, RustBuilder, make, names, paradigms
from mapbench.builders.protocol import MapBuilder, check_occupancy, load_class

__all__ = [
    "PRESETS",
    "Lfp",
    "LfpAssessment",
    "LfpFilter",
    "LfpParams",
    "MapBuilder",
    "Preprocess",
    "RustBuilder",
    "build_map",
    "check_occupancy",
    "grid_for",
    "load_class",
    "make",
    "names",
    "paradigm_table",
    "paradigms",
    "parse_params",
]
