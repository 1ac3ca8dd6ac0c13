"""The faster map-building kernels give the maps of the kernels before them (issue 13, goal 1).

The fixtures are SHA-256 digests of the float32 occupancy (little-endian, row-major) that the
kernels of the parent commit 26635e1 built from the same logs: laser log-odds there tested
every cell of each ray's bounding box (now it traverses the beam's strip line by line, the
same cells with the same exact test, see ``ray_cells_equal_the_box_test`` in the Rust crate),
and Konolige's pose buckets took every cell's bearing bin with ``atan2`` (now with cross
products against the bin boundaries inside the cone, ``bearing_bins_equal_the_formula``).
A digest pins the map bit for bit: any change of a cell or of a rounding shows.
"""

from __future__ import annotations

import functools
import hashlib
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import mapbench.sim
from mapbench.builders import build_map
from mapbench.logs import SensorLog, SensorRig, Transducer, read_radish

#: The 180-beam laser of ``benchmarks/paradigms.py``: 1 degree apart, 5 m.
LASER180 = SensorRig(
    "laser180", "laser", tuple(Transducer(0.0, 0.0, math.radians(a)) for a in range(-90, 90)),
    0.0, 0.05, 5.0,
)  # fmt: skip


def digest(data: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(data, "<f4").tobytes()).hexdigest()


#: Every preset on a simulated 60 s office run of the Pioneer ring at 0.05 m (seed 0).
SONAR_DIGESTS = {
    "konolige": "76578c9fba68ff1326b44477dc5803174500533c0b44d26f923260712a50b795",
    "konolige+lfp": "6e282523c022a52c9fa67d95c3a831a292f0a09b5f6f2ff004298dfe0c4a745c",
    "log-odds": "8a4cd177dddc36247b05fff6bd3113a56f18be2463bdb0e1b06129c131e9b9bf",
    "matthies-elfes": "25b3bfcda40d38973d6ce448d9320386ac3467a53498d083aed4377c4dd298bb",
    "matthies-elfes+lfp": "6813bc9a43b8de002e47628b6f0bc29067820ed054ff833380fc8d734ea247e5",
    "moravec-elfes": "ed49d344a4265861bfd486c6416790cbd6a9ba5b5f35cd269e334b1fe2c310e8",
    "moravec-elfes+lfp": "9e1522c32bc54b57390adbb5bc17770118108f9f70694d3cd1b80e3917bdc75c",
}


@pytest.fixture(scope="module")
def sonar_run() -> SensorLog:
    return mapbench.sim.simulate("office", duration_s=60.0, seed=0)


@pytest.mark.parametrize("preset", sorted(SONAR_DIGESTS))
def test_sonar_presets_are_the_old_kernels(sonar_run: SensorLog, preset: str) -> None:
    grid = build_map(sonar_run, preset, resolution_m=0.05)
    assert grid.shape == (201, 189)
    assert (grid.data != 0.5).mean() > 0.1  # a map, not a blank grid
    assert digest(grid.data) == SONAR_DIGESTS[preset]


@pytest.mark.parametrize("vectors", ["baseline", "avx2"])
def test_sonar_presets_are_the_old_kernels_in_every_vector_width(vectors: str) -> None:
    # The cone kernel's vector passes compiled for the baseline (SSE2) and for AVX2, chosen
    # by MAPBENCH_VECTORS in a fresh process (the choice is made once per process), give the
    # same digests as the processor's widest (test_sonar_presets_are_the_old_kernels); a
    # processor without AVX2 takes the baseline either way.
    script = (
        "import hashlib, numpy as np, mapbench.sim\n"
        "from mapbench.builders import build_map\n"
        "log = mapbench.sim.simulate('office', duration_s=60.0, seed=0)\n"
        "for preset in ('konolige', 'matthies-elfes', 'moravec-elfes+lfp'):\n"
        "    data = build_map(log, preset, resolution_m=0.05).data\n"
        "    raw = np.ascontiguousarray(data, '<f4').tobytes()\n"
        "    print(preset, hashlib.sha256(raw).hexdigest())\n"
    )
    env = {**os.environ, "MAPBENCH_VECTORS": vectors}
    out = subprocess.run(
        [sys.executable, "-c", script], env=env, capture_output=True, text=True, check=True
    ).stdout
    got = dict(line.split() for line in out.splitlines())
    assert got == {k: SONAR_DIGESTS[k] for k in got} and len(got) == 3


