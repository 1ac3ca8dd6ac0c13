"""Readers for the real robot logs mapbench is tested on (``shared/data/logs``, described in
its README): the Radish "corrected" CARMEN laser logs and Udacity's 8-sonar log."""

from __future__ import annotations

import math
import os

import numpy as np

from mapbench.errors import FileFormatError
from mapbench.logs.carmen import CarmenFile, Table, assemble, check_max_range
from mapbench.logs.core import (
    MAX_LOG_BYTES,
    POSE_LIMIT,
    TIME_LIMIT_S,
    between,
    check_limit,
    finite_in,
    lines_of,
    numbers,
    read_text,
    remove_mount,
    wrap,
)
from mapbench.logs.sensorlog import SensorLog, SensorRig, Transducer

__all__ = [
    "UDACITY_SONAR",
    "odometry_is_corrected",
    "radish_from",
    "read_radish",
    "read_udacity_sonar",
]


def read_radish(
    path: str | os.PathLike[str],
    *,
    max_range_m: float | None = None,
    strict: bool = False,
    order: str = "file",
    max_bytes: int = MAX_LOG_BYTES,
) -> SensorLog:
    """Read a Radish "corrected" CARMEN laser log (the Intel and ACES logs).

    Parameters
    ----------
    path : str or path-like
        A CARMEN log of FLASER and ODOM lines, ``.gz`` or plain.
    max_range_m : float, optional
        As in :func:`~mapbench.logs.carmen.read_carmen`: by default the largest reading,
        the no-return value (81.83 m in the Intel log, 50 m in the ACES log).
    strict : bool
        Raise at the first malformed line instead of skipping it.
    order : {"file", "time", "refuse"}
        What to do with backward timestamps, as in :func:`~mapbench.logs.carmen.read_carmen`
        (by default the file's order, which is the scans' order in the Intel log).
    max_bytes : int
        Most bytes of text read, decompressed.

    Returns
    -------
    SensorLog
        One step per FLASER line (``meta["out_of_order"]`` counts the lines whose timestamp
        goes backwards): a 180-beam laser rig over -90..+90 degrees, the corrected poses (the
        FLASER ``x y theta``) as true poses, and the robot's odometry as ``odom_poses``.
        ``meta["odom_source"]`` says how the odometry was found (below) and
        ``meta["odom_copies"]`` counts the ODOM lines left out as copies of corrected poses.

    Notes
    -----
    The Radish README describes ``odom_x odom_y odom_theta`` on a FLASER line as the raw
    odometry; where they differ from ``x y theta`` they are used (``odom_source ==
    "line"``). In the Intel and ACES files they do not: both are the corrected pose, and the
    ODOM stream restarts from the corrected pose after every scan (each FLASER line is
    followed by an ODOM line repeating its pose with a zero or garbage timestamp, then ODOM
    lines that move on from it). The raw odometry is then rebuilt (``odom_source ==
    "reconstructed"``): the motion the odometry measured between scans ``k - 1`` and ``k``
    is the last ODOM pose before scan ``k`` seen from corrected pose ``k - 1``,
    ``inverse(C[k-1]) * P_last[k]``, and these increments are chained from the last ODOM pose
    before the first scan (the odometry since the robot started). File order decides which
    ODOM lines lie between two scans, as their timestamps go backwards in places.

    References
    ----------
    .. [1] A. Howard and N. Roy, The Robotics Data Set Repository (Radish), 2003,
       http://radish.sourceforge.net/ (the Intel Research Lab and ACES building logs).
    """
    check_max_range(max_range_m)
    text = read_text(path, max_bytes=check_limit(max_bytes, "max_bytes"))
    return radish_from(CarmenFile(path, text), max_range_m=max_range_m, strict=strict, order=order)


def odometry_is_corrected(cf: CarmenFile) -> bool:
    """Whether a parsed CARMEN log is a Radish "corrected" log whose FLASER odometry was
    replaced by the corrected poses: FLASER lines (and no other readings, no TRUEPOS lines,
    no mapbench header) whose two pose triplets are equal on every line, and ODOM lines."""
    if cf.counts["SONAR"] or cf.counts["ROBOTLASER1"] or cf.counts["TRUEPOS"]:
        return False
    if "mapbench_rig_kind" in cf.params or not cf.counts["FLASER"]:
        return False
    table = cf.readings("FLASER", None)
    return (
        len(table) > 0
        and len(cf.poses("ODOM")) > 0
        and np.array_equal(table.data["world"], table.data["odom"])
    )


