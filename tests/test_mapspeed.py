"""The faster map-building kernels give the maps of the kernels before them (issue 13, goal 1).

The fixtures are SHA-256 digests of the float32 occupancy (little-endian, row-major) that the
kernels of the parent commit 26635e1 built from the same logs (laser log-odds there tested
every cell of each ray's bounding box; now it traverses the beam's strip line by line, the
same cells with the same exact test, see ``ray_cells_equal_the_box_test`` in the Rust crate).
A digest pins the map bit for bit: any change of a cell or of a rounding shows.
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np
import pytest

import mapbench.sim
from mapbench.builders import build_map
from mapbench.logs import SensorRig, Transducer, read_radish

#: The 180-beam laser of ``benchmarks/paradigms.py``: 1 degree apart, 5 m.
LASER180 = SensorRig(
    "laser180", "laser", tuple(Transducer(0.0, 0.0, math.radians(a)) for a in range(-90, 90)),
    0.0, 0.05, 5.0,
)  # fmt: skip


def digest(data: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(data, "<f4").tobytes()).hexdigest()


def test_laser_log_odds_is_the_old_kernel_on_a_simulated_run() -> None:
    log = mapbench.sim.simulate("office", rig=LASER180, duration_s=30.0, seed=0)
    grid = build_map(log, "log-odds", resolution_m=0.05)
    assert grid.shape == (137, 124)
    assert (grid.data != 0.5).mean() > 0.3  # the digest is of a map, not of a blank grid
    assert digest(grid.data) == "86307037515c802c75049322bd16177df49b0651474728a5016c8bc4bab160ed"


@pytest.mark.shared_data
def test_laser_log_odds_is_the_old_kernel_on_the_intel_log(shared_data: Path) -> None:
    log = read_radish(shared_data / "logs" / "intel-corrected.log.gz")
    grid = build_map(log, "log-odds", resolution_m=0.1)
    assert grid.shape == (363, 390)
    assert digest(grid.data) == "234aa4abb31ad578202d3a14c016d64e6562872dcdf0e57322c87451a23f2d2d"
