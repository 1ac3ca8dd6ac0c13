"""One entry point for every log format mapbench reads, and the findings of a log.

:func:`read_log` recognises a log's format (or takes it), reads it with the reader of
:mod:`mapbench.logs` that fits, and returns a :class:`~mapbench.logs.SensorLog` whose true
poses and odometry mean the same thing whatever the format: ``true_poses`` the reference
(ground truth of a simulation, corrected poses of a Radish log), ``odom_poses`` what the
robot's odometry measured. :func:`findings` lists what a reader skipped, repaired or found
odd, with counts, for ``mapbench log info``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from mapbench.errors import FileFormatError, InvalidInputError
from mapbench.logs.carmen import ORDERS, CarmenFile, assemble, check_max_range
from mapbench.logs.core import (
    MAX_LOG_BYTES,
    check_limit,
    is_number,
    lines_of,
    read_text,
    shown,
)
from mapbench.logs.real import odometry_is_corrected, radish_from, read_udacity_sonar
from mapbench.logs.rosbag import read_rosbag
from mapbench.logs.sensorlog import SensorLog

__all__ = ["BAG_SUFFIXES", "FORMATS", "Finding", "findings", "is_bag", "read_log"]

#: Values of ``read_log(format=...)``.
FORMATS = ("auto", "carmen", "radish", "udacity", "rosbag")
#: File name endings of ROS bags (a ROS 2 bag may also be a folder).
BAG_SUFFIXES = (".bag", ".mcap", ".db3")


def is_bag(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` names a ROS bag: a ``.bag``, ``.mcap`` or ``.db3`` file, or a folder
    (a ROS 2 bag folder holds ``metadata.yaml``)."""
    p = Path(path)
    return p.suffix.lower() in BAG_SUFFIXES or p.is_dir()


def read_log(
    path: str | os.PathLike[str],
    *,
    format: str = "auto",
    strict: bool = False,
    order: str = "file",
    max_range_m: float | None = None,
    max_bytes: int = MAX_LOG_BYTES,
    poses_path: str | os.PathLike[str] | None = None,
) -> SensorLog:
    """Read a sensor log of any format mapbench knows.

    Parameters
    ----------
    path : str or path-like
        The log: a CARMEN log (``.gz`` or plain), a Radish corrected log, Udacity's
        measurement file, or a ROS 1 / ROS 2 bag.
    format : {"auto", "carmen", "radish", "udacity", "rosbag"}
        ``"auto"`` (see Notes), or the reader to use: ``"carmen"``
        (:func:`~mapbench.logs.carmen.read_carmen`), ``"radish"``
        (:func:`~mapbench.logs.real.read_radish`: the FLASER ``x y theta`` are the true
        poses, the odometry is the raw one, rebuilt from the ODOM lines where the FLASER
        lines hold corrected poses twice), ``"udacity"``
        (:func:`~mapbench.logs.real.read_udacity_sonar`), ``"rosbag"``
        (:func:`~mapbench.logs.rosbag.read_rosbag`).
    strict : bool
        CARMEN and Radish logs: raise at the first malformed line.
    order : {"file", "time", "refuse"}
        CARMEN and Radish logs: what to do with backward timestamps (see
        :func:`~mapbench.logs.carmen.read_carmen`).
    max_range_m : float, optional
        CARMEN and Radish logs: the maximum range, overriding the log's.
    max_bytes : int
        Text logs: most bytes read (decompressed); ROS 1 bags: most bytes decompressed from
        their chunks.
    poses_path : str or path-like, optional
        Udacity logs: the poses file (default: the measurement file's name with
        ``measurement`` replaced by ``poses``).

    Returns
    -------
    SensorLog
        ``meta["format"]`` names the format read: ``"carmen"``, ``"radish-corrected"``,
        ``"udacity-sonar"``, ``"rosbag1"`` or ``"rosbag2"``.

    Raises
    ------
    FileFormatError
        As the reader used raises; for a Udacity log without its poses file.
    InvalidInputError
        For an unknown format or a bad argument.

    Notes
    -----
    ``"auto"`` takes a ``.bag``, ``.mcap`` or ``.db3`` file or a folder for a ROS bag, a text
    file whose first line (other than blank and ``#`` lines) starts with a number for a
    Udacity measurement file, and any other file for a CARMEN log; a CARMEN log of FLASER
    and ODOM lines (no other readings, no TRUEPOS, no mapbench header) whose FLASER lines
    hold the same pose twice on every line is a Radish corrected log, as the Intel and ACES
    logs are. A corrected log that kept the raw odometry on its FLASER lines cannot be told
    from a raw CARMEN log by its content: read it with ``format="radish"``.

    Examples
    --------
    ``read_log("intel-corrected.log.gz").meta["format"]`` is ``"radish-corrected"``.
    """
    if format not in FORMATS:
        raise InvalidInputError(f"format must be one of {FORMATS}, got {shown(format)}")
    if order not in ORDERS:
        raise InvalidInputError(f"order must be one of {ORDERS}, got {shown(order)}")
    check_max_range(max_range_m)
    check_limit(max_bytes, "max_bytes")
    if format == "rosbag" or (format == "auto" and is_bag(path)):
        return read_rosbag(path, max_bytes=max_bytes)
    if format == "udacity":
        return _udacity(path, poses_path)
    text = read_text(path, max_bytes=max_bytes)
    if format == "auto" and _starts_with_number(text):
        return _udacity(path, poses_path)
    cf = CarmenFile(path, text)
    if format == "radish" or (format == "auto" and odometry_is_corrected(cf)):
        return radish_from(cf, max_range_m=max_range_m, strict=strict, order=order)
    return assemble(
        cf, sensor="auto", strict=strict, order=order, pose="auto", rig=None,
        max_range_m=max_range_m,
    )  # fmt: skip


