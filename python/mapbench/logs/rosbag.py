"""ROS bags (ROS 1 ``.bag``; ROS 2 folders, ``.mcap`` or ``.db3``) into a SensorLog, read with
the ``rosbags`` library [1]_, so no ROS installation is needed.

Messages used (definitions in ROS ``common_interfaces`` [2]_ [3]_):

- ``sensor_msgs/msg/LaserScan``: ``angle_min``, ``angle_increment`` [rad] and ``ranges`` [m]
  in the frame ``header.frame_id``; values outside ``[range_min, range_max]``, ``inf`` and
  ``NaN`` are not measurements (the message's comments say to discard them).
- ``sensor_msgs/msg/Range``: one topic per sonar; ``range`` [m], ``min_range``,
  ``max_range``, ``field_of_view`` [rad] (the arc of the cone); ``+inf`` means no detection.
- ``nav_msgs/msg/Odometry``: ``pose.pose`` of the robot in the odometry frame; the yaw is
  taken from the orientation quaternion.
- ``tf2_msgs/msg/TFMessage`` on ``/tf_static``: where each sensor frame sits on the robot.

References
----------
.. [1] rosbags, https://ternaris.gitlab.io/rosbags/
.. [2] sensor_msgs, https://docs.ros.org/en/rolling/p/sensor_msgs/ (LaserScan.msg, Range.msg)
.. [3] nav_msgs/Odometry, tf2_msgs/TFMessage, https://docs.ros.org/en/rolling/p/nav_msgs/
"""

from __future__ import annotations

import functools
import math
import os
import stat
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from mapbench.errors import FileFormatError, InvalidInputError, MapbenchError
from mapbench.logs.core import (
    MAX_LOG_BYTES,
    TIME_LIMIT_S,
    check_limit,
    cut,
    decompress_within,
    finite_in,
    interpolate,
    poses_ok,
    shown,
)
from mapbench.logs.sensorlog import SensorLog, SensorRig, Transducer

__all__ = [
    "cap_chunks",
    "check_bag_path",
    "read_errors",
    "read_rosbag",
    "topic_list",
    "untyped",
]

_SCAN = "sensor_msgs/msg/LaserScan"
_RANGE = "sensor_msgs/msg/Range"
_ODOM = "nav_msgs/msg/Odometry"
_TF = "tf2_msgs/msg/TFMessage"
_TF_STATIC = "/tf_static"
#: rosbags parses untrusted files, and not all its failures are its own error types: fuzzing
#: found KeyError, IndexError, OverflowError and struct.error escaping it. Whatever else it
#: raises while a bag is read is one FileFormatError too (mapbench's own errors pass as they
#: are).
UNTYPED = "cannot read the bag: rosbags failed with"
#: The error of a bag whose reading asks for more memory than the process can have. rosbags
#: reads each record with ``file.read(length)`` of the length the record claims, and Python
#: allocates that length before reading: a corrupt length of 2^40 bytes in a bag of a few
#: bytes is a MemoryError.
BAG_MEMORY = (
    "cannot read the bag: a record asks for more memory than this process can have (a "
    "corrupt length field, or a bag too large for this machine)"
)


