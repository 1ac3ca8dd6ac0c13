"""The sensor log: the common currency between simulation, real data and map building.

A :class:`SensorLog` holds a :class:`SensorRig` (where each range sensor sits on the robot and
what it can measure) and, per step, the time, the true pose (when known), the odometry pose and
one range reading per transducer, with what the simulator knows of each reading's ground truth.
Files: CARMEN text logs (:mod:`mapbench.logs.carmen`) and ROS bags (:mod:`mapbench.logs.rosbag`).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mapbench.errors import InvalidInputError
from mapbench.logs.core import (
    BEAM_WIDTH_LIMIT_RAD,
    MOUNT_LIMIT,
    POSE_LIMIT,
    RANGE_LIMIT_M,
    TIME_LIMIT_S,
    finite_in,
    shown,
)

__all__ = ["PIONEER_3DX", "ReadingKind", "SensorLog", "SensorRig", "Transducer"]


class ReadingKind(enum.IntEnum):
    """What produced a reading (known in simulated logs only)."""

    #: Not known (real data).
    UNKNOWN = 0
    #: An echo straight back from the first surface on the beam.
    DIRECT = 1
    #: An echo that came back after one or more mirror reflections.
    MULTIPATH = 2
    #: An echo of a neighbouring transducer's ping.
    CROSSTALK = 3
    #: No echo: the reading is the maximum range, flagged.
    NONE = 4


@dataclass(frozen=True)
class Transducer:
    """A range sensor's pose on the robot, in the robot frame: ``x_m`` forward, ``y_m`` to
    the left, ``yaw_rad`` counter-clockwise from forward."""

    x_m: float
    y_m: float
    yaw_rad: float


@dataclass(frozen=True)
class SensorRig:
    """A ring (or fan) of range sensors on a robot.

    Parameters
    ----------
    name : str
        E.g. ``"pioneer3dx"``.
    kind : {"sonar", "laser"}
        A sonar has a wide cone and reflects specularly; a laser beam is a ray.
    transducers : tuple of Transducer
        One per reading, in reading order. A laser scanner is one transducer per beam, all at
        the scanner's position.
    beam_width_rad : float
        Full opening angle of each beam [rad] (0 for a laser ray).
    min_range_m, max_range_m : float
        Valid readings lie in [min, max]; a no-echo reading is reported as ``max_range_m``.
    robot_radius_m : float
        Radius of the robot's body [m].
    """

    name: str
    kind: str
    transducers: tuple[Transducer, ...]
    beam_width_rad: float
    min_range_m: float
    max_range_m: float
    robot_radius_m: float = 0.26

    def __post_init__(self) -> None:
        name = shown(self.name)
        if self.kind not in ("sonar", "laser"):
            raise InvalidInputError(
                f"SensorRig.kind must be 'sonar' or 'laser', got {shown(self.kind)}"
            )
        if not self.transducers:
            raise InvalidInputError("SensorRig needs at least one transducer")
        if not all(isinstance(t, Transducer) for t in self.transducers):
            raise InvalidInputError(f"SensorRig {name}: transducers must be Transducer objects")
        mounts = [(t.x_m, t.y_m, t.yaw_rad) for t in self.transducers]
        if not all(isinstance(v, (int, float)) for m in mounts for v in m):
            raise InvalidInputError(f"SensorRig {name}: transducer poses must be numbers")
        if not finite_in(np.array(mounts, np.float64), -MOUNT_LIMIT, MOUNT_LIMIT).all():
            raise InvalidInputError(
                f"SensorRig {name}: transducer poses must be finite and within "
                f"+-{MOUNT_LIMIT:g} m or rad"
            )
        values = [self.beam_width_rad, self.min_range_m, self.max_range_m, self.robot_radius_m]
        if not all(isinstance(v, (int, float)) for v in values):
            raise InvalidInputError(f"SensorRig {name}: widths and ranges must be numbers")
        if not all(math.isfinite(v) and v >= 0 for v in values):
            raise InvalidInputError(f"SensorRig {name}: widths and ranges must be >= 0")
        if self.beam_width_rad > BEAM_WIDTH_LIMIT_RAD:
            raise InvalidInputError(
                f"SensorRig {name}: beam_width_rad {self.beam_width_rad:g} is above 2 pi"
            )
        if self.max_range_m > RANGE_LIMIT_M or self.robot_radius_m > MOUNT_LIMIT:
            raise InvalidInputError(
                f"SensorRig {name}: max_range_m must be <= {RANGE_LIMIT_M:g} m and "
                f"robot_radius_m <= {MOUNT_LIMIT:g} m"
            )
        if not self.min_range_m < self.max_range_m:
            raise InvalidInputError(
                f"SensorRig {name}: min_range_m {self.min_range_m:g} must be below "
                f"max_range_m {self.max_range_m:g}"
            )

    @property
    def n(self) -> int:
        """Number of transducers."""
        return len(self.transducers)

    def poses(self) -> np.ndarray:
        """``(n, 3)`` array of ``(x_m, y_m, yaw_rad)`` in the robot frame."""
        return np.array([(t.x_m, t.y_m, t.yaw_rad) for t in self.transducers], np.float64)

    def to_dict(self) -> dict[str, Any]:
        """Plain values (for JSON and log headers)."""
        return {
            "name": self.name,
            "kind": self.kind,
            "transducers": self.poses().tolist(),
            "beam_width_rad": self.beam_width_rad,
            "min_range_m": self.min_range_m,
            "max_range_m": self.max_range_m,
            "robot_radius_m": self.robot_radius_m,
        }


def _pioneer() -> SensorRig:
    # DESIGN section 6: (x m, y m, yaw deg) of the 16 sonars of a Pioneer 3-DX.
    table = [
        (0.069, 0.136, 90), (0.114, 0.119, 50), (0.148, 0.078, 30), (0.166, 0.027, 10),
        (0.166, -0.027, -10), (0.148, -0.078, -30), (0.114, -0.119, -50), (0.069, -0.136, -90),
        (-0.157, -0.136, -90), (-0.203, -0.119, -130), (-0.237, -0.078, -150),
        (-0.255, -0.027, -170), (-0.255, 0.027, 170), (-0.237, 0.078, 150),
        (-0.203, 0.119, 130), (-0.157, 0.136, 90),
    ]  # fmt: skip
    return SensorRig(
        name="pioneer3dx",
        kind="sonar",
        transducers=tuple(Transducer(x, y, math.radians(d)) for x, y, d in table),
        beam_width_rad=math.radians(30.0),
        min_range_m=0.1,
        max_range_m=5.0,
        robot_radius_m=0.26,
    )


#: The Pioneer 3-DX's 16-sonar ring: 30 degree beams, 0.1 to 5 m.
PIONEER_3DX = _pioneer()


def _as_array(value: Any, shape: tuple[int, ...], dtype: Any, name: str) -> np.ndarray:
    with np.errstate(over="ignore"):  # beyond float32: inf, which the checks then see
        arr = np.array(value, dtype=dtype, order="C", copy=True)
    if arr.shape != shape:
        raise InvalidInputError(f"SensorLog.{name} must have shape {shape}, got {arr.shape}")
    arr.flags.writeable = False
    return arr


@dataclass(frozen=True, eq=False)
class SensorLog:
    """A robot run: per step a time, poses and one reading per transducer.

    Parameters
    ----------
    rig : SensorRig
    times_s : (T,) array of float
        Non-decreasing step times [s] (readers report logs whose timestamps run backwards,
        and keep the file's order or sort them). Every number lies in the ranges of
        :mod:`mapbench.logs.core`: times within 1e12 s, poses within 1e9 m (and rad),
        ranges in [0, 1e6] m.
    odom_poses : (T, 3) array of float
        Odometry pose ``(x_m, y_m, theta_rad)`` at each step, in the odometry frame.
    ranges_m : (T, n) array of float
        Readings [m], finite, >= 0; no-echo readings are ``rig.max_range_m``.
    true_poses : (T, 3) array of float, optional
        Ground-truth (or reference, e.g. corrected) poses in the world frame; NaN rows where
        unknown; None when the log has none.
    no_echo : (T, n) array of bool, optional
        Readings that had no echo (default: readings >= ``rig.max_range_m``).
    kinds : (T, n) array of uint8, optional
        :class:`ReadingKind` of each reading (default all UNKNOWN).
    true_ranges_m : (T, n) array of float, optional
        The true distance to the nearest surface along each transducer's axis (simulated logs).
    meta : dict
        Where the log came from, counts of skipped lines, etc.
    """

    rig: SensorRig
    times_s: np.ndarray
    odom_poses: np.ndarray
    ranges_m: np.ndarray
    true_poses: np.ndarray | None = None
    no_echo: np.ndarray | None = None
    kinds: np.ndarray | None = None
    true_ranges_m: np.ndarray | None = None
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        t = np.array(self.times_s, np.float64).ravel()
        steps, n = len(t), self.rig.n
        set_ = object.__setattr__
        set_(self, "times_s", _as_array(t, (steps,), np.float64, "times_s"))
        set_(self, "odom_poses", _as_array(self.odom_poses, (steps, 3), np.float64, "odom_poses"))
        set_(self, "ranges_m", _as_array(self.ranges_m, (steps, n), np.float32, "ranges_m"))
        if not finite_in(self.times_s, -TIME_LIMIT_S, TIME_LIMIT_S).all():
            raise InvalidInputError(
                f"SensorLog.times_s must be finite and within +-{TIME_LIMIT_S:g} s"
            )
        if (np.diff(self.times_s) < 0).any():
            raise InvalidInputError("SensorLog.times_s must be non-decreasing")
        if not finite_in(self.odom_poses, -POSE_LIMIT, POSE_LIMIT).all():
            raise InvalidInputError(
                f"SensorLog.odom_poses must be finite and within +-{POSE_LIMIT:g} (m, rad)"
            )
        if not finite_in(self.ranges_m, 0.0, RANGE_LIMIT_M).all():
            raise InvalidInputError(f"SensorLog.ranges_m must be in [0, {RANGE_LIMIT_M:g}] m")
        if self.true_poses is not None:
            true = _as_array(self.true_poses, (steps, 3), np.float64, "true_poses")
            known = ~np.isnan(true).all(axis=1)
            if not finite_in(true[known], -POSE_LIMIT, POSE_LIMIT).all():
                raise InvalidInputError(
                    "SensorLog.true_poses must be NaN rows (unknown) or finite and within "
                    f"+-{POSE_LIMIT:g} (m, rad)"
                )
            set_(self, "true_poses", true)
        no_echo = self.ranges_m >= self.rig.max_range_m if self.no_echo is None else self.no_echo
        set_(self, "no_echo", _as_array(no_echo, (steps, n), np.bool_, "no_echo"))
        kinds = np.zeros((steps, n), np.uint8) if self.kinds is None else self.kinds
        set_(self, "kinds", _as_array(kinds, (steps, n), np.uint8, "kinds"))
        if self.true_ranges_m is not None:
            set_(
                self,
                "true_ranges_m",
                _as_array(self.true_ranges_m, (steps, n), np.float32, "true_ranges_m"),
            )

    @property
    def steps(self) -> int:
        """Number of steps."""
        return len(self.times_s)

    @property
    def duration_s(self) -> float:
        """Time from the first step to the last [s]."""
        return float(self.times_s[-1] - self.times_s[0]) if self.steps else 0.0

    def summary(self) -> dict[str, Any]:
        """Steps, duration, sensors and the shares of reading kinds (for ``mapbench log info``)."""
        kinds = np.asarray(self.kinds)
        total = kinds.size
        shares = {
            k.name.lower(): float((kinds == k).sum()) / total if total else 0.0 for k in ReadingKind
        }
        out: dict[str, Any] = {
            "steps": self.steps,
            "duration_s": self.duration_s,
            "rig": self.rig.name,
            "sensor_kind": self.rig.kind,
            "transducers": self.rig.n,
            "has_true_poses": self.true_poses is not None,
            "no_echo_share": float(np.asarray(self.no_echo).mean()) if total else 0.0,
            "kind_shares": shares,
        }
        # The log's own figures above win over same-named entries of its meta.
        for key, value in self.meta.items():
            if key not in out and isinstance(value, (int, float, str)):
                out[key] = value
        return out
