"""Trajectories in the TUM RGB-D benchmark's text format, for evo and the TUM tools."""

from __future__ import annotations

import math
import os

import numpy as np

from mapbench.errors import FileFormatError, InvalidInputError

__all__ = ["read_tum", "write_tum"]


def write_tum(path: str | os.PathLike[str], times_s: np.ndarray, poses: np.ndarray) -> None:
    """Writes planar poses ``(T, 3)`` as TUM lines ``timestamp tx ty tz qx qy qz qw`` (J. Sturm
    et al., "A Benchmark for the Evaluation of RGB-D SLAM Systems", IROS 2012; the format evo
    reads with ``evo_ape tum``): ``tz = 0`` and the heading as the unit quaternion about z,
    ``(0, 0, sin(theta / 2), cos(theta / 2))``. Rows with NaN are left out.

    Examples
    --------
    >>> import io, tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "t.txt"
    >>> write_tum(p, np.array([0.0]), np.array([[1.0, 2.0, math.pi]]))
    >>> p.read_text()
    '0.000000000 1.000000000 2.000000000 0 0 0 1.000000000 0.000000000\\n'
    """
    t = np.asarray(times_s, np.float64).ravel()
    p = np.asarray(poses, np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) != len(t):
        raise InvalidInputError(f"poses must be (T, 3) with T = {len(t)}, got {p.shape}")
    lines = []
    for ti, (x, y, th) in zip(t, p, strict=True):
        if math.isnan(ti) or math.isnan(x) or math.isnan(y) or math.isnan(th):
            continue
        qz, qw = math.sin(th / 2), math.cos(th / 2)
        if qw < 0 or (qw == 0 and qz < 0):
            qz, qw = -qz, -qw  # one sign per rotation, qw >= 0
        lines.append(f"{ti:.9f} {x:.9f} {y:.9f} 0 0 0 {qz:.9f} {abs(qw):.9f}\n")
    with open(path, "w", encoding="utf-8") as f:
        f.writelines(lines)


def read_tum(path: str | os.PathLike[str]) -> tuple[np.ndarray, np.ndarray]:
    """Reads a TUM trajectory as ``(times_s (T,), poses (T, 3))``, the heading the rotation's
    yaw; ``#`` lines are comments."""
    times, poses = [], []
    with open(path, encoding="utf-8") as f:
        for number, line in enumerate(f, 1):
            text = line.strip()
            if not text or text.startswith("#"):
                continue
            parts = text.split()
            try:
                t, x, y, _z, qx, qy, qz, qw = (float(v) for v in parts)
            except ValueError:
                raise FileFormatError(path, "expected 8 numbers", line=number) from None
            if not all(math.isfinite(v) for v in (t, x, y, qx, qy, qz, qw)):
                raise FileFormatError(path, "numbers must be finite", line=number)
            yaw = math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
            times.append(t)
            poses.append((x, y, yaw))
    return np.asarray(times, np.float64), np.asarray(poses, np.float64).reshape(-1, 3)
