"""CARMEN text logs, plain or gzipped: read and write.

A CARMEN log holds one message per line, ``NAME fields... ipc_timestamp ipc_hostname
logger_timestamp`` [1]_ [2]_. The lines mapbench reads (every one ends with those three
timestamp fields, left out here):

``ODOM``
    ``x y theta tv rv accel``: odometry pose [m, m, rad] and velocities.
``TRUEPOS``
    ``true_x true_y true_theta odom_x odom_y odom_theta``: ground truth and odometry, as
    CARMEN's simulator writes them.
``FLASER``
    ``n r_1 .. r_n x y theta odom_x odom_y odom_theta``: the front laser. ``x y theta`` is the
    laser's pose in the world frame as the logging system knew it (the localised pose; in the
    Radish "corrected" logs the corrected, reference pose), ``odom_*`` the robot's odometry
    pose.
``ROBOTLASER1``
    ``laser_type start_angle fov angular_res max_range accuracy remission_mode n r_1 .. r_n
    k rem_1 .. rem_k laser_x laser_y laser_theta robot_x robot_y robot_theta tv rv
    forward_safety_dist side_safety_dist turn_axis``: a laser with its settings; the older
    form without ``k rem_1 .. rem_k`` and ``turn_axis`` is read too. Both poses are in the
    odometry frame; their difference is the laser's mounting.
``SONAR``
    ``cone_angle n r_1 .. r_n x_1 y_1 theta_1 .. x_n y_n theta_n``, as CARMEN writes it
    (``carmen_logwrite_write_base_sonar``): the cone's width [rad], the ranges and each
    sonar's pose on the robot. mapbench appends ``x y theta odom_x odom_y odom_theta``, the
    robot's world pose and its odometry pose (as FLASER has them); a line without them
    (CARMEN's own) takes its odometry from the ODOM lines, interpolated.
``MAPBENCH_TRUTH``
    ``n kind_1 .. kind_n no_echo_1 .. no_echo_n true_range_1 .. true_range_n``, mapbench's
    own, right after the reading line it describes: each reading's
    :class:`~mapbench.logs.ReadingKind` (an integer), its no-echo flag (0 or 1) and the true
    distance along the transducer's axis [m] (``nan`` when unknown). Other CARMEN readers skip
    it as an unknown message.

``PARAM name value ...`` lines set parameters; mapbench reads ``robot_frontlaser_offset``,
``robot_frontlaser_side_offset``, ``robot_frontlaser_angular_offset``,
``laser_front_laser_resolution`` [deg] and ``robot_front_laser_max`` [m] for FLASER logs, and
writes its rig as ``mapbench_*`` parameters (see :func:`write_carmen`). Lines starting with
``#`` are comments.

References
----------
.. [1] CARMEN logger and playback, http://carmen.sourceforge.net/logger_playback.html
.. [2] CARMEN ``src/logger/writelog.c`` (the header it writes and the SONAR writer),
   http://carmen.sourceforge.net/
"""

from __future__ import annotations

import dataclasses
import gzip
import json
import math
import os
import re
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mapbench.errors import FileFormatError, InvalidInputError
from mapbench.logs.core import (
    BEAM_WIDTH_LIMIT_RAD,
    MAX_LOG_BYTES,
    MOUNT_LIMIT,
    POSE_LIMIT,
    RANGE_LIMIT_M,
    TIME_LIMIT_S,
    between,
    check_limit,
    compose,
    count_token,
    finite_in,
    interpolate,
    is_number,
    lines_of,
    numbers,
    plain_text,
    poses_ok,
    read_text,
    remove_mount,
    shown,
)
from mapbench.logs.sensorlog import ReadingKind, SensorLog, SensorRig, Transducer

__all__ = [
    "ORDERS",
    "POSE_SOURCES",
    "READING_TYPES",
    "TRUTH_LINE",
    "CarmenFile",
    "Table",
    "assemble",
    "read_carmen",
    "write_carmen",
]

#: Line types that become SensorLog steps, one step per line.
READING_TYPES = ("SONAR", "FLASER", "ROBOTLASER1")
#: mapbench's ground-truth line type (kinds, no-echo flags and true ranges of one step).
TRUTH_LINE = "MAPBENCH_TRUTH"
#: Values of ``read_carmen(pose=...)``.
POSE_SOURCES = ("auto", "truepos", "line", "none")
#: Values of ``read_carmen(order=...)``.
ORDERS = ("file", "time", "refuse")

_SENSORS = ("auto", "sonar", "laser")
_PARSED = frozenset({*READING_TYPES, "ODOM", "TRUEPOS", TRUTH_LINE})
# CARMEN message types (logger header and old formats) and GMapping's NEFF lines: known,
# not used, skipped without being counted as skipped.
_KNOWN_UNUSED = frozenset(
    {
        "PARAM", "SYNC", "COMMENT", "NEFF", "RLASER", "LASER3", "LASER4", "RAWLASER1",
        "RAWLASER2", "RAWLASER3", "RAWLASER4", "ROBOTLASER2", "REMISSIONFLASER",
        "REMISSIONRLASER", "REMISSIONLASER3", "REMISSIONLASER4", "POSITIONLASER", "NMEAGGA",
        "NMEARMC", "BUMPER", "SCANMARK", "IMU", "VECTORMOVE", "ROBOTVELOCITY",
        "FOLLOWTRAJECTORY", "BASEVELOCITY", "GPSNMEA",
    }
)  # fmt: skip
_REMEMBERED = 10  # malformed lines quoted in meta["malformed"]
_META_COMMENT = "# MAPBENCH_META "
_META_CHARS = 64 * 1024
_META_DEPTH = 8
_TYPE_CHARS = 40  # longer (unknown) message names are counted cut to this length
_SKIPPED_TYPES_SHOWN = 20
_OUTSIDE = "is not finite or outside"
_POSE_OUTSIDE = f"{_OUTSIDE} +-{POSE_LIMIT:g}"
_HOST = "mapbench"
_OTHER_WHITESPACE = re.compile(r"[^\S ]")  # what str.split() splits on, but a space
# Sonar poses [m, rad] on a SONAR line that differ from the first line's by more than this
# make a different rig (CARMEN prints them with 3 decimals, mapbench exactly).
_RIG_TOLERANCE = 1e-6


# --------------------------------------------------------------------------------------------
# Reading