def read_rosbag(
    path: str | os.PathLike[str],
    *,
    range_topics: Sequence[str] | None = None,
    scan_topic: str | None = None,
    odom_topic: str | None = None,
    base_frame: str = "base_link",
    transducers: Sequence[Transducer] | None = None,
    robot_radius_m: float = 0.26,
    max_bytes: int = MAX_LOG_BYTES,
) -> SensorLog:
    """Read the range sensor and odometry topics of a ROS 1 or ROS 2 bag.

    Parameters
    ----------
    path : str or path-like
        A ROS 1 ``.bag`` file, a ROS 2 bag folder (with ``metadata.yaml``), or a ROS 2
        ``.mcap`` or ``.db3`` file.
    range_topics : sequence of str, optional
        ``sensor_msgs/msg/Range`` topics, one per sonar, in the rig's order.
    scan_topic : str, optional
        A ``sensor_msgs/msg/LaserScan`` topic. With neither this nor ``range_topics``, the
        bag's only LaserScan topic, or else all its Range topics (sorted by name).
    odom_topic : str, optional
        A ``nav_msgs/msg/Odometry`` topic; by default the bag's only one.
    base_frame : str
        The robot's frame; sensor poses are looked up from it in ``/tf_static``.
    transducers : sequence of Transducer, optional
        The sensors' poses on the robot, overriding ``/tf_static``: one per Range topic, or
        one for the laser scanner (its ``yaw_rad`` is the scanner's mounting yaw).
    robot_radius_m : float
        Radius of the robot [m], which a bag does not record.
    max_bytes : int
        Most bytes decompressed from a ROS 1 bag's compressed chunks, in total [bytes]
        (:func:`cap_chunks`).

    Returns
    -------
    SensorLog
        Steps sorted by time. For a laser, one step per scan at its ``header.stamp``: a rig
        of one transducer per beam at the scanner's pose, yaw ``mount + angle_min + i *
        angle_increment``, range limits from the first scan. For sonars, one step per
        complete set: each time every Range topic has given a new reading since the last
        step, a step at the time of the reading that completed the set, holding each sonar's
        latest reading (a sonar that fires twice before the set completes keeps its newer
        reading; ``meta["superseded_readings"]`` counts the older ones). Readings that are not
        measurements are no-echo readings at the rig's maximum range (the largest of the
        sonars' ``max_range``); the rig's beam width is the first topic's ``field_of_view``
        (``meta["beam_widths_differ"]`` flags a ring of mixed widths). Odometry is
        interpolated linearly in time at each step (the yaw the shorter way round); steps
        before the first or after the last odometry message are dropped
        (``meta["dropped_steps"]``). No true poses.

    Raises
    ------
    FileFormatError
        For an unreadable bag, missing or ambiguous topics, a sensor frame with no static
        transform from ``base_frame`` (pass ``transducers=``), no odometry, or a chunk that
        does not decompress or passes ``max_bytes`` (naming the chunk).
    InvalidInputError
        For bad arguments.

    Notes
    -----
    A message's time is its ``header.stamp`` (the bag's receive time when the stamp is zero).
    Scans whose angles, beam count or limits differ from the first scan's are skipped and
    counted (``meta["skipped_messages"]``). Sensor poses are projected to the plane: ``x``,
    ``y`` and the yaw of the sensor's x axis in ``base_frame``.

    Examples
    --------
    ``read_rosbag("run.bag", scan_topic="/scan", odom_topic="/odom")``
    """
    # Imported here: rosbags takes about 0.1 s to import, which only bag readers should pay.
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    if scan_topic is not None and range_topics is not None:
        raise InvalidInputError("pass scan_topic or range_topics, not both")
    if not (math.isfinite(robot_radius_m) and robot_radius_m >= 0):
        raise InvalidInputError(f"robot_radius_m must be finite and >= 0, got {robot_radius_m}")
    check_limit(max_bytes, "max_bytes")
    path = Path(path)
    check_bag_path(path)
    try:
        with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
            cap_chunks(reader, path, max_bytes)
            topics = {name: info.msgtype for name, info in reader.topics.items()}
            sensors, kind = _pick_sensors(path, topics, scan_topic, range_topics)
            odom = odom_topic or _only(path, topics, _ODOM, "odom_topic")
            _check_type(path, topics, odom, _ODOM)
            messages = _read(reader, [*sensors, odom, _TF_STATIC])
            bag_format = "rosbag2" if reader.is2 else "rosbag1"
    except MapbenchError:
        raise
    except read_errors() as e:
        raise FileFormatError(path, f"cannot read the bag: {cut(str(e))}") from e
    except MemoryError as e:
        raise FileFormatError(path, BAG_MEMORY) from e
    except Exception as e:  # see UNTYPED
        raise FileFormatError(path, untyped(e)) from e
    with message_fields(path):
        odom_t, odom_poses = _odometry(path, messages[odom], odom)
        static = _static_transforms(messages[_TF_STATIC])
        if kind == "laser":
            times, ranges, no_echo, rig, meta = _laser(
                path, messages[sensors[0]], sensors[0], static, base_frame, transducers
            )
        else:
            times, ranges, no_echo, rig, meta = _sonar(
                path, [messages[t] for t in sensors], sensors, static, base_frame, transducers
            )
    try:
        rig = SensorRig(**rig, robot_radius_m=float(robot_radius_m))
    except InvalidInputError as e:
        raise FileFormatError(path, f"the sensors' settings make no rig: {e}") from e
    order = np.argsort(times, kind="stable")
    out_of_order = int((np.diff(times) < 0).sum())
    times, ranges, no_echo = times[order], ranges[order], no_echo[order]
    if not len(odom_t):
        raise FileFormatError(path, f"no messages on the odometry topic {odom!r}")
    inside = (times >= odom_t.min()) & (times <= odom_t.max())
    steps_t = times[inside]
    meta.update(
        {
            "source": os.fspath(path),
            "format": bag_format,
            "topics": list(sensors),
            "odom_source": odom,
            "out_of_order": out_of_order,
            "odom_out_of_order": int((np.diff(odom_t) < 0).sum()),
            "dropped_steps": int((~inside).sum()),
        }
    )
    return SensorLog(
        rig=rig,
        times_s=steps_t,
        odom_poses=interpolate(steps_t, odom_t, odom_poses).reshape(-1, 3),
        ranges_m=ranges[inside],
        no_echo=no_echo[inside],
        meta=meta,
    )


