"""mapbench: a benchmarking framework for occupancy-grid map building.

Simulate a sonar robot in known worlds, build maps with the classic paradigms, and score any
map against the ideal one. See ``README.md`` and ``DESIGN.md`` for the whole picture.
"""

from mapbench.errors import FileFormatError, InvalidInputError, MapbenchError
from mapbench.grid import UNKNOWN, GridSpec, OccupancyGrid
from mapbench.kernels import cast_rays, distance_transform
from mapbench.mapfiles import read_map, write_map

__version__ = "0.1.0"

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