def _starts_with_number(text: str) -> bool:
    """Whether the first line that is neither blank nor a ``#`` comment starts with a
    number."""
    for line in lines_of(text):
        tokens = line.split(None, 1)
        if tokens and not tokens[0].startswith("#"):
            return is_number(tokens[0])
    return False


def _udacity(path: str | os.PathLike[str], poses_path: str | os.PathLike[str] | None) -> SensorLog:
    if poses_path is None:
        p = Path(path)
        if "measurement" not in p.name:
            raise FileFormatError(
                path,
                "a Udacity measurement file needs its poses file: name it like the "
                "measurement file with 'poses' for 'measurement', or pass it (--udacity-poses)",
            )
        poses_path = p.with_name(p.name.replace("measurement", "poses"))
    return read_udacity_sonar(path, poses_path)


@dataclass(frozen=True)
class Finding:
    """Something a reader skipped, repaired or found odd in a log.

    Attributes
    ----------
    key : str
        The ``meta`` entry it comes from (``"malformed_lines"``, ``"out_of_order"``, ...).
    count : int
        How many lines, messages or readings.
    text : str
        One line for a person.
    """

    key: str
    count: int
    text: str


def findings(log: SensorLog) -> list[Finding]:
    """The oddities a reader recorded in ``log.meta``, with their counts, in a fixed order.

    A log without findings gives an empty list. Each format's reader documents the ``meta``
    entries read here: for CARMEN and Radish logs malformed and unknown lines and backward
    timestamps of readings, ODOM and TRUEPOS lines; for bags steps dropped outside the
    odometry, scans skipped, sonar readings superseded or left incomplete, backward stamps;
    for Udacity logs rows without a partner and readings beyond the sensor limit. Only the
    entries of the log's own format count (a CARMEN file's ``# MAPBENCH_META`` comment may
    hold entries of the bag it was made from, which describe that bag, not this file).
    """
    meta = log.meta
    fmt = meta.get("format")
    out: list[Finding] = []

    def add(key: str, what: str) -> None:
        # ``what`` may quote the file (a malformed line's reason): it is never a format string.
        value = meta.get(key, 0)
        if isinstance(value, bool) or not isinstance(value, int):
            return
        if value > 0:
            out.append(Finding(key, value, f"{value} {what}"))

    if fmt in ("carmen", "radish-corrected"):
        first = meta.get("malformed") or []
        quoted = f" (first: {first[0]})" if first else ""
        add("malformed_lines", "malformed lines skipped" + quoted)
        names = ", ".join(f"{k} {v}" for k, v in meta.get("skipped_types", {}).items())
        add("skipped_lines", "lines of unknown types skipped" + (f" ({names})" if names else ""))
        if meta.get("order") == "time":
            handled = "sorted by time"
        else:
            handled = f"kept in file order, {meta.get('raised_timestamps', 0)} timestamps raised"
        back = float(meta.get("largest_backward_s", 0.0))
        reading = meta.get("reading_type", "reading")
        add(
            "out_of_order",
            f"{reading} timestamps go backwards (by up to {back:.3g} s): {handled}",
        )
        use = {
            "reconstructed": "the odometry is rebuilt from them in file order",
            "line": "not used: the odometry is on the reading lines",
        }.get(meta.get("odom_source"), "sorted by time before interpolating")
        add("odom_out_of_order", f"ODOM timestamps go backwards: {use}")
        add("truepos_out_of_order", "TRUEPOS timestamps go backwards (sorted before use)")
    elif fmt in ("rosbag1", "rosbag2"):
        add("out_of_order", "sensor stamps go backwards: sorted by time")
        add("odom_out_of_order", "odometry stamps go backwards: sorted by time")
        add("dropped_steps", "steps outside the odometry's time span dropped")
        add("skipped_messages", "scans with other settings than the first skipped")
        add("superseded_readings", "sonar readings superseded before their set completed")
        add("incomplete_readings", "sonar readings at the end in an incomplete set")
        if meta.get("beam_widths_differ") is True:
            out.append(Finding("beam_widths_differ", 1, "the sonars' beam widths differ"))
    elif fmt == "udacity-sonar":
        add("out_of_order", "measurement rows go backwards in time: sorted by time")
        add("unmatched_measurements", "measurement rows without a pose row")
        add("unmatched_poses", "pose rows without a measurement row")
        add("beyond_limit_readings", "readings beyond the sensor limit taken as no echo")
    return out