def read_carmen(
    path: str | os.PathLike[str],
    *,
    sensor: str = "auto",
    strict: bool = False,
    order: str = "file",
    pose: str = "auto",
    rig: SensorRig | None = None,
    max_range_m: float | None = None,
    max_bytes: int = MAX_LOG_BYTES,
) -> SensorLog:
    """Read a CARMEN log (``.gz`` by suffix) into a :class:`~mapbench.logs.SensorLog`.

    Parameters
    ----------
    path : str or path-like
        The log; a name ending in ``.gz`` is gunzipped.
    sensor : {"auto", "sonar", "laser"}
        Which readings become steps: SONAR lines, or laser lines (ROBOTLASER1 when the log
        has any, else FLASER). ``"auto"``: the rig's kind when ``rig`` or the mapbench
        header gives one, else the only kind the log holds (both kinds: an error).
    strict : bool
        Raise :class:`~mapbench.errors.FileFormatError` at the first malformed line instead
        of skipping it.
    order : {"file", "time", "refuse"}
        What to do when reading timestamps go backwards (see Notes): ``"file"`` keeps the
        steps in file order and raises each backward timestamp to the latest one before it;
        ``"time"`` sorts the steps by timestamp (a stable sort); ``"refuse"`` raises,
        naming the first offending line.
    pose : {"auto", "truepos", "line", "none"}
        Where the true poses come from: ``"truepos"``, the TRUEPOS lines, interpolated
        linearly in time at each reading (held constant before the first and after the
        last); ``"line"``, the reading line's own world pose (FLASER and SONAR ``x y
        theta``; for a laser the robot pose is the laser pose less the laser's mounting),
        which is right for the Radish "corrected" logs and for logs mapbench writes;
        ``"none"``, no true poses. ``"auto"``: what the mapbench header declares, else
        ``"truepos"`` when the log has TRUEPOS lines, else ``"none"``.
    rig : SensorRig, optional
        The sensor rig, overriding the one in the mapbench header or derived from the lines
        (its transducer count must match the lines).
    max_range_m : float, optional
        Maximum range [m], overriding the header's, the ``robot_front_laser_max`` parameter
        and the default, the largest reading in the log (for a SICK laser log, its no-return
        value: 81.83 m in the Intel log).
    max_bytes : int
        Most bytes of text read (decompressed, for a ``.gz`` log; checked while reading):
        :data:`~mapbench.logs.core.MAX_LOG_BYTES` by default.

    Returns
    -------
    SensorLog
        One step per reading line. Odometry comes from the reading line (FLASER ``odom_*``,
        ROBOTLASER1 ``robot_*``, mapbench SONAR ``odom_*``), for CARMEN's own SONAR lines
        from the ODOM lines interpolated linearly in time (after sorting them by time).
        Readings at or beyond the maximum range are no-echo readings and hold the maximum
        range, unless a MAPBENCH_TRUTH line gives the flags. ``meta`` holds:

        - ``source``, ``format`` (``"carmen"``), ``reading_type``, ``true_pose_source``,
          ``odom_source`` (``"line"``, ``"ODOM"``, or ``"line+ODOM"`` for a mixture);
        - ``line_counts``: lines per type;
        - ``skipped_lines`` and ``skipped_types``: lines of unknown types, skipped;
        - ``malformed_lines`` and ``malformed`` (the first ten as ``"file:line: reason"``):
          lines of the types used that were skipped as malformed (wrong field count, not
          ASCII numbers, poses, timestamps or ranges outside the ranges of
          :mod:`mapbench.logs.core`, a rig that changes). Lines of reading types not used
          (FLASER when ROBOTLASER1 is read) are not checked;
        - ``out_of_order``: reading lines whose timestamp is earlier than the previous
          one's, ``largest_backward_s`` the largest such step back, ``order`` how the steps
          were ordered (``"file"`` or ``"time"``) and ``raised_timestamps`` how many
          timestamps ``order="file"`` raised; ``odom_out_of_order`` and
          ``truepos_out_of_order``: the same for ODOM and TRUEPOS lines (always sorted
          before interpolating);
        - the entries of the writer's ``# MAPBENCH_META`` comment (a JSON object of at most
          64 KiB, nested at most 8 deep) whose names the reader does not use itself: the
          reader's own entries are never overridden.

    Raises
    ------
    FileFormatError
        An unreadable file (not a regular file, or above ``max_bytes``), no reading lines,
        both sonar and laser lines with ``sensor="auto"``, backwards timestamps with
        ``order="refuse"``, a bad mapbench header, or with ``strict`` any malformed line; the
        message names the file and line.
    InvalidInputError
        For a bad argument.

    Notes
    -----
    Timestamps are the ``ipc_timestamp`` fields (when the message was made). A FLASER log
    with no mapbench header gets a laser rig of ``n`` beams spread evenly over 180 degrees,
    -90 to +90 (MRPT's reading of FLASER; GMapping steps 1 degree from -90), or at
    ``laser_front_laser_resolution`` degrees apart centred on the front, mounted at the
    ``robot_frontlaser_*offset`` parameters. A SONAR log gets its sonar poses and cone width
    from the first SONAR line. Such rigs have minimum range 0 and the maximum range above.

    Backward timestamps. Readings of one sensor reach the logger, and the file, in the order
    they were taken; a timestamp that goes backwards is the clock's error, not the order's.
    In the Radish Intel log the four scans whose timestamps go back (by 0.05 to 0.86 s) sit
    in the middle of turns whose heading runs monotonically in file order (scan 296: heading
    -1.17, -0.64, -0.08, -0.02 rad in file order; sorted by time it would go back and forth),
    so ``order="file"`` is the default: the order of the file, and timestamps made
    non-decreasing, which the SensorLog requires.

    Examples
    --------
    ``read_carmen("intel-corrected.log.gz", pose="line")`` gives 910 laser steps
    of 180 beams with the corrected poses as true poses
    (:func:`~mapbench.logs.real.read_radish` also rebuilds that log's raw odometry).
    """
    if sensor not in _SENSORS:
        raise InvalidInputError(f"sensor must be one of {_SENSORS}, got {sensor!r}")
    if pose not in POSE_SOURCES:
        raise InvalidInputError(f"pose must be one of {POSE_SOURCES}, got {pose!r}")
    if rig is not None and not isinstance(rig, SensorRig):
        raise InvalidInputError(f"rig must be a SensorRig, got {type(rig).__name__}")
    check_max_range(max_range_m)
    if order not in ORDERS:
        raise InvalidInputError(f"order must be one of {ORDERS}, got {shown(order)}")
    text = read_text(path, max_bytes=check_limit(max_bytes, "max_bytes"))
    return assemble(
        CarmenFile(path, text), sensor=sensor, strict=strict, order=order, pose=pose, rig=rig,
        max_range_m=max_range_m,
    )  # fmt: skip


def check_max_range(max_range_m: float | None) -> None:
    """A ``max_range_m`` argument: None or in (0, :data:`~mapbench.logs.core.RANGE_LIMIT_M`]."""
    if max_range_m is None:
        return
    if not (isinstance(max_range_m, (int, float)) and 0 < max_range_m <= RANGE_LIMIT_M):
        raise InvalidInputError(
            f"max_range_m must be in (0, {RANGE_LIMIT_M:g}] m, got {shown(max_range_m)}"
        )


