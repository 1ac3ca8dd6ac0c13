"""mapbench: a benchmarking framework for occupancy-grid map building.

Simulate a sonar robot in known worlds, build maps with the classic paradigms, and score any
map against the ideal one. See ``README.md`` and ``DESIGN.md`` for the whole picture.
"""

import os as _os
import warnings as _warnings

from mapbench.errors import FileFormatError, InvalidInputError, MapbenchError
from mapbench.grid import UNKNOWN, GridSpec, OccupancyGrid
from mapbench.kernels import cast_rays, distance_transform
from mapbench.mapfiles import read_map, write_map

__version__ = "0.1.0"

# The kernels read MAPBENCH_VECTORS once (docs/install.rst): "avx2" or "baseline" caps their
# vector instructions, anything else is ignored by them, so a misspelt value is said here.
_vectors = _os.environ.get("MAPBENCH_VECTORS")
if _vectors not in (None, "", "avx512", "avx2", "baseline"):
    _warnings.warn(
        f"MAPBENCH_VECTORS={_vectors!r} is not 'avx2' or 'baseline' (or 'avx512'): ignored, "
        "the kernels use the processor's widest vector instructions",
        RuntimeWarning,
        stacklevel=2,
    )

__all__ = [
    "UNKNOWN",
    "FileFormatError",
    "GridSpec",
    "InvalidInputError",
    "MapbenchError",
    "OccupancyGrid",
    "__version__",
    "cast_rays",
    "distance_transform",
    "read_map",
    "write_map",
]