def radish_from(
    cf: CarmenFile, *, max_range_m: float | None, strict: bool, order: str
) -> SensorLog:
    """:func:`read_radish` of a parsed file."""
    table = cf.readings("FLASER", None)
    odom_lines = cf.poses("ODOM")
    odometry = None
    corrected_odometry = (
        len(table) > 0
        and len(odom_lines) > 0
        and np.array_equal(table.data["world"], table.data["odom"])
    )
    if corrected_odometry:
        mount = cf.flaser_mount()
        copies = _corrected_copies(table, odom_lines)

        def odometry(rows: Table) -> np.ndarray:
            corrected = remove_mount(rows.data["world"], mount)
            return _chain_odometry(rows.lines, corrected, odom_lines.take(~copies))

    log = assemble(
        cf, sensor="laser", strict=strict, order=order, pose="line", rig=None,
        max_range_m=max_range_m, odometry=odometry,
    )  # fmt: skip
    log.meta["format"] = "radish-corrected"
    log.meta["odom_copies"] = int(copies.sum()) if corrected_odometry else 0
    return log


def _corrected_copies(flaser: Table, odom: Table) -> np.ndarray:
    """ODOM lines that directly follow a FLASER line and repeat its pose."""
    if not len(flaser):
        return np.zeros(len(odom), bool)
    k = np.minimum(np.searchsorted(flaser.lines, odom.lines - 1), len(flaser) - 1)
    follows = flaser.lines[k] == odom.lines - 1
    return follows & (odom.data["pose"] == flaser.data["world"][k]).all(axis=1)


def _chain_odometry(scan_lines: np.ndarray, corrected: np.ndarray, odom: Table) -> np.ndarray:
    """Raw odometry at each scan from ODOM segments that restart at the corrected poses."""
    poses = odom.data["pose"]
    last = np.searchsorted(odom.lines, scan_lines) - 1  # last ODOM line before each scan
    has = last >= 0
    has[1:] &= odom.lines[np.maximum(last[1:], 0)] > scan_lines[:-1]
    steps = np.zeros_like(corrected)
    later = np.flatnonzero(has[1:]) + 1
    steps[later] = between(corrected[later - 1], poses[last[later]])
    start = poses[last[0]] if has[0] else corrected[0]
    theta = start[2] + np.concatenate([[0.0], np.cumsum(steps[1:, 2])])
    c, s = np.cos(theta[:-1]), np.sin(theta[:-1])
    dx = c * steps[1:, 0] - s * steps[1:, 1]
    dy = s * steps[1:, 0] + c * steps[1:, 1]
    x = start[0] + np.concatenate([[0.0], np.cumsum(dx)])
    y = start[1] + np.concatenate([[0.0], np.cumsum(dy)])
    return np.stack([x, y, wrap(theta)], axis=1)


#: The Udacity 8-sonar ring: bearings -90, -37.5, -22.5, -7.5, 7.5, 22.5, 37.5 and 90 degrees,
#: all at the robot's centre (the data give no positions); 20 degree beams (the opening angle
#: ``beta = 20`` of the inverse sensor model in Udacity's own mapping code; the data's README
#: gives none); 0.17 to 5 m (the README's sensor limits).
UDACITY_SONAR = SensorRig(
    name="udacity-sonar8",
    kind="sonar",
    transducers=tuple(
        Transducer(0.0, 0.0, math.radians(b))
        for b in (-90.0, -37.5, -22.5, -7.5, 7.5, 22.5, 37.5, 90.0)
    ),
    beam_width_rad=math.radians(20.0),
    min_range_m=0.17,
    max_range_m=5.0,
)

_UDACITY_NO_ECHO_MM = 5110.0
# Every value of the Udacity files [mm, ms, tenths of a degree] is at most this in size:
# 1e9 m and 1e9 s once converted (the limits of mapbench.logs.core).
_UDACITY_LIMIT = min(POSE_LIMIT, TIME_LIMIT_S) * 1000
_UDACITY_MAX_MM = 5000.0