@dataclass
class Table:
    """The valid lines of one type, in file order: line numbers, positions among the lines of
    their type, ``ipc_timestamp`` and decoded columns."""

    lines: np.ndarray
    index: np.ndarray
    t: np.ndarray
    data: dict[str, np.ndarray]

    def take(self, keep: np.ndarray) -> Table:
        return Table(
            self.lines[keep], self.index[keep], self.t[keep],
            {k: v[keep] for k, v in self.data.items()},
        )  # fmt: skip

    def __len__(self) -> int:
        return len(self.lines)


class CarmenFile:
    """A CARMEN log split into lines by type; decoding (vectorised per type) is on demand,
    and every malformed line found is remembered with its line number."""

    def __init__(self, path: str | os.PathLike[str], text: str) -> None:
        self.path = os.fspath(path)
        # Per type, (line number, the line's text without surrounding whitespace).
        self.records: dict[str, list[tuple[int, str]]] = {t: [] for t in _PARSED}
        self.counts: Counter[str] = Counter()
        self.skipped: Counter[str] = Counter()
        self.params: dict[str, str] = {}
        self.written_meta: dict[str, Any] = {}
        # For each MAPBENCH_TRUTH line, the (type, position) of the line just before it.
        self.truth_after: list[tuple[str, int] | None] = []
        self.problems: list[tuple[int, str]] = []
        self._decoded: dict[tuple, Table] = {}
        records = self.records
        kinds: list[str] = []
        previous: str | None = None  # the type of the line before, for MAPBENCH_TRUTH
        for number, raw in enumerate(lines_of(text), 1):
            # Only the type is split off here: most lines are split once, when decoded.
            head = raw.split(None, 1)
            if not head:
                continue
            kind = head[0] if len(head[0]) <= _TYPE_CHARS else head[0][:_TYPE_CHARS] + "..."
            if kind[0] == "#":
                comment = raw.strip()
                if comment.startswith(_META_COMMENT):
                    self._read_meta(number, comment[len(_META_COMMENT) :])
                continue
            kinds.append(kind)
            if kind in records:
                if kind == TRUTH_LINE:
                    self.truth_after.append(
                        (previous, len(records[previous]) - 1) if previous in records else None
                    )
                records[kind].append((number, raw.strip()))
                previous = kind
                continue
            previous = None
            if kind == "PARAM":
                tokens = raw.split()
                if len(tokens) >= 3:
                    self.params[tokens[1]] = tokens[2]
            elif kind not in _KNOWN_UNUSED:
                self.skipped[kind] += 1
        self.counts.update(kinds)

    def _read_meta(self, number: int, text: str) -> None:
        name = _META_COMMENT.strip()
        if len(text) > _META_CHARS:
            self.bad(number, f"{name} is longer than {_META_CHARS} characters")
            return
        if _json_depth(text) > _META_DEPTH:
            self.bad(number, f"{name} is nested deeper than {_META_DEPTH} levels")
            return
        try:
            value = json.loads(text)
        except ValueError:  # also the digit limit of int(): a 5000-digit integer
            value = None
        if isinstance(value, dict):
            self.written_meta.update(value)
        else:
            self.bad(number, f"{name} must be a JSON object")

    def bad(self, line: int, reason: str) -> None:
        self.problems.append((int(line), reason))

    def check_problems(self, strict: bool) -> tuple[int, list[str]]:
        """The count of malformed lines and the first few as "file:line: reason"; with
        ``strict``, raise at the earliest."""
        self.problems.sort()
        if strict and self.problems:
            line, reason = self.problems[0]
            raise FileFormatError(self.path, reason, line=line)
        shown = [f"{self.path}:{line}: {reason}" for line, reason in self.problems[:_REMEMBERED]]
        return len(self.problems), shown

    # -- decoding helpers -------------------------------------------------------------------

    def _numbers(self, rows: list[list[str]], lines: list[int], width: int, kind: str):
        """``(len(rows), width)`` floats and a mask of the rows that converted."""
        if not rows:
            return np.empty((0, width)), np.empty(0, bool)
        try:
            return numbers(rows, width), np.ones(len(rows), bool)
        except ValueError:
            pass  # find the rows at fault, one by one
        out = np.full((len(rows), width), np.nan)
        ok = np.ones(len(rows), bool)
        for i, row in enumerate(rows):
            try:
                out[i] = numbers([row], width)[0]
            except ValueError:
                token = next(t for t in row if not is_number(t))
                self.bad(lines[i], f"{kind}: {shown(token)} is not a number")
                ok[i] = False
        return out, ok

    def _reject(self, ok: np.ndarray, lines: np.ndarray, checks) -> None:
        """Clear ``ok`` where a check fails, reporting each row's first failure."""
        for failed, reason in checks:
            for i in np.flatnonzero(ok & failed):
                self.bad(lines[i], reason)
            ok &= ~failed

    def _table(self, kind, rows, lines, index, width, decode, checks, fixed=()) -> Table:
        """Convert ``rows`` of number tokens, decode columns, drop rows failing ``checks``
        and rows whose ``fixed`` columns (``(key, tolerance, what)``) differ from the first
        valid row's: the rig must not change within a log."""
        values, ok = self._numbers(rows, lines, width, kind)
        return self._checked(kind, values, ok, lines, index, decode, checks, fixed)

    def _checked(self, kind, values, ok, lines, index, decode, checks, fixed=()) -> Table:
        line_arr = np.asarray(lines, np.int64)
        data, t = decode(values)
        in_range = finite_in(t, -TIME_LIMIT_S, TIME_LIMIT_S)
        reason = f"{kind}: timestamp {_OUTSIDE} +-{TIME_LIMIT_S:g} s"
        self._reject(ok, line_arr, [(~in_range, reason)])
        self._reject(ok, line_arr, checks(data))
        for key, tolerance, what in fixed:
            if ok.any():
                column = data[key].reshape(len(t), -1)
                differs = (np.abs(column - column[np.flatnonzero(ok)[0]]) > tolerance).any(axis=1)
                self._reject(ok, line_arr, [(differs, f"{kind}: {what} the first line's")])
        table = Table(line_arr, np.asarray(index, np.int64), t, data)
        return table.take(ok)

    # -- the line types ---------------------------------------------------------------------

    def _cached(self, key: tuple, decode: Callable[[], Table]) -> Table:
        # Decoding twice would report each malformed line twice.
        if key not in self._decoded:
            self._decoded[key] = decode()
        return self._decoded[key]

    def poses(self, kind: str) -> Table:
        """ODOM (``pose``) or TRUEPOS (``pose``, ``odom``) lines."""
        return self._cached((kind,), lambda: self._poses(kind))

    def _split(self, kind: str) -> list[tuple[int, list[str]]]:
        return [(line, text.split()) for line, text in self.records[kind]]

    def _poses(self, kind: str) -> Table:
        def decode(v):
            if kind == "ODOM":
                return {"pose": v[:, 0:3]}, v[:, 6]
            return {"pose": v[:, 0:3], "odom": v[:, 3:6]}, v[:, 6]

        def checks(d):
            return [(~poses_ok(a), f"{kind}: pose {_POSE_OUTSIDE}") for a in d.values()]

        records = self.records[kind]
        values = _uniform_numbers([text for _, text in records], 10, range(1, 8))
        if values is not None:  # the usual case: one vectorised pass
            lines = [line for line, _ in records]
            ok = np.ones(len(records), bool)
            return self._checked(kind, values, ok, lines, range(len(records)), decode, checks)
        rows, lines, index = [], [], []
        for i, (line, tokens) in enumerate(self._split(kind)):
            if len(tokens) != 10:
                self.bad(line, f"{kind}: expected 10 fields, got {len(tokens)}")
                continue
            rows.append(tokens[1:8])
            lines.append(line)
            index.append(i)
        return self._table(kind, rows, lines, index, 7, decode, checks)

    def readings(self, kind: str, n: int | None) -> Table:
        """The reading lines of ``kind`` with ``ranges`` (m, n), ``world`` and ``odom``
        poses (m, 3; NaN when the line has none) and the per-type settings."""
        decode = {"SONAR": self._sonar, "FLASER": self._flaser, "ROBOTLASER1": self._robotlaser}
        return self._cached((kind, n), lambda: decode[kind](n))

    def _range_checks(self, kind: str, ranges: np.ndarray) -> list:
        return [
            (
                ~finite_in(ranges, 0.0, RANGE_LIMIT_M),
                f"{kind}: a range {_OUTSIDE} [0, {RANGE_LIMIT_M:g}] m",
            )
        ]

    def _pose_checks(self, kind: str, d: dict[str, np.ndarray], names=("world", "odom")) -> list:
        return [(~poses_ok(d[k]), f"{kind}: pose {_POSE_OUTSIDE}") for k in names]

    def _flaser(self, n: int | None) -> Table:
        rows, lines, index = [], [], []
        for i, (line, tokens) in enumerate(self._split("FLASER")):
            count = _count(tokens, 1)
            if count is None or count < 1:
                self.bad(line, "FLASER: field 2 must be the number of readings (an integer > 0)")
                continue
            if len(tokens) != count + 11:
                self.bad(
                    line, f"FLASER: {count} readings need {count + 11} fields, got {len(tokens)}"
                )
                continue
            n = count if n is None else n
            if count != n:
                self.bad(line, f"FLASER: {count} readings, the rig has {n}")
                continue
            rows.append(tokens[2:-2])
            lines.append(line)
            index.append(i)
        m = n or 0

        def decode(v):
            data = {"ranges": v[:, :m], "world": v[:, m : m + 3], "odom": v[:, m + 3 : m + 6]}
            return data, v[:, -1]

        def checks(d):
            return self._range_checks("FLASER", d["ranges"]) + self._pose_checks("FLASER", d)

        return self._table("FLASER", rows, lines, index, m + 7, decode, checks)

    def _robotlaser(self, n: int | None) -> Table:
        kind = "ROBOTLASER1"
        rows, lines, index = [], [], []
        for i, (line, tokens) in enumerate(self._split(kind)):
            count = _count(tokens, 8)
            if count is None or count < 1:
                self.bad(line, f"{kind}: field 9 must be the number of readings (an integer > 0)")
                continue
            if len(tokens) == count + 22:  # the old form: no remissions, no turn_axis
                poses = tokens[count + 9 : count + 15]
            else:
                k = _count(tokens, count + 9)
                if k is None or len(tokens) != count + k + 24:
                    self.bad(
                        line,
                        f"{kind}: {count} readings need {count + 24} fields plus the "
                        f"remissions, got {len(tokens)}",
                    )
                    continue
                poses = tokens[count + k + 10 : count + k + 16]
            n = count if n is None else n
            if count != n:
                self.bad(line, f"{kind}: {count} readings, the rig has {n}")
                continue
            rows.append(tokens[2:6] + tokens[9 : 9 + count] + poses + tokens[-3:-2])
            lines.append(line)
            index.append(i)
        m = n or 0

        def decode(v):
            data = {
                "settings": v[:, 0:4],  # start_angle, fov, angular_res, max_range
                "ranges": v[:, 4 : 4 + m],
                "world": v[:, 4 + m : 7 + m],
                "odom": v[:, 7 + m : 10 + m],
            }
            return data, v[:, -1]

        def checks(d):
            return [
                (
                    ~finite_in(d["settings"][:, :3], -MOUNT_LIMIT, MOUNT_LIMIT)
                    | ~finite_in(d["settings"][:, 3], -RANGE_LIMIT_M, RANGE_LIMIT_M),
                    f"{kind}: laser settings {_OUTSIDE} their ranges",
                ),
                *self._range_checks(kind, d["ranges"]),
                *self._pose_checks(kind, d),
            ]

        fixed = [("settings", 0.0, "laser settings differ from")]
        return self._table(kind, rows, lines, index, m + 11, decode, checks, fixed)

    def _sonar(self, n: int | None) -> Table:
        groups: dict[bool, tuple[list, list, list]] = {False: ([], [], []), True: ([], [], [])}
        for i, (line, tokens) in enumerate(self._split("SONAR")):
            count = _count(tokens, 2)
            if count is None or count < 1:
                self.bad(line, "SONAR: field 3 must be the number of sonars (an integer > 0)")
                continue
            if len(tokens) not in (4 * count + 6, 4 * count + 12):
                self.bad(
                    line,
                    f"SONAR: {count} sonars need {4 * count + 6} fields (CARMEN) or "
                    f"{4 * count + 12} (with poses), got {len(tokens)}",
                )
                continue
            n = count if n is None else n
            if count != n:
                self.bad(line, f"SONAR: {count} sonars, the rig has {n}")
                continue
            rows, lines, index = groups[len(tokens) == 4 * count + 12]
            rows.append(tokens[1:2] + tokens[3:-2])
            lines.append(line)
            index.append(i)
        m = n or 0
        tables = []
        for with_poses, (rows, lines, index) in groups.items():

            def decode(v, with_poses=with_poses):
                nan = np.full((len(v), 3), np.nan)
                data = {
                    "cone": v[:, 0],
                    "ranges": v[:, 1 : 1 + m],
                    "offsets": v[:, 1 + m : 1 + 4 * m].reshape(len(v), m, 3),
                    "world": v[:, 1 + 4 * m : 4 + 4 * m] if with_poses else nan,
                    "odom": v[:, 4 + 4 * m : 7 + 4 * m] if with_poses else nan,
                }
                return data, v[:, -1]

            def checks(d, with_poses=with_poses):
                found = [
                    (
                        ~finite_in(d["cone"], 0.0, BEAM_WIDTH_LIMIT_RAD),
                        f"SONAR: cone angle {_OUTSIDE} [0, 2 pi]",
                    ),
                    *self._range_checks("SONAR", d["ranges"]),
                    (
                        ~finite_in(d["offsets"], -MOUNT_LIMIT, MOUNT_LIMIT),
                        f"SONAR: a sonar pose {_OUTSIDE} +-{MOUNT_LIMIT:g}",
                    ),
                ]
                return found + (self._pose_checks("SONAR", d) if with_poses else [])

            width = 4 * m + (8 if with_poses else 2)
            fixed = [
                ("cone", 0.0, "cone angle differs from"),
                ("offsets", _RIG_TOLERANCE, "sonar poses differ from"),
            ]
            tables.append(self._table("SONAR", rows, lines, index, width, decode, checks, fixed))
        a, b = tables
        merged = Table(
            np.concatenate([a.lines, b.lines]),
            np.concatenate([a.index, b.index]),
            np.concatenate([a.t, b.t]),
            {k: np.concatenate([a.data[k], b.data[k]]) for k in a.data},
        )
        return merged.take(np.argsort(merged.index, kind="stable"))

    def truth(self, kind: str, table: Table, n: int) -> dict[str, np.ndarray]:
        """Kinds, no-echo flags and true ranges for the rows of ``table`` from the
        MAPBENCH_TRUTH lines that follow them; ``attached`` marks the rows that have one."""
        steps = len(table)
        out = {
            "attached": np.zeros(steps, bool),
            "kinds": np.zeros((steps, n), np.uint8),
            "no_echo": np.zeros((steps, n), bool),
            "true_ranges": np.full((steps, n), np.nan),
        }
        row_of = np.full(len(self.records[kind]), -1, np.int64)
        row_of[table.index] = np.arange(steps)
        rows, lines, targets = [], [], []
        for (line, tokens), previous in zip(self._split(TRUTH_LINE), self.truth_after, strict=True):
            if previous is None or previous[0] != kind:
                self.bad(line, f"{TRUTH_LINE}: must follow the {kind} line it describes")
                continue
            count = _count(tokens, 1)
            if count != n or len(tokens) != 3 * n + 5:
                self.bad(line, f"{TRUTH_LINE}: expected {n} readings in {3 * n + 5} fields")
                continue
            target = row_of[previous[1]]
            if target < 0:
                continue  # its reading line was malformed
            rows.append(tokens[2 : 2 + 3 * n] + tokens[-3:-2])
            lines.append(line)
            targets.append(target)
        values, ok = self._numbers(rows, lines, 3 * n + 1, TRUTH_LINE)
        kinds, flags, t = values[:, :n], values[:, n : 2 * n], values[:, -1]
        target_arr = np.asarray(targets, np.int64)
        valid_kinds = np.isin(kinds, [k.value for k in ReadingKind])
        true = values[:, 2 * n : 3 * n]
        self._reject(
            ok,
            np.asarray(lines, np.int64),
            [
                (~valid_kinds.all(axis=1), f"{TRUTH_LINE}: a kind is not one of 0..4"),
                (~np.isin(flags, (0, 1)).all(axis=1), f"{TRUTH_LINE}: a no-echo flag is not 0/1"),
                (t != table.t[target_arr], f"{TRUTH_LINE}: timestamp differs from its reading's"),
                (
                    ~(
                        np.isnan(true) | (true == np.inf) | ((true >= 0) & (true <= RANGE_LIMIT_M))
                    ).all(axis=1),
                    f"{TRUTH_LINE}: a true range is not nan, inf or in [0, {RANGE_LIMIT_M:g}] m",
                ),
            ],
        )
        target_arr = target_arr[ok]
        out["attached"][target_arr] = True
        out["kinds"][target_arr] = kinds[ok]
        out["no_echo"][target_arr] = flags[ok] == 1
        out["true_ranges"][target_arr] = values[ok, 2 * n : 3 * n]
        return out

    # -- parameters -------------------------------------------------------------------------

    def param_float(
        self,
        name: str,
        default: float | None = None,
        *,
        low: float = -RANGE_LIMIT_M,
        high: float = RANGE_LIMIT_M,
    ) -> float | None:
        """PARAM ``name`` as a number in ``[low, high]``, or ``default`` when absent."""
        if name not in self.params:
            return default
        text = self.params[name]
        value = float(text) if is_number(text) else math.nan
        if not low <= value <= high:  # also NaN
            raise FileFormatError(
                self.path,
                f"expected a number in [{low:g}, {high:g}], got {shown(text)}",
                field=f"PARAM {name}",
            )
        return value

    def flaser_mount(self) -> np.ndarray:
        """The front laser's ``(x, y, yaw)`` on the robot from CARMEN's parameters."""
        names = ("offset", "side_offset", "angular_offset")
        return np.array(
            [
                self.param_float(f"robot_frontlaser_{k}", 0.0, low=-MOUNT_LIMIT, high=MOUNT_LIMIT)
                for k in names
            ]
        )

    def header_rig(self) -> SensorRig | None:
        """The rig that :func:`write_carmen` wrote as ``mapbench_*`` parameters, if any."""
        p = self.params
        if "mapbench_rig_kind" not in p:
            return None
        try:
            transducers = tuple(
                Transducer(*(_header_number(v) for v in item.split(",", 2)))
                for item in p.get("mapbench_transducers", "").split(";")
            )
            return SensorRig(
                name=p.get("mapbench_rig_name", "rig"),
                kind=p["mapbench_rig_kind"],
                transducers=transducers,
                beam_width_rad=self.param_float("mapbench_beam_width_rad", 0.0),
                min_range_m=self.param_float("mapbench_min_range_m", 0.0),
                max_range_m=self.param_float("mapbench_max_range_m", math.nan),
                robot_radius_m=self.param_float("mapbench_robot_radius_m", 0.26),
            )
        except (TypeError, ValueError) as e:  # InvalidInputError is a ValueError
            raise FileFormatError(
                self.path, f"bad mapbench rig header: {e}", field="PARAM mapbench_*"
            ) from e