def test_a_misspelt_vector_cap_is_said() -> None:
    env = {**os.environ, "MAPBENCH_VECTORS": "AVX2"}
    proc = subprocess.run(
        [sys.executable, "-c", "import mapbench"], env=env, capture_output=True, text=True
    )
    assert proc.returncode == 0
    assert "MAPBENCH_VECTORS='AVX2' is not 'avx2' or 'baseline'" in proc.stderr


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


def _use_reference_kernels(patch: pytest.MonkeyPatch) -> None:
    """Every preset built with the reference kernel (``_core.GridBuilder(reference=True)``:
    the closed-form models and libm's ``atan2`` for every cell, the kernels before the fast
    path) while ``patch`` holds."""
    from mapbench import _core
    from mapbench.builders import presets

    patch.setattr(
        presets, "_kernel_class", lambda: functools.partial(_core.GridBuilder, reference=True)
    )


@pytest.fixture
def reference_kernels(monkeypatch: pytest.MonkeyPatch) -> None:
    _use_reference_kernels(monkeypatch)


@pytest.mark.parametrize("preset", sorted(SONAR_DIGESTS))
def test_reference_kernel_is_the_old_kernel(
    sonar_run: SensorLog, preset: str, reference_kernels: None
) -> None:
    grid = build_map(sonar_run, preset, resolution_m=0.05)
    assert digest(grid.data) == SONAR_DIGESTS[preset]


def _three_valued(p: np.ndarray) -> np.ndarray:
    return np.digitize(p, [0.35, 0.65])


@pytest.mark.parametrize("world", ["cluttered", "maze", "star"])
def test_fast_kernels_are_the_reference_within_tolerance(
    world: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The fast kernels change roundings only (tabulated Matthies-Elfes terms within 2.4e-12 in
    # log-odds, Cephes's atan within 2 ulp, reciprocals, Konolige's density dropped below
    # 6.2e-19 / delta; see crates/mapbench-core/src/mapping): over a whole run of another world
    # (odometry poses, every preset) the maps stay within 1e-6 in probability of the reference
    # kernel's, and every cell's three-valued class (free / unknown / occupied) is the same.
    log = mapbench.sim.simulate(world, duration_s=90.0, seed=1)
    for preset in sorted(SONAR_DIGESTS):
        fast = build_map(log, preset, resolution_m=0.05, pose="odometry").data
        with monkeypatch.context() as m:
            _use_reference_kernels(m)
            ref = build_map(log, preset, resolution_m=0.05, pose="odometry").data
        assert (ref != 0.5).mean() > 0.1, preset  # a map, not a blank grid
        diff = np.abs(fast.astype(np.float64) - ref)
        assert diff.max() <= 1e-6, f"{preset}: {diff.max():.3g}"
        assert (_three_valued(fast) == _three_valued(ref)).all(), preset


@pytest.mark.shared_data
def test_fast_kernels_are_the_reference_on_a_real_sonar_log(
    shared_data: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The Udacity 8-sonar log (../shared/data/logs): every sonar preset's map from the fast
    # kernels equals the reference kernel's within 1e-6 with the same three-valued cells
    # (measured: identical float32 maps).
    from mapbench.logs import read_udacity_sonar

    logs = shared_data / "logs"
    log = read_udacity_sonar(
        logs / "udacity-sonar-measurement.txt", logs / "udacity-sonar-poses.txt"
    )
    for preset in sorted(SONAR_DIGESTS):
        fast = build_map(log, preset, resolution_m=0.1).data
        with monkeypatch.context() as m:
            _use_reference_kernels(m)
            ref = build_map(log, preset, resolution_m=0.1).data
        assert (ref != 0.5).mean() > 0.3, preset
        assert np.abs(fast.astype(np.float64) - ref).max() <= 1e-6, preset
        assert (_three_valued(fast) == _three_valued(ref)).all(), preset
