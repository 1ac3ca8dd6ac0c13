"""Robot motion and the odometry motion model."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mapbench import InvalidInputError
from mapbench.sim import OdometryNoise, drive, sample_odometry


def test_drive_by_hand() -> None:
    # (0,0) -> (1,0) -> (1,1) at 0.5 m/s and pi/2 rad/s, facing +x: 2 s along x, a quarter
    # turn of 1 s, 2 s along y: 5 s, 51 poses at 10 Hz.
    t, p = drive(
        np.array([(0.0, 0.0), (1.0, 0.0), (1.0, 1.0)]),
        start_theta_rad=0.0,
        speed_mps=0.5,
        turn_rate_radps=math.pi / 2,
        rate_hz=10.0,
    )
    assert len(t) == 51 and t[-1] == pytest.approx(5.0)
    np.testing.assert_allclose(p[10], (0.5, 0.0, 0.0), atol=1e-12)  # t = 1 s
    np.testing.assert_allclose(p[25], (1.0, 0.0, math.pi / 4), atol=1e-12)  # mid-turn
    np.testing.assert_allclose(p[-1], (1.0, 1.0, math.pi / 2), atol=1e-12)
    # duration cuts the run short.
    t2, _ = drive(np.array([(0.0, 0.0), (5.0, 0.0)]), start_theta_rad=0.0, speed_mps=1.0,
                  turn_rate_radps=1.0, rate_hz=10.0, duration_s=2.0)  # fmt: skip
    assert t2[-1] == pytest.approx(2.0)


def test_noiseless_odometry_is_the_true_path() -> None:
    _, p = drive(np.array([(0.0, 0.0), (2.0, 0.0), (2.0, 3.0), (0.0, 1.0)]), start_theta_rad=0.3,
                 speed_mps=0.4, turn_rate_radps=0.8, rate_hz=10.0)  # fmt: skip
    odo = sample_odometry(p, OdometryNoise(0, 0, 0, 0), np.random.default_rng(0))
    np.testing.assert_allclose(odo, p, atol=1e-9)


def test_translation_drift_grows_with_distance_as_the_model_says() -> None:
    # Straight runs of N steps of d metres with only a3: each step's translation error has
    # variance a3 d², so after N steps the x error has variance N a3 d² = a3 L d. Over 4000 runs
    # the sample variance lies within 10 % of that, and doubling the length doubles it.
    a3, d = 0.01, 0.05
    for steps in (100, 200):
        x = np.arange(steps + 1) * d
        poses = np.stack([x, np.zeros_like(x), np.zeros_like(x)], axis=1)
        rng = np.random.default_rng(steps)
        err = [sample_odometry(poses, OdometryNoise(0, 0, a3, 0), rng)[-1, 0] - x[-1]
               for _ in range(4000)]  # fmt: skip
        want = steps * a3 * d**2
        assert np.mean(err) == pytest.approx(0.0, abs=4 * math.sqrt(want / 4000))
        assert np.var(err) == pytest.approx(want, rel=0.1)


def test_rotation_noise_from_rotation() -> None:
    # Turning on the spot by 0.5 rad with only a1: with no translation the first rotation is
    # 0 and the second is the whole turn, so the heading error has variance a1 * 0.5².
    a1 = 0.04
    poses = np.array([(0.0, 0.0, 0.0), (0.0, 0.0, 0.5)])
    rng = np.random.default_rng(1)
    err = [
        sample_odometry(poses, OdometryNoise(a1, 0, 0, 0), rng)[-1, 2] - 0.5 for _ in range(20000)
    ]
    assert np.var(err) == pytest.approx(a1 * 0.25, rel=0.05)


def test_odometry_noise_parsing_and_errors() -> None:
    assert OdometryNoise.parse("0.1,0.2,0.3,0.4").as_tuple() == (0.1, 0.2, 0.3, 0.4)
    with pytest.raises(InvalidInputError, match="four numbers"):
        OdometryNoise.parse("0.1,0.2")
    with pytest.raises(InvalidInputError, match="a2 must be finite and >= 0"):
        OdometryNoise(0.1, -1.0, 0.0, 0.0)
    with pytest.raises(InvalidInputError, match="speed_mps"):
        drive(np.zeros((2, 2)), start_theta_rad=0.0, speed_mps=0.0, turn_rate_radps=1.0,
              rate_hz=10.0)  # fmt: skip


def test_seeded_odometry_is_reproducible() -> None:
    _, p = drive(np.array([(0.0, 0.0), (3.0, 1.0)]), start_theta_rad=0.0, speed_mps=0.3,
                 turn_rate_radps=0.5, rate_hz=10.0)  # fmt: skip
    a = sample_odometry(p, OdometryNoise(), np.random.default_rng(42))
    b = sample_odometry(p, OdometryNoise(), np.random.default_rng(42))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, p)