def assemble(
    cf: CarmenFile,
    *,
    sensor: str,
    strict: bool,
    order: str,
    pose: str,
    rig: SensorRig | None,
    max_range_m: float | None,
    odometry: Callable[[Table], np.ndarray] | None = None,
) -> SensorLog:
    """Assemble a SensorLog from a parsed file (the steps of :func:`read_carmen`, whose
    arguments these are). ``odometry``, given the valid reading rows in file order, replaces
    their odometry (the Radish reader rebuilds it so)."""
    header_rig = cf.header_rig()
    kind = _choose_kind(cf, sensor, rig, header_rig)
    laser_type = "ROBOTLASER1" if cf.counts["ROBOTLASER1"] else "FLASER"
    reading_type = "SONAR" if kind == "sonar" else laser_type
    if reading_type == "ROBOTLASER1" and pose == "line":
        raise InvalidInputError(
            "ROBOTLASER1 lines carry no world pose apart from odometry; use pose='truepos'"
        )
    given_rig = rig if rig is not None else header_rig if _fits(header_rig, kind) else None
    if given_rig is None and not cf.counts[reading_type]:
        wanted = "SONAR" if kind == "sonar" else "FLASER or ROBOTLASER1"
        raise FileFormatError(cf.path, f"no {wanted} lines")
    table = cf.readings(reading_type, given_rig.n if given_rig else None)
    if given_rig is None and not len(table):
        raise FileFormatError(cf.path, f"no valid {reading_type} lines to take the rig from")
    n = given_rig.n if given_rig else table.data["ranges"].shape[1]
    truth = cf.truth(reading_type, table, n)
    odom_lines = cf.poses("ODOM")
    truepos_lines = cf.poses("TRUEPOS")
    malformed_count, malformed = cf.check_problems(strict)

    steps_back = np.diff(table.t)
    backwards = np.flatnonzero(steps_back < 0)
    if len(backwards) and order == "refuse":
        i = backwards[0] + 1
        raise FileFormatError(
            cf.path,
            f"timestamp {float(table.t[i])!r} is earlier than the previous {reading_type} "
            f"line's {float(table.t[i - 1])!r} (line {table.lines[i - 1]}); keep the file's "
            "order (order='file', the CLI's default) or sort by time (order='time', --sort)",
            line=int(table.lines[i]),
        )
    # The steps' times: in file order made non-decreasing, or sorted (see read_carmen).
    times = np.maximum.accumulate(table.t) if order == "file" and len(table) else table.t

    mount = np.zeros(3)
    if given_rig is not None:
        final_rig = given_rig
        if reading_type == "FLASER":
            mount[:2] = final_rig.poses()[0, :2]
    else:
        final_rig, mount = _derive_rig(cf, reading_type, table, max_range_m)
    if max_range_m is not None and final_rig.max_range_m != max_range_m:
        final_rig = dataclasses.replace(final_rig, max_range_m=float(max_range_m))

    # Odometry: the line's own, else ODOM lines interpolated.
    odom = table.data["odom"].copy()
    needs = ~np.isfinite(odom).all(axis=1)
    odom_source = "line"
    if odometry is not None:
        odom = odometry(table)
        odom_source = "reconstructed"
    elif needs.any():
        if not len(odom_lines):
            raise FileFormatError(cf.path, f"{reading_type} lines without poses need ODOM lines")
        odom[needs] = interpolate(times[needs], odom_lines.t, odom_lines.data["pose"])
        odom_source = "ODOM" if needs.all() else "line+ODOM"

    # True poses.
    if pose == "auto":
        declared = cf.params.get("mapbench_true_poses")
        if declared in ("line", "none"):
            pose = declared
        else:
            pose = "truepos" if len(truepos_lines) else "none"
    true_poses = None
    if pose == "truepos":
        if not len(truepos_lines):
            raise FileFormatError(cf.path, "pose='truepos' but the log has no valid TRUEPOS lines")
        true_poses = interpolate(times, truepos_lines.t, truepos_lines.data["pose"])
    elif pose == "line":
        world = table.data["world"]
        if not np.isfinite(world).all():
            raise FileFormatError(cf.path, "pose='line' but some SONAR lines carry no pose")
        true_poses = remove_mount(world, mount)

    # Ranges: beyond the maximum is no echo, unless a truth line says otherwise.
    ranges = table.data["ranges"].copy()
    plain = ~truth["attached"]
    max_range = final_rig.max_range_m
    no_echo = np.where(plain[:, None], ranges >= max_range, truth["no_echo"])
    ranges[plain] = np.minimum(ranges[plain], max_range)
    with_true_ranges = truth["attached"].any() and cf.params.get("mapbench_true_ranges") != "no"

    sort = order == "time" and len(backwards)
    rows = np.argsort(table.t, kind="stable") if sort else np.arange(len(table))
    skipped = cf.skipped.most_common(_SKIPPED_TYPES_SHOWN)
    shown_types = {k for k, _ in skipped}
    meta = {
        "source": cf.path,
        "format": "carmen",
        "reading_type": reading_type,
        "true_pose_source": pose,
        "odom_source": odom_source,
        # Known types, and the most frequent unknown ones (a file could hold millions).
        "line_counts": {
            k: v for k, v in sorted(cf.counts.items()) if k not in cf.skipped or k in shown_types
        },
        "skipped_lines": sum(cf.skipped.values()),
        "skipped_types": dict(sorted(skipped)),
        "skipped_type_count": len(cf.skipped),
        "malformed_lines": malformed_count,
        "malformed": malformed,
        "out_of_order": len(backwards),
        "largest_backward_s": float(-steps_back.min()) if len(backwards) else 0.0,
        "order": "time" if order == "time" else "file",
        "raised_timestamps": int((times != table.t).sum()),
        "odom_out_of_order": int((np.diff(odom_lines.t) < 0).sum()),
        "truepos_out_of_order": int((np.diff(truepos_lines.t) < 0).sum()),
    }
    # The writer's entries come second to the reader's: a file cannot override its own
    # description (a "steps" entry there must not change the steps counted).
    meta.update({k: v for k, v in cf.written_meta.items() if k not in meta})
    return SensorLog(
        rig=final_rig,
        times_s=times[rows],
        odom_poses=odom[rows],
        ranges_m=ranges[rows],
        true_poses=None if true_poses is None else true_poses[rows],
        no_echo=no_echo[rows],
        kinds=truth["kinds"][rows],
        true_ranges_m=truth["true_ranges"][rows] if with_true_ranges else None,
        meta=meta,
    )


