"""Robot motion: driving a differential-drive robot along a path, and the odometry motion
model that turns its true motion into drifting odometry."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mapbench.errors import InvalidInputError

__all__ = ["OdometryNoise", "drive", "sample_odometry"]


def _wrap(a: np.ndarray | float) -> np.ndarray | float:
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


@dataclass(frozen=True)
class OdometryNoise:
    """The four noise parameters of the odometry motion model (Thrun, Burgard and Fox,
    "Probabilistic Robotics", MIT Press 2005, section 5.4, table 5.6), all >= 0:

    - ``a1``: rotation noise from rotation [rad²/rad²],
    - ``a2``: rotation noise from translation [rad²/m²],
    - ``a3``: translation noise from translation [m²/m²],
    - ``a4``: translation noise from rotation [m²/rad²].

    The defaults are a Pioneer-like wheel odometry: a few percent of each motion.
    """

    a1: float = 0.002
    a2: float = 0.001
    a3: float = 0.002
    a4: float = 0.0005

    def __post_init__(self) -> None:
        for name in ("a1", "a2", "a3", "a4"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise InvalidInputError(f"odometry noise {name} must be finite and >= 0, got {v!r}")

    @classmethod
    def parse(cls, text: str) -> OdometryNoise:
        """From ``"a1,a2,a3,a4"``."""
        parts = text.split(",")
        if len(parts) != 4:
            raise InvalidInputError(f"odometry noise takes four numbers a1,a2,a3,a4, got {text!r}")
        try:
            return cls(*(float(p) for p in parts))
        except ValueError:
            raise InvalidInputError(f"odometry noise must be numbers, got {text!r}") from None

    def as_tuple(self) -> tuple[float, float, float, float]:
        """``(a1, a2, a3, a4)``."""
        return (self.a1, self.a2, self.a3, self.a4)


def sample_odometry(
    true_poses: np.ndarray, noise: OdometryNoise, rng: np.random.Generator
) -> np.ndarray:
    """Odometry poses for a sequence of true poses: each step's true motion, decomposed into a
    rotation, a translation and a second rotation, is corrupted with zero-mean Gaussian noise of
    variance ``a1 rot1² + a2 trans²`` (rotations) and ``a3 trans² + a4 (rot1² + rot2²)``
    (translation), then integrated from the first true pose, so the error grows with the
    distance travelled (``sample_motion_model_odometry`` of Probabilistic Robotics, table 5.6,
    run forwards to generate readings).

    Parameters
    ----------
    true_poses : (T, 3) ndarray of float
    noise : OdometryNoise
    rng : numpy.random.Generator

    Returns
    -------
    (T, 3) ndarray of float64
        The odometry poses; the first equals the first true pose.
    """
    p = np.asarray(true_poses, np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or not np.isfinite(p).all():
        raise InvalidInputError("true_poses must be a finite (T, 3) array")
    d = np.diff(p, axis=0)
    trans = np.hypot(d[:, 0], d[:, 1])
    heading = np.where(trans > 1e-12, np.arctan2(d[:, 1], d[:, 0]), p[:-1, 2])
    rot1 = _wrap(heading - p[:-1, 2])
    rot2 = _wrap(d[:, 2] - rot1)
    a1, a2, a3, a4 = noise.as_tuple()
    n = len(d)
    z = rng.standard_normal((n, 3))
    rot1_hat = rot1 - z[:, 0] * np.sqrt(a1 * rot1**2 + a2 * trans**2)
    trans_hat = trans - z[:, 1] * np.sqrt(a3 * trans**2 + a4 * (rot1**2 + rot2**2))
    rot2_hat = rot2 - z[:, 2] * np.sqrt(a1 * rot2**2 + a2 * trans**2)
    out = np.empty_like(p)
    out[0] = p[0]
    x, y, th = p[0]
    for i in range(n):
        x += trans_hat[i] * math.cos(th + rot1_hat[i])
        y += trans_hat[i] * math.sin(th + rot1_hat[i])
        th = float(_wrap(th + rot1_hat[i] + rot2_hat[i]))
        out[i + 1] = (x, y, th)
    return out


def drive(
    waypoints: np.ndarray,
    *,
    start_theta_rad: float,
    speed_mps: float,
    turn_rate_radps: float,
    rate_hz: float,
    duration_s: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Poses of a differential-drive robot that follows a polyline: it turns on the spot to face
    the next waypoint at ``turn_rate_radps``, then drives straight at ``speed_mps``; poses are
    sampled at ``rate_hz``.

    Parameters
    ----------
    waypoints : (N, 2) ndarray of float
        World positions [m]; the first is the start.
    start_theta_rad : float
        Heading at the start.
    speed_mps, turn_rate_radps, rate_hz : float
        All > 0.
    duration_s : float, optional
        The run's length: cut short, or, when longer than the path, the robot waits at the last
        waypoint (default: until the last waypoint).

    Returns
    -------
    times_s : (T,) ndarray
    poses : (T, 3) ndarray of ``(x_m, y_m, theta_rad)``
    """
    for name, v in (("speed_mps", speed_mps), ("turn_rate_radps", turn_rate_radps),
                    ("rate_hz", rate_hz)):  # fmt: skip
        if not (math.isfinite(v) and v > 0):
            raise InvalidInputError(f"{name} must be finite and > 0, got {v}")
    w = np.asarray(waypoints, np.float64)
    if w.ndim != 2 or w.shape[1] != 2 or len(w) < 1 or not np.isfinite(w).all():
        raise InvalidInputError("waypoints must be a finite (N, 2) array with N >= 1")
    # Segments of motion: (kind, duration, start pose, amount).
    t_total = 0.0
    knots_t = [0.0]
    knots_p = [(w[0, 0], w[0, 1], start_theta_rad)]
    x, y, th = w[0, 0], w[0, 1], start_theta_rad
    for nx, ny in w[1:]:
        dist = math.hypot(nx - x, ny - y)
        if dist < 1e-9:
            continue
        want = math.atan2(ny - y, nx - x)
        turn = float(_wrap(want - th))
        if abs(turn) > 1e-12:
            t_total += abs(turn) / turn_rate_radps
            th = want
            knots_t.append(t_total)
            knots_p.append((x, y, th))
        t_total += dist / speed_mps
        x, y = nx, ny
        knots_t.append(t_total)
        knots_p.append((x, y, th))
    end = t_total if duration_s is None else float(duration_s)
    if end > t_total:
        knots_t.append(end)
        knots_p.append((x, y, th))
    times = np.arange(0.0, end + 1e-9, 1.0 / rate_hz)
    kt = np.asarray(knots_t)
    kp = np.asarray(knots_p)
    # Piecewise-linear in time; the heading is unwrapped so turns interpolate the short way.
    theta = np.unwrap(kp[:, 2])
    poses = np.stack(
        [np.interp(times, kt, kp[:, 0]), np.interp(times, kt, kp[:, 1]),
         _wrap(np.interp(times, kt, theta))],
        axis=1,
    )  # fmt: skip
    return times, poses