def _pick_sensors(
    path: Path, topics: dict[str, str | None], scan: str | None, ranges: Sequence[str] | None
) -> tuple[list[str], str]:
    if scan is not None:
        _check_type(path, topics, scan, _SCAN)
        return [scan], "laser"
    if ranges is not None:
        if isinstance(ranges, str) or not ranges:
            raise InvalidInputError("range_topics must be a non-empty sequence of topic names")
        for topic in ranges:
            _check_type(path, topics, topic, _RANGE)
        if len(set(ranges)) != len(ranges):
            raise InvalidInputError(f"range_topics repeats a topic: {list(ranges)}")
        return list(ranges), "sonar"
    scans = sorted(t for t, m in topics.items() if m == _SCAN)
    sonars = sorted(t for t, m in topics.items() if m == _RANGE)
    if len(scans) > 1 or (scans and sonars):
        raise FileFormatError(
            path,
            f"several range sensors (LaserScan {scans}, Range {sonars}); pass scan_topic= or "
            "range_topics=",
        )
    if scans:
        return scans, "laser"
    if sonars:
        return sonars, "sonar"
    raise FileFormatError(path, f"no {_SCAN} or {_RANGE} topics")


def _only(path: Path, topics: dict[str, str | None], msgtype: str, argument: str) -> str:
    found = sorted(t for t, m in topics.items() if m == msgtype)
    if len(found) != 1:
        what = "no" if not found else f"several ({', '.join(found)})"
        raise FileFormatError(path, f"{what} {msgtype} topics; pass {argument}=")
    return found[0]


def _check_type(path: Path, topics: dict[str, str | None], topic: str, msgtype: str) -> None:
    if topic not in topics:
        raise FileFormatError(path, f"no topic {shown(topic)}; the bag has {topic_list(topics)}")
    if topics[topic] != msgtype:
        raise FileFormatError(path, f"topic {shown(topic)} holds {topics[topic]}, not {msgtype}")


def topic_list(topics: dict[str, str | None], shown_topics: int = 20) -> str:
    """``/a (type), /b (type)``, sorted, the first ``shown_topics`` of them."""
    names = sorted(topics)
    text = ", ".join(f"{_cut(t)} ({_cut(str(topics[t]))})" for t in names[:shown_topics])
    more = len(names) - shown_topics
    return (text + (f" and {more} more" if more > 0 else "")) if names else "no topics"