def _choose_kind(
    cf: CarmenFile, sensor: str, rig: SensorRig | None, header_rig: SensorRig | None
) -> str:
    if sensor != "auto":
        if rig is not None and rig.kind != sensor:
            raise InvalidInputError(f"sensor={sensor!r} but the rig is a {rig.kind} rig")
        return sensor
    if rig is not None:
        return rig.kind
    if header_rig is not None:
        return header_rig.kind
    sonar = cf.counts["SONAR"] > 0
    laser = cf.counts["FLASER"] + cf.counts["ROBOTLASER1"] > 0
    if sonar and laser:
        raise FileFormatError(
            cf.path, "holds both SONAR and laser lines; pass sensor='sonar' or sensor='laser'"
        )
    if not (sonar or laser):
        raise FileFormatError(cf.path, "no reading lines (SONAR, FLASER or ROBOTLASER1)")
    return "sonar" if sonar else "laser"


def _fits(rig: SensorRig | None, kind: str) -> bool:
    return rig is not None and rig.kind == kind


def _derive_rig(
    cf: CarmenFile, reading_type: str, table: Table, max_range_m: float | None
) -> tuple[SensorRig, np.ndarray]:
    """A rig from the lines and parameters, and the mounting ``(x, y, yaw)`` on the robot of
    the sensor whose world pose FLASER lines carry (zero for SONAR and ROBOTLASER1, whose
    lines carry robot poses)."""
    ranges = table.data["ranges"]
    n = ranges.shape[1]
    largest = float(ranges.max())
    mount = np.zeros(3)
    if reading_type == "SONAR":
        offsets = table.data["offsets"][0]
        transducers = tuple(Transducer(*map(float, row)) for row in offsets)
        beam_width = float(table.data["cone"][0])
        name, kind, default_max = "carmen-sonar", "sonar", largest
    elif reading_type == "FLASER":
        mount = cf.flaser_mount()
        resolution_deg = cf.param_float("laser_front_laser_resolution", low=0.0, high=360.0)
        if resolution_deg is not None:
            angles = (np.arange(n) - (n - 1) / 2) * math.radians(resolution_deg)
        else:
            angles = np.linspace(-math.pi / 2, math.pi / 2, n) if n > 1 else np.zeros(1)
        transducers = _fan(mount, angles)
        beam_width, name, kind = 0.0, "carmen-flaser", "laser"
        default_max = cf.param_float("robot_front_laser_max", largest)
    else:
        start, _fov, resolution, laser_max = table.data["settings"][0]
        laser_on_robot = between(table.data["odom"][:1], table.data["world"][:1])[0]
        transducers = _fan(laser_on_robot, start + resolution * np.arange(n))
        beam_width, name, kind = 0.0, "carmen-robotlaser1", "laser"
        default_max = laser_max if laser_max > 0 else largest
    max_range = max_range_m if max_range_m is not None else default_max
    if not max_range > 0:
        raise FileFormatError(cf.path, "cannot tell the maximum range; pass max_range_m")
    try:
        rig = SensorRig(
            name=name,
            kind=kind,
            transducers=transducers,
            beam_width_rad=beam_width,
            min_range_m=0.0,
            max_range_m=float(max_range),
        )
    except InvalidInputError as e:
        raise FileFormatError(cf.path, f"the {reading_type} lines make no sensor rig: {e}") from e
    return rig, mount