def read_udacity_sonar(
    measurement_path: str | os.PathLike[str], poses_path: str | os.PathLike[str]
) -> SensorLog:
    """Read Udacity's 8-sonar log: a measurement file and a poses file joined on time.

    Parameters
    ----------
    measurement_path : str or path-like
        Rows ``t r_0 .. r_7``: the 8 ranges in millimetres, 5110 for no echo.
    poses_path : str or path-like
        Rows ``t x y theta``: x and y in millimetres, theta in tenths of a degree.

    Returns
    -------
    SensorLog
        One step per timestamp found in both files, in time order, with rig
        :data:`UDACITY_SONAR`. Ranges in metres; 5110 mm, and readings beyond the 5000 mm
        sensor limit (5010..5100 mm, which Udacity's mapping code ignores too), are no-echo
        readings at 5 m. The given poses are exact (README), so they are the true poses and,
        there being no odometry, the odometry poses as well. ``meta`` counts
        ``unmatched_measurements`` and ``unmatched_poses`` (rows without a partner),
        ``no_echo_readings`` (5110), ``beyond_limit_readings`` and ``out_of_order`` rows.

    Raises
    ------
    FileFormatError
        For a row that is not 9 (or 4) finite numbers, or a repeated timestamp, naming the
        file and line.

    Notes
    -----
    The README gives no unit for ``t``; its steps of about 215 and 430 fit milliseconds
    (a 2 to 5 Hz ring), so times are ``t / 1000`` seconds (``meta["time_unit"]``).

    References
    ----------
    .. [1] Udacity, RoboND-OccupancyGridMappingAlgorithm (MIT licence),
       https://github.com/udacity/RoboND-OccupancyGridMappingAlgorithm
    """
    mt, measurements = _read_rows(measurement_path, 9, nonnegative=slice(1, 9))
    pt, poses = _read_rows(poses_path, 4)
    common, mi, pi = np.intersect1d(mt, pt, assume_unique=True, return_indices=True)
    raw = measurements[mi, 1:]
    beyond = (raw > _UDACITY_MAX_MM) & (raw != _UDACITY_NO_ECHO_MM)
    no_echo = beyond | (raw == _UDACITY_NO_ECHO_MM)
    ranges = np.where(no_echo, UDACITY_SONAR.max_range_m, raw / 1000.0)
    p = poses[pi]
    robot = np.stack([p[:, 1] / 1000.0, p[:, 2] / 1000.0, np.radians(p[:, 3] / 10.0)], axis=1)
    meta = {
        "source": f"{os.fspath(measurement_path)} + {os.fspath(poses_path)}",
        "format": "udacity-sonar",
        "time_unit": "ms (assumed)",
        "odom_source": "poses file (the data have no odometry)",
        "unmatched_measurements": len(mt) - len(common),
        "unmatched_poses": len(pt) - len(common),
        "no_echo_readings": int((raw == _UDACITY_NO_ECHO_MM).sum()),
        "beyond_limit_readings": int(beyond.sum()),
        "out_of_order": int((np.diff(mt) < 0).sum()),
    }
    return SensorLog(
        rig=UDACITY_SONAR,
        times_s=common / 1000.0,
        odom_poses=robot,
        ranges_m=ranges,
        true_poses=robot,
        no_echo=no_echo,
        meta=meta,
    )


def _read_rows(
    path: str | os.PathLike[str], width: int, *, nonnegative: slice = slice(0, 0)
) -> tuple[np.ndarray, np.ndarray]:
    """The rows of a whitespace-separated table of ``width`` numbers, and column 0. Every
    value is finite and at most :data:`_UDACITY_LIMIT` in size (so that, in metres and
    seconds, poses and times are inside the limits of :mod:`mapbench.logs.core`), the
    columns ``nonnegative`` are >= 0, and column 0 does not repeat."""
    text = read_text(path)
    rows, lines = [], []
    for number, line in enumerate(lines_of(text), 1):
        tokens = line.split()
        if not tokens:
            continue
        if len(tokens) != width:
            raise FileFormatError(path, f"expected {width} numbers, got {len(tokens)}", line=number)
        rows.append(tokens)
        lines.append(number)
    values = np.empty((len(rows), width))
    for i, tokens in enumerate(rows):
        try:
            values[i] = numbers([tokens], width)[0]
        except ValueError:
            values[i] = np.nan
        if not finite_in(values[i : i + 1], -_UDACITY_LIMIT, _UDACITY_LIMIT)[0]:
            raise FileFormatError(
                path, f"expected {width} finite numbers within +-{_UDACITY_LIMIT:g}", line=lines[i]
            )
        if (values[i, nonnegative] < 0).any():
            raise FileFormatError(path, "a range is negative", line=lines[i])
    t = values[:, 0]
    unique, counts = np.unique(t, return_counts=True)
    if (counts > 1).any():
        repeated = np.flatnonzero(t == unique[counts > 1][0])[1]
        raise FileFormatError(path, f"timestamp {t[repeated]:g} repeats", line=lines[repeated])
    return t, values