def _cut(name: str, limit: int = 60) -> str:
    return name if len(name) <= limit else name[:limit] + "..."


def check_bag_path(path: Path) -> None:
    """A bag is a regular file or a folder (ROS 2); devices and FIFOs are refused by ``stat``
    before rosbags opens them."""
    try:
        mode = path.stat().st_mode
    except OSError as e:
        raise FileFormatError(path, f"cannot read the bag: {e.strerror or e}") from e
    if not (stat.S_ISREG(mode) or stat.S_ISDIR(mode)):
        raise FileFormatError(path, "is not a regular file or a folder")


@contextmanager
def message_fields(path: Path) -> Iterator[None]:
    """Reading the fields of deserialised messages: a bag carries its own message definitions,
    and rosbags builds the message classes from them, so a message of a known type may lack a
    field or hold another type there (fuzzing found a map whose ``info`` had no ``origin``).
    Such an ``AttributeError`` or ``TypeError`` is one FileFormatError naming the file."""
    try:
        yield
    except (AttributeError, TypeError) as e:
        raise FileFormatError(
            path,
            "its messages lack the fields of their type (the bag's own message definitions "
            f"differ from the standard ones): {type(e).__name__}: {cut(str(e))}",
        ) from e


def untyped(e: Exception) -> str:
    """The message of an error rosbags raised that is none of :func:`read_errors`."""
    return f"{UNTYPED} {type(e).__name__}: {cut(str(e))}"


def read_errors() -> tuple[type[Exception], ...]:
    """What rosbags raises for a bag it cannot read: its readers' errors (on opening, and on
    reading a chunk or record later), its type system's and deserialiser's, and the OS's."""
    from rosbags.highlevel import AnyReaderError
    from rosbags.rosbag1 import ReaderError as Reader1Error
    from rosbags.rosbag2 import ReaderError as Reader2Error
    from rosbags.serde import SerdeError
    from rosbags.typesys import TypesysError

    return (AnyReaderError, Reader1Error, Reader2Error, SerdeError, TypesysError, OSError)


def cap_chunks(reader: Any, path: Path, max_bytes: int) -> None:
    """Makes the compressed chunks of the ROS 1 bags of ``reader`` (an open rosbags
    ``AnyReader``) decompress within ``max_bytes`` in total.

    A ROS 1 bag stores its messages in chunks, each compressed whole with bz2 or LZ4 [1]_,
    and rosbags decompresses a chunk in one call when it first reads a message from it: a
    chunk of a few kilobytes can expand to gigabytes. Here each chunk is decoded with
    :func:`~mapbench.logs.core.decompress_within`, asked for no more than what is left of
    ``max_bytes`` (a chunk read twice counts twice), and one past the limit, or one that does
    not decode, is a :class:`~mapbench.errors.FileFormatError` naming the bag and the chunk
    (its number in the file and byte offset). Uncompressed chunks are read as stored (their
    size is bounded by the file's); ROS 2 bags are left as they are.

    References
    ----------
    .. [1] ROS bag format 2.0, http://wiki.ros.org/Bags/Format/2.0 (the chunk record)
    """
    from rosbags.rosbag1 import Reader as Reader1
    from rosbags.rosbag1.reader import decompressors

    # rosbags keeps, per chunk, the function that decompresses it: one of these.
    codecs = {id(function): name for name, function in decompressors.items()}
    left = [max_bytes]
    for sub in getattr(reader, "readers", ()):
        if not isinstance(sub, Reader1):
            continue
        for number, pos in enumerate(sorted(sub.chunks)):
            chunk = sub.chunks[pos]
            codec = codecs[id(chunk.decompressor)]
            if codec == "none":
                continue
            where = f"chunk {number} ({codec}, at byte {pos})"
            decode = functools.partial(_decode_chunk, path, where, codec, max_bytes, left)
            sub.chunks[pos] = chunk._replace(decompressor=decode)