def _fan(mount: np.ndarray, angles: np.ndarray) -> tuple[Transducer, ...]:
    """Laser beams from one origin: ``angles`` [rad] relative to the mounting's yaw."""
    x, y, yaw = (float(v) for v in mount)
    return tuple(Transducer(x, y, yaw + float(a)) for a in angles)


# --------------------------------------------------------------------------------------------
# Writing


def write_carmen(log: SensorLog, path: str | os.PathLike[str]) -> None:
    """Write a :class:`~mapbench.logs.SensorLog` as a CARMEN log (gzipped if ``path`` ends
    in ``.gz``) that :func:`read_carmen` reads back to the same arrays and rig.

    Parameters
    ----------
    log : SensorLog
    path : str or path-like

    Raises
    ------
    InvalidInputError
        For a rig name with whitespace, a laser whose beams start from different points, or
        true poses with NaN rows (a CARMEN line's pose is a number).
    FileFormatError
        When the file cannot be written.

    Notes
    -----
    The file starts with CARMEN's header comments, a ``# MAPBENCH_META {json}`` comment with
    the JSON-serialisable entries of ``log.meta``, and ``PARAM`` lines for the rig:
    ``mapbench_rig_name``, ``mapbench_rig_kind``, ``mapbench_beam_width_rad``,
    ``mapbench_min_range_m``, ``mapbench_max_range_m``, ``mapbench_robot_radius_m``,
    ``mapbench_transducers`` (``x,y,yaw;x,y,yaw;...`` in the robot frame [m, m, rad]),
    ``mapbench_true_poses`` (``line`` or ``none``) and ``mapbench_true_ranges`` (``yes`` or
    ``no``); for a laser also CARMEN's ``robot_frontlaser_offset``,
    ``robot_frontlaser_side_offset``, ``robot_front_laser_max`` and, for evenly spaced
    beams, ``laser_front_laser_resolution``, so other CARMEN readers see the scanner.

    Each step is one line: a sonar rig's as a SONAR line, a laser's as a FLASER line (its
    beams must share one origin). The world pose on the line is the true pose when the log
    has one (as in the Radish corrected logs; TRUEPOS lines are not written), else the
    odometry pose; for a laser it is the laser's pose, the robot pose moved by the
    scanner's position. A MAPBENCH_TRUTH line follows each reading line when the log has
    true ranges, known reading kinds, or no-echo flags other than ``range >= max_range_m``.

    Ranges are written as float32 with 7 significant digits, or 9 where 7 do not read back to
    the same float32; poses and times as the shortest decimal that reads back to the same
    float64 (Python's ``repr``). So the arrays survive exactly, except the true poses of a
    laser mounted off the robot's centre, which go through a rotation and back (exact to
    within rounding, about 1e-16 of their size). A gzipped file has no timestamp in its
    header, so the same log gives the same bytes; it is compressed at zlib level 3 (on a
    10-minute simulated sonar run, 12 MB of text: 0.09 s and 8 % larger than level 9, which
    took 0.82 s, the longest part of writing a suite's log).
    """
    if not isinstance(log, SensorLog):
        raise InvalidInputError(f"write_carmen needs a SensorLog, got {type(log).__name__}")
    rig = log.rig
    if not rig.name or any(c.isspace() for c in rig.name):
        raise InvalidInputError(f"rig name {rig.name!r} must be non-empty, without whitespace")
    poses = rig.poses()
    mount = np.zeros(3)
    if rig.kind == "laser":
        if not (poses[:, :2] == poses[0, :2]).all():
            raise InvalidInputError("a laser rig's beams must share one origin to be written")
        mount[:2] = poses[0, :2]
    true_known = log.true_poses is not None
    if true_known and not np.isfinite(log.true_poses).all():
        # A reading line's pose must be finite; a log knows its true poses or it does not.
        raise InvalidInputError("true poses with NaN rows cannot be written to a CARMEN log")
    world = np.asarray(log.true_poses if true_known else log.odom_poses)
    if mount.any():
        world = compose(world, np.broadcast_to(mount, world.shape))
    ranges = np.asarray(log.ranges_m)
    kinds = np.asarray(log.kinds)
    no_echo = np.asarray(log.no_echo)
    with_truth = (
        log.true_ranges_m is not None
        or bool(kinds.any())
        or bool((no_echo != (ranges >= rig.max_range_m)).any())
    )
    out = [*_header(log, rig, poses, true_known)]
    times = list(map(repr, log.times_s.tolist()))
    range_text = _f32_text(ranges)
    pose_text = [" ".join(map(repr, row)) for row in np.hstack([world, log.odom_poses]).tolist()]
    n = rig.n
    if rig.kind == "sonar":
        prefix = f"SONAR {_num(rig.beam_width_rad)} {n} "
        offsets = " ".join(map(repr, poses.ravel().tolist()))
        body = [
            f"{prefix}{r} {offsets} {p} {t} {_HOST} {t}"
            for r, p, t in zip(range_text, pose_text, times, strict=True)
        ]
    else:
        body = [
            f"FLASER {n} {r} {p} {t} {_HOST} {t}"
            for r, p, t in zip(range_text, pose_text, times, strict=True)
        ]
    if with_truth:
        true_ranges = (
            np.full(ranges.shape, np.nan, np.float32)
            if log.true_ranges_m is None
            else np.asarray(log.true_ranges_m)
        )
        truth_text = [
            f"{TRUTH_LINE} {n} {' '.join(map(str, k))} {' '.join(map(str, e))} {r} {t} {_HOST} {t}"
            for k, e, r, t in zip(
                kinds.tolist(),
                no_echo.astype(np.uint8).tolist(),
                _f32_text(true_ranges),
                times,
                strict=True,
            )
        ]
        body = [line for pair in zip(body, truth_text, strict=True) for line in pair]
    out.extend(body)
    _write_text(Path(path), "\n".join(out) + "\n")


