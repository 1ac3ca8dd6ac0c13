"""Monte Carlo localisation (mapbench.localise): the motion and measurement models against the
book's formulas and the numpy reference, the sampler and KLD bound by hand, the metrics by
hand, and whole runs in the office: tracking on the ideal map, global localisation, distorted
maps localising worse than the ideal.

Runs use a 0.1 m grid and a few hundred particles, where the properties already hold, so the
whole file takes well under two minutes on two cores.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from mapbench import GridSpec, OccupancyGrid, worlds
from mapbench.distort import distort
from mapbench.errors import InvalidInputError
from mapbench.localise import (
    BeamModel,
    LikelihoodField,
    MclSettings,
    fresh_log,
    localisation_gap,
    localise,
    read_tum,
    summarise,
    trajectory_errors,
    write_tum,
)
from mapbench.localise import reference as ref
from mapbench.localise.mcl import beam_probability, log_likelihood, sample_motion
from mapbench.logs import PIONEER_3DX
from mapbench.logs.sensorlog import SensorRig, Transducer
from mapbench.sim import OdometryNoise, SonarModel, simulate

RES_M = 0.1
#: A sonar without specular reflections or range noise beyond the default: every ray echoes.
IDEAL_SONAR = SonarModel(critical_angle_rad=math.pi / 2, max_bounces=0)


@pytest.fixture(scope="session")
def office() -> OccupancyGrid:
    return worlds.ideal_map("office", resolution_m=RES_M)


@pytest.fixture(scope="session")
def ideal_sonar_tour():  # type: ignore[no-untyped-def]
    """A whole tour of the office with the ideal sonar (about 1140 s, 11400 steps)."""
    return simulate("office", seed=1, resolution_m=RES_M, sonar=IDEAL_SONAR)


@pytest.fixture(scope="session")
def short_runs():  # type: ignore[no-untyped-def]
    """Three 200 s office runs with the default (specular) sonar."""
    return [
        simulate("office", seed=200 + s, resolution_m=RES_M, duration_s=200.0) for s in range(3)
    ]


def _room() -> OccupancyGrid:
    """A 3 m x 2 m room of 0.1 m cells, walls one cell thick, and a pillar at (1.0, 1.0)."""
    data = np.zeros((20, 30), np.float32)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 1
    data[10, 10] = 1
    return OccupancyGrid(data, GridSpec(RES_M, rows=20, cols=30))


# -- motion model -------------------------------------------------------------------------------


def test_motion_samples_have_the_variances_of_the_table() -> None:
    # Probabilistic Robotics table 5.6 with a1..a4 = 0.05, 0.02, 0.03, 0.01, for the step from
    # (0, 0, 0) to (0.5 cos 0.4, 0.5 sin 0.4, 0.1): rot1 = 0.4, trans = 0.5, rot2 = -0.3.
    # Variances: rot1 0.05 * 0.16 + 0.02 * 0.25 = 0.013; trans 0.03 * 0.25 + 0.01 * (0.16 +
    # 0.09) = 0.01; rot2 0.05 * 0.09 + 0.02 * 0.25 = 0.0095.
    noise = OdometryNoise(0.05, 0.02, 0.03, 0.01)
    cur = (0.5 * math.cos(0.4), 0.5 * math.sin(0.4), 0.1)
    n = 200_000
    p = sample_motion(np.zeros((n, 3)), (0.0, 0.0, 0.0), cur, noise, seed=3, step=1)
    rot1 = np.arctan2(p[:, 1], p[:, 0])
    trans = np.hypot(p[:, 0], p[:, 1])
    rot2 = (p[:, 2] - rot1 + np.pi) % (2 * np.pi) - np.pi
    for got, mean, var in ((rot1, 0.4, 0.013), (trans, 0.5, 0.01), (rot2, -0.3, 0.0095)):
        # Standard error of a sample variance: var sqrt(2 / n) = 0.3 % of it.
        assert got.mean() == pytest.approx(mean, abs=4 * math.sqrt(var / n))
        assert got.var(ddof=1) == pytest.approx(var, rel=0.02)


def test_motion_matches_the_reference_for_given_draws() -> None:
    rng = np.random.default_rng(0)
    parts = rng.normal(size=(50, 3))
    z = rng.standard_normal((50, 3))
    noise = OdometryNoise(0.01, 0.02, 0.03, 0.04)
    for prev, cur in [((0, 0, 0), (0.3, 0.1, 0.2)), ((1, 2, 3), (1.0, 2.0, 2.5)),
                      ((0, 0, 0), (-0.2, 0.0, 0.0))]:  # fmt: skip
        got = sample_motion(parts, prev, cur, noise, normals=z)
        want = ref.motion(parts, prev, cur, noise.as_tuple(), 0.005, z)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


def test_noiseless_motion_composes_the_odometry_step() -> None:
    # From (1, 2, pi/2) by the odometry step (0, 0, 0) -> (1, 0, 0): 1 m along its own heading.
    p = sample_motion([[1.0, 2.0, math.pi / 2]], (0, 0, 0), (1, 0, 0), OdometryNoise(0, 0, 0, 0))
    np.testing.assert_allclose(p, [[1.0, 3.0, math.pi / 2]], atol=1e-12)


# -- measurement models -------------------------------------------------------------------------


@pytest.mark.parametrize("z_star", [0.0, 0.02, 0.4, 2.5, 4.99, 5.0, 8.0])
def test_beam_density_integrates_to_one(z_star: float) -> None:
    # Density over [0, 5) by the midpoint rule on 100000 cells plus the no-echo mass.
    model = BeamModel(0.5, 0.2, 0.1, 0.2, sigma_hit_m=0.1, lambda_short_per_m=1.5)
    h = 5.0 / 100_000
    z = (np.arange(100_000) + 0.5) * h
    dens = beam_probability(z, np.full(len(z), z_star), no_echo=False, model=model, max_range_m=5)
    mass = beam_probability([5.0], [z_star], no_echo=True, model=model, max_range_m=5.0)[0]
    assert dens.sum() * h + mass == pytest.approx(1.0, abs=1e-5)
    np.testing.assert_allclose(
        dens, ref.beam_probability(z, np.zeros(len(z), bool), np.full(len(z), z_star), model, 5.0),
        rtol=1e-6,
    )  # fmt: skip


def test_beam_no_echo_mass_by_hand() -> None:
    # A beam that should hit at 2 m: no echo has only z_max = 0.1. One that should see nothing
    # within 5 m: z_max + z_hit = 0.7.
    m = BeamModel()
    got = beam_probability([5.0, 5.0], [2.0, 5.0], no_echo=True, model=m, max_range_m=5.0)
    np.testing.assert_allclose(got, [0.1, 0.7])


@pytest.mark.parametrize(
    "model", [LikelihoodField(), BeamModel(), LikelihoodField(rays_per_beam=1)]
)
def test_log_likelihood_matches_the_reference(model) -> None:  # type: ignore[no-untyped-def]
    grid = _room()
    rng = np.random.default_rng(4)
    parts = np.stack(
        [rng.uniform(0.3, 2.7, 40), rng.uniform(0.3, 1.7, 40), rng.uniform(-np.pi, np.pi, 40)],
        axis=1,
    )
    ranges = rng.uniform(0.1, 5.0, PIONEER_3DX.n)
    ranges[[2, 7]] = PIONEER_3DX.max_range_m
    flags = ranges >= PIONEER_3DX.max_range_m
    got = log_likelihood(grid, PIONEER_3DX, parts, ranges, flags, model=model)
    if isinstance(model, BeamModel):
        want = ref.beam_log_likelihood(grid, PIONEER_3DX, model, parts, ranges, flags)
    else:
        want = ref.field_log_likelihood(grid, PIONEER_3DX, model, parts, ranges, flags)
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)


def test_likelihood_field_of_one_reading_by_hand() -> None:
    # One forward laser ray from (0.55, 1.05) facing +x in the room: the wall's cells start at
    # x = 2.9 m, so a reading of 2.4 m ends at (2.95, 1.05), in the wall cell: d = 0,
    # ln(0.8 / (0.15 sqrt(2 pi)) + 0.2 / 5) = ln(2.16173) = 0.77091.
    rig = SensorRig("one", "laser", (Transducer(0.0, 0.0, 0.0),), 0.0, 0.0, 5.0)
    got = log_likelihood(_room(), rig, [[0.55, 1.05, 0.0]], [2.4], [False])
    want = math.log(0.8 / (0.15 * math.sqrt(2 * math.pi)) + 0.2 / 5)
    assert got[0] == pytest.approx(want, rel=1e-6)
    # A no-echo reading carries no information.
    assert log_likelihood(_room(), rig, [[0.55, 1.05, 0.0]], [5.0], [True])[0] == 0.0


# -- resampling, KLD ----------------------------------------------------------------------------


def test_low_variance_sampler_by_hand_and_against_the_reference() -> None:
    from mapbench import _core

    # Weights 0.1 0.4 0.5, 4 pointers from u0 = 0.5: 0.125 0.375 0.625 0.875 -> 1 1 2 2.
    assert _core.mcl_low_variance(np.array([0.1, 0.4, 0.5]), 4, 0.5).tolist() == [1, 1, 2, 2]
    rng = np.random.default_rng(9)
    for _ in range(20):
        w = rng.random(int(rng.integers(1, 40)))
        n, u0 = int(rng.integers(1, 60)), float(rng.random())
        got = _core.mcl_low_variance(w, n, u0)
        np.testing.assert_array_equal(got, ref.low_variance_indices(w, n, u0))


def test_kld_bound_by_hand() -> None:
    from mapbench import _core

    # k = 10, eps = 0.05, z = 2.326: 90 (1 - 2/81 + sqrt(2/81) 2.326)^3 = 90 * 1.340802^3
    # = 216.94.
    assert _core.mcl_kld_bound(10, 0.05, 2.326) == pytest.approx(216.94, abs=0.01)
    assert _core.mcl_kld_bound(37, 0.05, 2.326) == pytest.approx(ref.kld_bound(37, 0.05, 2.326))


# -- metrics ------------------------------------------------------------------------------------


def test_trajectory_errors_by_hand() -> None:
    # Truth: 0, 1, 2, 3 m along x at 1 s steps, heading 0. Estimate: right on at t = 0 and 1,
    # then 0.4 m to the side (y) with heading 0.2 at t = 2 and 3.
    t = np.arange(4.0)
    truth = np.stack([t, np.zeros(4), np.zeros(4)], axis=1)
    est = truth.copy()
    est[2:, 1] = 0.4
    est[2:, 2] = 0.2
    e = trajectory_errors(t, est, truth, rpe_delta_m=1.0, hold_s=1.0)
    # ATE: sqrt((0 + 0 + 0.16 + 0.16) / 4) = 0.28284; heading sqrt(2 * 0.04 / 4) = 0.14142.
    assert e.ate_position_m == pytest.approx(math.sqrt(0.08))
    assert e.ate_heading_rad == pytest.approx(math.sqrt(0.02))
    # RPE over 1 m: pairs (0,1), (1,2), (2,3), each E = (Q_i^-1 Q_j)^-1 (P_i^-1 P_j) with
    # Q_i^-1 Q_j = (1, 0, 0) for all three.
    # (0,1): P_0^-1 P_1 = (1, 0, 0): E = 0.
    # (1,2): P_1^-1 P_2 = (1, 0.4, 0.2): E = (0, 0.4, 0.2), |t|^2 = 0.16, angle 0.2.
    # (2,3): P_2^-1 P_3 = R(-0.2) (1, 0) = (cos 0.2, -sin 0.2), angle 0:
    #        E = (cos 0.2 - 1, -sin 0.2, 0).
    e23 = (math.cos(0.2) - 1) ** 2 + math.sin(0.2) ** 2
    assert e.rpe_pairs == 3
    assert e.rpe_position_m == pytest.approx(math.sqrt((0.16 + e23) / 3))
    assert e.rpe_heading_rad == pytest.approx(math.sqrt(0.04 / 3))
    # Within 0.3 m and 10 degrees: steps 0 and 1 only.
    assert e.within_share == 0.5
    # Converged at t = 0 for a hold of 1 s (steps 0 and 1 within); never for a hold of 2 s.
    assert e.converge_time_s == 0.0 and e.converged
    assert not trajectory_errors(t, est, truth, hold_s=2.0).converged


def test_gap_and_summary() -> None:
    t = np.arange(4.0)
    truth = np.stack([t, np.zeros(4), np.zeros(4)], axis=1)
    ideal = trajectory_errors(t, truth, truth, hold_s=1.0)
    built = trajectory_errors(t, truth + np.array([0.5, 0.0, 0.0]), truth, hold_s=1.0)
    gap = localisation_gap(built, ideal)
    assert gap["ate_position_m"] == pytest.approx(0.5)
    assert gap["within_share"] == -1.0
    assert math.isnan(gap["converge_time_s"])  # the built run never converged
    s = summarise([ideal, built])
    assert s["never_converged_share"] == 0.5 and s["ate_position_m"] == pytest.approx(0.25)


def test_tum_round_trip(tmp_path) -> None:  # type: ignore[no-untyped-def]
    t = np.array([0.0, 0.1, 0.2])
    p = np.array([[1.0, 2.0, 0.3], [1.5, 2.5, -3.0], [0.0, 0.0, math.pi - 1e-6]])
    write_tum(tmp_path / "a.txt", t, p)
    t2, p2 = read_tum(tmp_path / "a.txt")
    np.testing.assert_allclose(t2, t)
    np.testing.assert_allclose(p2, p, atol=1e-8)


# -- whole runs ---------------------------------------------------------------------------------


def test_tracking_on_the_ideal_map_with_the_ideal_sonar(office, ideal_sonar_tour) -> None:  # type: ignore[no-untyped-def]
    log = ideal_sonar_tour
    r = localise(office, log, settings=MclSettings(particles=300), seed=0)
    e = trajectory_errors(r.times_s, r.estimates, log.true_poses)
    print(f"whole tour {e.duration_s:.0f} s: ATE {e.ate_position_m:.3f} m, "
          f"{math.degrees(e.ate_heading_rad):.1f} deg")  # fmt: skip
    # Measured 0.048 m and 1.1 degrees over the 1140 s tour.
    assert e.duration_s > 1000
    assert e.ate_position_m < 0.1
    assert e.within_share > 0.99


def test_global_localisation_converges_in_the_office_for_most_seeds(office) -> None:  # type: ignore[no-untyped-def]
    # 50000 particles over the whole traversable space (the global default), and a broader
    # likelihood field than tracking's: with sigma_hit 0.15 m the first scans pick a wrong
    # hypothesis in 4 of 6 seeds (measured), with 0.3 m none.
    settings = MclSettings(mode="global", min_particles=1000)
    model = LikelihoodField(sigma_hit_m=0.3)
    times = []
    for seed in range(8):
        log = simulate("office", seed=100 + seed, resolution_m=RES_M, duration_s=70.0)
        r = localise(office, log, settings=settings, model=model, seed=seed)
        e = trajectory_errors(r.times_s, r.estimates, log.true_poses)
        times.append(e.converge_time_s)
    share = np.mean([c is not None and c <= 60.0 for c in times])
    print(f"converged within 60 s: {share:.0%} of seeds ({times})")
    assert share > 0.5


def test_distorted_maps_localise_worse_than_the_ideal(office) -> None:  # type: ignore[no-untyped-def]
    # Whole tours: in 200 s runs the robot need not pass the missing walls (measured: no gap).
    maps = {
        "ideal": office,
        "blocked_door": distort(office, "blocked_door", 1.0, seed=1),
        "missing_wall": distort(office, "missing_wall", 1.0, seed=1),
    }
    settings = MclSettings(particles=300, min_particles=300)
    errors: dict[str, list] = {name: [] for name in maps}
    for seed in range(3):
        log = simulate("office", seed=200 + seed, resolution_m=RES_M)
        for name, grid in maps.items():
            r = localise(grid, log, settings=settings, seed=seed)
            errors[name].append(trajectory_errors(r.times_s, r.estimates, log.true_poses))
    ideal = summarise(errors["ideal"])
    for name in ("blocked_door", "missing_wall"):
        gap = localisation_gap(summarise(errors[name]), ideal)
        print(f"{name}: ATE {summarise(errors[name])['ate_position_m']:.3f} m against "
              f"{ideal['ate_position_m']:.3f} m, gap {json.dumps(gap)}")  # fmt: skip
        # Measured: ideal 0.056 m; blocked doors 1.61 m; missing walls 0.069 m.
        assert gap["ate_position_m"] > 0, name


def test_seeds_reproduce_whatever_the_threads(office, short_runs) -> None:  # type: ignore[no-untyped-def]
    log = short_runs[0]
    settings = MclSettings(particles=600, min_particles=300)
    a = localise(office, log, settings=settings, seed=7, threads=1, snapshot_steps=(5,))
    b = localise(office, log, settings=settings, seed=7, threads=2, snapshot_steps=(5,))
    c = localise(office, log, settings=settings, seed=8, threads=2)
    np.testing.assert_array_equal(a.estimates, b.estimates)
    np.testing.assert_array_equal(a.counts, b.counts)
    np.testing.assert_array_equal(a.snapshots[0].particles, b.snapshots[0].particles)
    assert not np.array_equal(a.estimates, c.estimates)


def test_beam_model_tracks_too(office, short_runs) -> None:  # type: ignore[no-untyped-def]
    log = short_runs[1]
    r = localise(office, log, settings=MclSettings(particles=200, min_particles=200),
                 model=BeamModel(), seed=0)  # fmt: skip
    e = trajectory_errors(r.times_s, r.estimates, log.true_poses)
    assert e.ate_position_m < 0.3 and e.within_share > 0.9


def test_a_laser_rig_localises_the_same_way(office) -> None:  # type: ignore[no-untyped-def]
    # 37 rays over 180 degrees, 8 m: one exact ray per reading, no cone to sample.
    beams = tuple(Transducer(0.1, 0.0, math.radians(a)) for a in range(-90, 91, 5))
    laser = SensorRig("laser37", "laser", beams, 0.0, 0.05, 8.0, robot_radius_m=0.26)
    log = simulate("office", rig=laser, seed=4, resolution_m=RES_M, duration_s=120.0)
    for model in (LikelihoodField(), BeamModel()):
        r = localise(office, log, settings=MclSettings(particles=200, min_particles=200),
                     model=model, seed=1)  # fmt: skip
        e = trajectory_errors(r.times_s, r.estimates, log.true_poses)
        assert e.ate_position_m < 0.1 and e.within_share > 0.99, model.kind


def test_the_numpy_reference_tracks_like_the_kernel(office, short_runs) -> None:  # type: ignore[no-untyped-def]
    log = short_runs[2]
    cut = 300  # 30 s
    part = type(log)(
        rig=log.rig, times_s=log.times_s[:cut], odom_poses=log.odom_poses[:cut],
        ranges_m=log.ranges_m[:cut], true_poses=log.true_poses[:cut],
        no_echo=log.no_echo[:cut], meta=log.meta,
    )  # fmt: skip
    rng = np.random.default_rng(0)
    init = np.asarray(log.true_poses[0]) + rng.normal(size=(200, 3)) * [0.1, 0.1, 0.087]
    noise = tuple(2 * v for v in OdometryNoise().as_tuple())
    est = ref.run(office, part, init, noise=noise)  # type: ignore[arg-type]
    e_ref = trajectory_errors(part.times_s, est, part.true_poses)
    r = localise(office, part, settings=MclSettings(particles=200, kld=False), seed=0)
    e = trajectory_errors(r.times_s, r.estimates, part.true_poses)
    assert e_ref.ate_position_m < 0.2 and e.ate_position_m < 0.2


def test_fresh_log_is_another_run_of_the_same_world() -> None:
    log = simulate("corridor", seed=3, resolution_m=RES_M, duration_s=5.0)
    fresh = fresh_log(log)
    assert fresh.meta["world"] == "corridor" and fresh.meta["seed"] != 3
    assert fresh.rig == log.rig and fresh.meta["resolution_m"] == RES_M
    assert not np.array_equal(
        fresh.ranges_m[: len(log.ranges_m)], log.ranges_m[: len(fresh.ranges_m)]
    )


# -- bad input ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"mode": "lost"}, "mode must be one of"),
        ({"particles": 0}, "particles must be an integer"),
        ({"min_particles": 0}, "min_particles must be an integer"),
        ({"resample_threshold": 2.0}, "resample_threshold must lie in"),
    ],
)
def test_bad_settings_are_refused(kwargs, message) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(InvalidInputError, match=message):
        MclSettings(**kwargs)


def test_bad_models_are_refused() -> None:
    with pytest.raises(InvalidInputError, match="sum to 1"):
        BeamModel(z_hit=0.9)
    with pytest.raises(InvalidInputError, match="z_rand > 0"):
        LikelihoodField(z_hit=1.0, z_rand=0.0)


def test_tracking_without_a_start_is_refused() -> None:
    log = simulate("corridor", seed=0, resolution_m=RES_M, duration_s=1.0)
    blind = type(log)(rig=log.rig, times_s=log.times_s, odom_poses=log.odom_poses,
                      ranges_m=log.ranges_m)  # fmt: skip
    with pytest.raises(InvalidInputError, match="needs a start pose"):
        localise(worlds.ideal_map("corridor", resolution_m=RES_M), blind)


# -- CLI ----------------------------------------------------------------------------------------


def test_cli_localise_prints_json_and_writes_files(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    from mapbench.cli import main
    from mapbench.logs.carmen import write_carmen

    log = simulate("corridor", seed=2, resolution_m=RES_M, duration_s=20.0)
    write_carmen(log, tmp_path / "run.log")
    worlds.ideal_map("corridor", resolution_m=RES_M).write(tmp_path / "map.npz")
    argv = [str(tmp_path / "map.npz"), str(tmp_path / "run.log"), "--particles", "200",
            "--min-particles", "100", "--json", "--plot", str(tmp_path / "f.png"),
            "--tum", str(tmp_path / "t"), "--same-log"]  # fmt: skip
    assert main(["localise", *argv]) == 0
    out = json.loads(capsys.readouterr().out)
    # The map is the ideal itself and the same log and seed drive both runs: no gap at all.
    assert out["gap"]["ate_position_m"] == 0.0
    assert out["built"]["ate_position_m"] < 0.3
    assert out["log"]["localised_with"] == "the log itself"
    assert (tmp_path / "f.png").stat().st_size > 0
    t, p = read_tum(tmp_path / "t-map.txt")
    assert len(t) == log.steps and p.shape == (log.steps, 3)


def test_cli_localise_bad_input_is_one_line(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    from mapbench.cli import main

    (tmp_path / "run.log").write_text("")
    worlds.ideal_map("corridor", resolution_m=RES_M).write(tmp_path / "map.npz")
    code = main(["localise", str(tmp_path / "map.npz"), str(tmp_path / "run.log")])
    err = capsys.readouterr().err
    assert code == 1 and err.startswith("mapbench: error:") and err.count("\n") == 1


# -- suites -------------------------------------------------------------------------------------

LOCALISE_SUITE = """
name = "loc"
seeds = 1
localisation = ["true"]
[worlds]
names = ["corridor"]
resolution_m = 0.1
[paradigms]
names = ["matthies-elfes"]
[sim]
duration_s = 30.0
[localise]
particles = 200
min_particles = 100
"""


def test_a_suite_with_a_localise_table_records_the_gap(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from mapbench.bench import loads, run_suite
    from mapbench.bench.store import flat_metrics
    from mapbench.bench.suite import expand

    suite = loads(LOCALISE_SUITE)
    assert suite.localise == {"mode": "tracking", "model": "likelihood_field", "particles": 200,
                              "min_particles": 100, "sigma_hit_m": 0.15}  # fmt: skip
    plain = loads(LOCALISE_SUITE.split("[localise]")[0])
    # The table changes the run ids of its suite only.
    assert plain.localise is None
    assert expand(suite)[0].run_id != expand(plain)[0].run_id
    db = run_suite(suite, jobs=1, output=tmp_path)
    import sqlite3

    row = sqlite3.connect(db).execute("SELECT status, error, metrics_json FROM runs").fetchone()
    assert row[0] == "ok", row[1]
    m = flat_metrics(json.loads(row[2]))
    assert m["localise_gap_ate_position_m"] == pytest.approx(
        m["localise_ate_position_m"] - m["localise_ideal_ate_position_m"]
    )
    # The fresh run's log sits beside the building log, under the fresh seed.
    assert len(list((tmp_path / "logs").glob("corridor-*.log.gz"))) == 2


@pytest.mark.parametrize(
    ("table", "key"),
    [("mode = 'lost'", "localise.mode"), ("particles = 0", "localise.particles"),
     ("sigma_hit_m = -1", "localise.sigma_hit_m"), ("speed = 1", "localise.speed")],
)  # fmt: skip
def test_bad_localise_tables_name_the_key(table: str, key: str) -> None:
    from mapbench.bench import loads
    from mapbench.errors import FileFormatError

    text = LOCALISE_SUITE.replace("particles = 200", table)
    with pytest.raises(FileFormatError, match=key.replace(".", r"\.")):
        loads(text)