def _decode_chunk(
    path: Path, where: str, codec: str, max_bytes: int, left: list[int], data: bytes
) -> bytes:
    try:
        out = decompress_within(data, codec, left[0])
    except ValueError as e:
        raise FileFormatError(path, f"{where} does not decompress: {cut(str(e))}") from e
    if out is None:
        raise FileFormatError(
            path,
            f"{where} decompresses past the limit of {max_bytes} bytes decompressed from the "
            "bag's chunks; pass max_bytes= to read it",
        )
    left[0] -= len(out)
    return out


def _read(reader: Any, wanted: list[str]) -> dict[str, list[tuple[int, Any]]]:
    """Deserialised messages with their bag timestamps [ns], per topic, in bag order."""
    out: dict[str, list[tuple[int, Any]]] = {t: [] for t in wanted}
    connections = [c for c in reader.connections if c.topic in out]
    if connections:
        for connection, stamp, raw in reader.messages(connections=connections):
            out[connection.topic].append((stamp, reader.deserialize(raw, connection.msgtype)))
    return out


def _stamp(bag_ns: int, msg: Any) -> float:
    stamp = msg.header.stamp
    if stamp.sec == 0 and stamp.nanosec == 0:
        return bag_ns * 1e-9
    return stamp.sec + stamp.nanosec * 1e-9


def _frame(name: str) -> str:
    return name.lstrip("/")  # ROS 1 frames may carry a leading slash


def _yaw(q: Any) -> float:
    """Rotation about z of a unit quaternion ``(x, y, z, w)``."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _odometry(path: Path, messages: list[tuple[int, Any]], topic: str):
    t = np.array([_stamp(ns, m) for ns, m in messages], np.float64)
    poses = np.array(
        [
            (m.pose.pose.position.x, m.pose.pose.position.y, _yaw(m.pose.pose.orientation))
            for _, m in messages
        ],
        np.float64,
    ).reshape(-1, 3)
    if not (finite_in(t, -TIME_LIMIT_S, TIME_LIMIT_S).all() and poses_ok(poses).all()):
        raise FileFormatError(
            path, f"odometry on {shown(topic)} is not finite or outside the pose limits"
        )
    return t, poses


def _static_transforms(messages: list[tuple[int, Any]]) -> dict[str, tuple[str, np.ndarray]]:
    """child frame -> (parent frame, 4 x 4 parent_from_child)."""
    out = {}
    for _, msg in messages:
        for tf in msg.transforms:
            tr, q = tf.transform.translation, tf.transform.rotation
            out[_frame(tf.child_frame_id)] = (
                _frame(tf.header.frame_id),
                _matrix(tr.x, tr.y, tr.z, q.x, q.y, q.z, q.w),
            )
    return out


def _matrix(x, y, z, qx, qy, qz, qw) -> np.ndarray:
    norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw) or 1.0
    qx, qy, qz, qw = qx / norm, qy / norm, qz / norm, qw / norm
    m = np.eye(4)
    m[:3, :3] = [
        [1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw)],
        [2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw)],
        [2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy)],
    ]
    m[:3, 3] = (x, y, z)
    return m


def _root_from(frame: str, static: dict[str, tuple[str, np.ndarray]]) -> tuple[str, np.ndarray]:
    """The root of ``frame``'s static tree and ``root_from_frame``."""
    m = np.eye(4)
    seen = {frame}
    while frame in static:
        parent, parent_from_child = static[frame]
        m = parent_from_child @ m
        frame = parent
        if frame in seen:
            break  # a cycle in the tree: stop where it closes
        seen.add(frame)
    return frame, m


def _sensor_pose(
    path: Path, frame: str, static: dict[str, tuple[str, np.ndarray]], base: str
) -> Transducer:
    """The pose of ``frame`` in ``base`` from the static transforms, projected to the plane."""
    frame, base = _frame(frame), _frame(base)
    root_s, root_from_sensor = _root_from(frame, static)
    root_b, root_from_base = _root_from(base, static)
    if root_s != root_b:
        raise FileFormatError(
            path,
            f"no static transform from {base!r} to the sensor frame {frame!r} in {_TF_STATIC}; "
            "pass transducers=",
        )
    m = np.linalg.inv(root_from_base) @ root_from_sensor
    return Transducer(float(m[0, 3]), float(m[1, 3]), math.atan2(m[1, 0], m[0, 0]))