def _header(log: SensorLog, rig: SensorRig, poses: np.ndarray, true_known: bool) -> list[str]:
    lines = [
        "# CARMEN Logfile",
        "# file format is one message per line",
        "# message_name [message contents] ipc_timestamp ipc_hostname logger_timestamp",
        f"# message formats defined: PARAM {'SONAR' if rig.kind == 'sonar' else 'FLASER'} "
        f"{TRUTH_LINE}",
        "# PARAM param_name param_value",
        "# FLASER num_readings [range_readings] x y theta odom_x odom_y odom_theta",
        "# SONAR cone_angle num_sonars [sonar_reading] [sonar_offsets x y theta] "
        "x y theta odom_x odom_y odom_theta",
        f"# {TRUTH_LINE} num_readings [kind] [no_echo] [true_range]",
        "# written by mapbench; x y theta are the true poses when mapbench_true_poses is line",
    ]
    meta = {}
    for key, value in log.meta.items():
        try:
            json.dumps(value)
        except (TypeError, ValueError):
            continue
        meta[key] = value
    if meta:
        lines.append(_META_COMMENT + json.dumps(meta, sort_keys=True, allow_nan=True))
    params: dict[str, str] = {
        "mapbench_rig_name": rig.name,
        "mapbench_rig_kind": rig.kind,
        "mapbench_beam_width_rad": _num(rig.beam_width_rad),
        "mapbench_min_range_m": _num(rig.min_range_m),
        "mapbench_max_range_m": _num(rig.max_range_m),
        "mapbench_robot_radius_m": _num(rig.robot_radius_m),
        "mapbench_transducers": ";".join(",".join(map(repr, row)) for row in poses.tolist()),
        "mapbench_true_poses": "line" if true_known else "none",
        "mapbench_true_ranges": "no" if log.true_ranges_m is None else "yes",
    }
    if rig.kind == "laser":
        params["robot_frontlaser_offset"] = repr(float(poses[0, 0]))
        params["robot_frontlaser_side_offset"] = repr(float(poses[0, 1]))
        params["robot_front_laser_max"] = _num(rig.max_range_m)
        steps = np.diff(poses[:, 2])
        if len(steps) and np.allclose(steps, steps[0], rtol=0, atol=1e-9):
            params["laser_front_laser_resolution"] = repr(math.degrees(float(steps[0])))
    lines.extend(f"PARAM {k} {v} nohost 0" for k, v in params.items())
    return lines


