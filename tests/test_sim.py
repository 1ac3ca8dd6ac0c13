"""The simulator end to end: sonar readings against hand-computed geometry, the noise model,
determinism, collision-free driving, and the log it writes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mapbench import GridSpec, MapbenchError, OccupancyGrid
from mapbench.errors import InvalidInputError
from mapbench.logs import PIONEER_3DX, ReadingKind, SensorRig, Transducer
from mapbench.logs.carmen import read_carmen, write_carmen
from mapbench.sim import SonarModel, simulate
from mapbench.worlds import MapWorld


def _room(size_m: float = 6.0, res: float = 0.05) -> MapWorld:
    """A square room with walls one cell thick, start in the middle facing +x."""
    n = round(size_m / res)
    data = np.zeros((n, n), np.float32)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 1.0
    grid = OccupancyGrid(data, GridSpec(res, rows=n, cols=n))
    return MapWorld.from_grid("room", grid)


ONE_SONAR = SensorRig(
    name="one",
    kind="sonar",
    transducers=(Transducer(0.0, 0.0, 0.0),),
    beam_width_rad=math.radians(30),
    min_range_m=0.1,
    max_range_m=5.0,
)


def test_head_on_wall_reads_its_distance_within_noise() -> None:
    # A 6 m room of 0.05 m cells; the robot stands at its start, the centre of the cell of
    # largest clearance, (2.975, 2.975), facing +x for 20 s. The wall is the last column,
    # [5.95, 6.0), so the axis meets it at 5.95 - 2.975 = 2.975 m, head on: every reading is a
    # direct echo. With noise N(0, (0.01 + 0.015 r)^2), sigma = 0.0546 m; the mean of the 201
    # readings lies within 4 sigma / sqrt(201) of the true range and their spread is sigma.
    world = _room()
    log = simulate(world, rig=ONE_SONAR, waypoints=np.empty((0, 2)), duration_s=20.0, seed=1)
    assert log.steps == 201
    r = log.ranges_m[:, 0].astype(np.float64)
    assert (log.kinds[:, 0] == ReadingKind.DIRECT).all()
    truth = float(log.true_ranges_m[0, 0])
    assert truth == pytest.approx(2.975, abs=1e-6)
    sigma = 0.01 + 0.015 * truth
    assert r.mean() == pytest.approx(truth, abs=4 * sigma / math.sqrt(len(r)))
    assert r.std() == pytest.approx(sigma, rel=0.15)


def test_same_seed_same_log_other_seed_other_log() -> None:
    a = simulate("corridor", seed=3, duration_s=30.0)
    b = simulate("corridor", seed=3, duration_s=30.0)
    c = simulate("corridor", seed=4, duration_s=30.0)
    np.testing.assert_array_equal(a.ranges_m, b.ranges_m)
    np.testing.assert_array_equal(a.odom_poses, b.odom_poses)
    assert not np.array_equal(a.ranges_m, c.ranges_m)


def test_tour_never_leaves_the_traversable_space() -> None:
    from mapbench.metrics import traversable
    from mapbench.worlds import ideal_map

    log = simulate("office", seed=0, duration_s=120.0)
    ideal = ideal_map("office")
    ok = traversable(ideal, robot_radius_m=PIONEER_3DX.robot_radius_m)
    assert log.true_poses is not None
    r, c = ideal.spec.world_to_cell(log.true_poses[:, 0], log.true_poses[:, 1])
    assert ok[r, c].all()
    # The robot moves: over two minutes at 0.3 m/s it covers tens of metres.
    step = np.hypot(*np.diff(log.true_poses[:, :2], axis=0).T)
    assert step.sum() > 10.0


def test_sonar_sees_specular_and_no_echo_readings_in_a_star() -> None:
    # The star's acute points make oblique walls: a share of readings must be multipath or
    # no echo, and all of them carry a kind.
    log = simulate("star", seed=2, duration_s=60.0)
    kinds = log.kinds
    assert ((kinds == ReadingKind.DIRECT).mean()) > 0.3
    assert ((kinds == ReadingKind.NONE) | (kinds == ReadingKind.MULTIPATH)).mean() > 0.02
    assert (kinds != ReadingKind.UNKNOWN).all()
    assert np.array_equal(log.no_echo, kinds == ReadingKind.NONE)
    echo = ~log.no_echo
    assert (log.ranges_m[echo] >= PIONEER_3DX.min_range_m).all()
    assert (log.ranges_m[echo] <= PIONEER_3DX.max_range_m).all()


def test_simulated_log_round_trips_through_carmen(tmp_path) -> None:  # type: ignore[no-untyped-def]
    log = simulate("loop", seed=5, duration_s=20.0)
    path = tmp_path / "run.log.gz"
    write_carmen(log, path)
    back = read_carmen(path)
    np.testing.assert_array_equal(back.ranges_m, log.ranges_m)
    np.testing.assert_array_equal(back.kinds, log.kinds)
    np.testing.assert_array_equal(back.true_ranges_m, log.true_ranges_m)
    np.testing.assert_allclose(back.odom_poses, log.odom_poses, rtol=0, atol=1e-12)
    assert back.rig == log.rig


def test_start_in_a_wall_is_refused() -> None:
    world = _room()
    inside_wall = MapWorld(world.name, world.description, world.grid, (0.02, 3.0, 0.0))
    with pytest.raises(MapbenchError, match="inside a wall"):
        simulate(inside_wall, rig=ONE_SONAR)


def test_crosstalk_marks_its_readings() -> None:
    log = simulate("office", seed=1, duration_s=30.0, sonar=SonarModel(crosstalk_probability=0.3))
    assert (log.kinds == ReadingKind.CROSSTALK).any()


def test_a_mirror_surface_is_the_model_without_roughness() -> None:
    # The default surface is the perfect mirror; naming it or giving p0 = 0 changes nothing,
    # bit for bit (no diffuse draw is made, so the range noise stream is the same too).
    a = simulate("office", seed=1, duration_s=20)
    for surface in ("mirror", 0.0):
        b = simulate("office", seed=1, duration_s=20, sonar=SonarModel(surface=surface))
        assert np.array_equal(a.ranges_m, b.ranges_m) and np.array_equal(a.kinds, b.kinds)


def test_rough_surfaces_echo_more_and_seeds_reproduce() -> None:
    from mapbench.logs.sensorlog import ReadingKind

    shares = {}
    for surface in ("mirror", "smooth", "default", "rough"):
        log = simulate("corridor", seed=2, duration_s=30, sonar=SonarModel(surface=surface))
        shares[surface] = float(np.mean(log.kinds == ReadingKind.DIRECT))
    assert shares["mirror"] < shares["smooth"] < shares["default"] <= shares["rough"]
    again = simulate("corridor", seed=2, duration_s=30, sonar=SonarModel(surface="rough"))
    log = simulate("corridor", seed=2, duration_s=30, sonar=SonarModel(surface="rough"))
    assert np.array_equal(again.ranges_m, log.ranges_m)


@pytest.mark.parametrize("surface", ["glass", -0.1, 1.5, True])
def test_bad_surfaces_are_refused(surface: object) -> None:
    with pytest.raises(InvalidInputError, match="surface"):
        SonarModel(surface=surface)  # type: ignore[arg-type]