def _laser(path, messages, topic, static, base, transducers):
    if not messages:
        raise FileFormatError(path, f"no messages on {topic!r}")
    first = messages[0][1]
    n = len(first.ranges)
    settings = (n, first.angle_min, first.angle_increment, first.range_min, first.range_max)
    if n == 0 or not first.range_min < first.range_max:
        raise FileFormatError(path, f"{topic}: the first scan has no beams or bad range limits")
    if transducers is not None:
        if len(transducers) != 1:
            raise InvalidInputError("a laser needs transducers=[one Transducer for the scanner]")
        mount = transducers[0]
    else:
        mount = _sensor_pose(path, first.header.frame_id, static, base)
    kept = [
        (_stamp(ns, m), np.asarray(m.ranges, np.float32))
        for ns, m in messages
        if (len(m.ranges), m.angle_min, m.angle_increment, m.range_min, m.range_max) == settings
    ]
    times = np.array([t for t, _ in kept], np.float64)
    ranges = np.stack([r for _, r in kept]).astype(np.float64)
    no_echo = ~np.isfinite(ranges) | (ranges < first.range_min) | (ranges > first.range_max)
    ranges[no_echo] = first.range_max
    angles = first.angle_min + first.angle_increment * np.arange(n)
    rig = {
        "name": f"rosbag-laser:{topic}",
        "kind": "laser",
        "transducers": tuple(
            Transducer(mount.x_m, mount.y_m, mount.yaw_rad + float(a)) for a in angles
        ),
        "beam_width_rad": 0.0,
        "min_range_m": float(first.range_min),
        "max_range_m": float(first.range_max),
    }
    return times, ranges, no_echo, rig, {"skipped_messages": len(messages) - len(kept)}


def _sonar(path, per_topic, topics, static, base, transducers):
    n = len(topics)
    if transducers is not None and len(transducers) != n:
        raise InvalidInputError(f"transducers has {len(transducers)} entries for {n} range topics")
    firsts = []
    for topic, messages in zip(topics, per_topic, strict=True):
        if not messages:
            raise FileFormatError(path, f"no messages on {topic!r}")
        firsts.append(messages[0][1])
    if transducers is None:
        transducers = [_sensor_pose(path, m.header.frame_id, static, base) for m in firsts]
    low = np.array([m.min_range for m in firsts])
    high = np.array([m.max_range for m in firsts])
    widths = {m.field_of_view for m in firsts}
    # Every reading, in time order: (time, sonar, range).
    readings = sorted((_stamp(ns, m), i, m.range) for i, ms in enumerate(per_topic) for ns, m in ms)
    latest = np.full(n, np.nan)
    fresh = np.zeros(n, bool)
    times, rows, superseded = [], [], 0
    for t, i, r in readings:
        superseded += int(fresh[i])
        latest[i] = r
        fresh[i] = True
        if fresh.all():
            times.append(t)
            rows.append(latest.copy())
            fresh[:] = False
    ranges = np.array(rows, np.float64).reshape(-1, n)
    no_echo = ~np.isfinite(ranges) | (ranges < low) | (ranges > high)
    max_range = float(high.max())
    ranges[no_echo] = max_range
    rig = {
        "name": "rosbag-sonar",
        "kind": "sonar",
        "transducers": tuple(transducers),
        "beam_width_rad": float(firsts[0].field_of_view),
        "min_range_m": float(low.min()),
        "max_range_m": max_range,
    }
    meta = {
        "superseded_readings": superseded,
        "incomplete_readings": int(fresh.sum()),
        "beam_widths_differ": len(widths) > 1,
    }
    return np.array(times, np.float64), ranges, no_echo, rig, meta