def _num(value: float) -> str:
    """The shortest decimal that reads back to the same float64."""
    return repr(float(value))


def _f32_text(values: np.ndarray) -> list[str]:
    """Each row of float32 ``values`` (2-D) as space-separated decimals that read back
    exactly."""
    a = np.asarray(values, np.float32)
    flat = a.astype(np.float64).ravel().tolist()
    text = [f"{v:.7g}" for v in flat]
    back = np.array(text, dtype=np.float64).astype(np.float32) if text else np.empty(0, np.float32)
    same = (back == a.ravel()) | (np.isnan(back) & np.isnan(a.ravel()))
    for i in np.flatnonzero(~same):
        text[i] = f"{flat[i]:.9g}"
    width = a.shape[1]
    return [" ".join(text[i : i + width]) for i in range(0, len(text), width)]


#: zlib's level for gzipped logs (see :func:`write_carmen`).
GZIP_LEVEL = 3


def _write_text(path: Path, text: str) -> None:
    data = text.encode("utf-8")
    try:
        with open(path, "wb") as f:
            if path.suffix == ".gz":
                with gzip.GzipFile(
                    filename="", mode="wb", fileobj=f, mtime=0, compresslevel=GZIP_LEVEL
                ) as gz:
                    gz.write(data)
            else:
                f.write(data)
    except OSError as e:
        raise FileFormatError(path, f"cannot write: {e.strerror or e}") from e


# --------------------------------------------------------------------------------------------
# Shared helpers


def _uniform_numbers(texts: list[str], width: int, columns: range) -> np.ndarray | None:
    """The ``columns`` of lines that all hold ``width`` fields separated by single spaces,
    as floats, in one pass; None when some line does not (or a field is not a number), for
    the line-by-line path to find it."""
    if not texts or any(text.count(" ") != width - 1 for text in texts):
        return None
    joined = " ".join(texts)
    if _OTHER_WHITESPACE.search(joined):
        return None
    tokens = joined.split(" ")
    if "" in tokens:  # two spaces in a row: a field is missing
        return None
    picked = [tokens[c::width] for c in columns]
    if not all(plain_text(" ".join(column)) for column in picked):
        return None
    try:
        values = np.array(picked, dtype=np.float64)
    except ValueError:
        return None
    return np.ascontiguousarray(values.T)


def _json_depth(text: str) -> int:
    """The deepest nesting of ``[`` and ``{`` in JSON text, outside strings (so that
    ``json.loads`` is never asked to recurse beyond a small depth)."""
    depth = deepest = 0
    in_string = escaped = False
    for char in text:
        if in_string:
            if escaped:
                escaped = False
            elif char == "\\":
                escaped = True
            elif char == '"':
                in_string = False
        elif char == '"':
            in_string = True
        elif char in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif char in "]}":
            depth -= 1
    return deepest


def _header_number(token: str) -> float:
    if not is_number(token):
        raise InvalidInputError(f"{shown(token)} is not a number")
    return float(token)


def _count(tokens: list[str], i: int) -> int | None:
    """``tokens[i]`` as a count (1 to 9 ASCII digits), or None."""
    return count_token(tokens[i]) if i < len(tokens) else None
