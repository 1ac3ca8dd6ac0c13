"""A map from a ROS 1 or ROS 2 bag: a ``nav_msgs/msg/OccupancyGrid`` message, read with the
``rosbags`` library [1]_ (no ROS installation), as an :class:`~mapbench.grid.OccupancyGrid`.

The message [2]_: ``info.resolution`` [m/cell], ``info.width`` (columns) and
``info.height`` (rows), ``info.origin`` the pose of the corner of cell ``(0, 0)`` in the
frame ``header.frame_id``, and ``data`` the cells in row-major order starting with ``(0,
0)``, each an int8: ``-1`` unknown, ``0`` to ``100`` the occupancy probability in percent.
So row 0 is at the origin, as in mapbench's grids (no flip, unlike an image), and a cell of
value ``v`` is ``v / 100``, unknown ``0.5``. The origin's yaw is taken from its quaternion;
a map tilted out of the plane is refused.

References
----------
.. [1] rosbags, https://ternaris.gitlab.io/rosbags/
.. [2] nav_msgs/msg/OccupancyGrid and MapMetaData,
   https://docs.ros.org/en/rolling/p/nav_msgs/ (OccupancyGrid.msg, MapMetaData.msg)
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from mapbench.errors import FileFormatError, InvalidInputError, MapbenchError
from mapbench.grid import GridSpec, OccupancyGrid
from mapbench.logs.core import (
    MAX_LOG_BYTES,
    POSE_LIMIT,
    TIME_LIMIT_S,
    check_limit,
    cut,
    shown,
)
from mapbench.logs.rosbag import (
    BAG_MEMORY,
    cap_chunks,
    check_bag_path,
    message_fields,
    read_errors,
    topic_list,
    untyped,
)

__all__ = ["MAP_MSGTYPE", "read_bag_map"]

#: The message type read.
MAP_MSGTYPE = "nav_msgs/msg/OccupancyGrid"
#: Resolutions accepted [m/cell]: from a micrometre to ten kilometres.
RESOLUTION_RANGE_M = (1e-6, 1e4)
# The squared sine of half the tilt allowed (x^2 + y^2 of a unit quaternion): 1e-3 rad.
_TILT = math.sin(0.5e-3) ** 2


def read_bag_map(
    path: str | os.PathLike[str],
    *,
    topic: str | None = None,
    at_s: float | None = None,
    max_cells: int | None = None,
    max_bytes: int = MAX_LOG_BYTES,
) -> OccupancyGrid:
    """The map of a bag: the last ``nav_msgs/msg/OccupancyGrid`` on a topic, or the last at
    or before a time.

    Parameters
    ----------
    path : str or path-like
        A ROS 1 ``.bag``, a ROS 2 bag folder, or a ROS 2 ``.mcap`` / ``.db3`` file.
    topic : str, optional
        The map topic; by default the bag's only OccupancyGrid topic, or ``/map`` when it
        has several and one is ``/map``.
    at_s : float, optional
        Take the last map stamped at or before this time [s] (the ``header.stamp``, or the
        bag's receive time for a zero stamp), instead of the last map.
    max_cells : int, optional
        Refuse maps of more cells (checked from ``info`` before the cells are converted);
        default :data:`mapbench.mapfiles.DEFAULT_MAX_CELLS`.
    max_bytes : int
        Most bytes decompressed from a ROS 1 bag's compressed chunks, in total [bytes]
        (:func:`mapbench.logs.rosbag.cap_chunks`).

    Returns
    -------
    OccupancyGrid
        float32 in [0, 1]: ``v / 100`` for cells of 0 to 100, 0.5 for unknown cells (-1).

    Raises
    ------
    FileFormatError
        For an unreadable bag (a chunk that does not decompress or passes ``max_bytes``); a
        missing topic or one of another type, naming the topics
        the bag has; no map at or before ``at_s``; a message whose cells are not ``width x
        height`` values in {-1, 0..100}, that has no cells or more than ``max_cells``,
        whose resolution or origin is not finite or out of range, or whose origin is tilted.
    InvalidInputError
        For a bad argument.

    Examples
    --------
    ``read_bag_map("slam.bag", topic="/map")``; on the command line, ``mapbench score
    ideal.yaml slam.bag --topic /map --at 120``.
    """
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    from mapbench.mapfiles import DEFAULT_MAX_CELLS

    cap = DEFAULT_MAX_CELLS if max_cells is None else max_cells
    if isinstance(cap, bool) or not isinstance(cap, int) or cap < 1:
        raise InvalidInputError(f"max_cells must be an integer >= 1, got {shown(max_cells)}")
    if at_s is not None and not (
        isinstance(at_s, (int, float)) and abs(at_s) <= TIME_LIMIT_S and math.isfinite(at_s)
    ):
        raise InvalidInputError(f"at_s must be a finite time [s], got {shown(at_s)}")
    if topic is not None and not isinstance(topic, str):
        raise InvalidInputError(f"topic must be a string, got {shown(topic)}")
    check_limit(max_bytes, "max_bytes")
    path = Path(path)
    check_bag_path(path)
    try:
        with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
            cap_chunks(reader, path, max_bytes)
            topics = {name: info.msgtype for name, info in reader.topics.items()}
            chosen = _choose_topic(path, topics, topic)
            connections = [c for c in reader.connections if c.topic == chosen]
            best: tuple[float, Any] | None = None
            first_s: float | None = None
            count = 0
            for connection, bag_ns, raw in reader.messages(connections=connections):
                msg = reader.deserialize(raw, connection.msgtype)
                count += 1
                t = _stamp_s(bag_ns, msg)
                first_s = t if first_s is None else min(first_s, t)
                if (at_s is None or t <= at_s) and (best is None or t >= best[0]):
                    best = (t, msg)
    except MapbenchError:
        raise
    except read_errors() as e:
        raise FileFormatError(path, f"cannot read the bag: {cut(str(e))}") from e
    except MemoryError as e:
        raise FileFormatError(path, BAG_MEMORY) from e
    except Exception as e:  # see mapbench.logs.rosbag.UNTYPED
        raise FileFormatError(path, untyped(e)) from e
    if best is None:
        if not count:
            raise FileFormatError(path, f"no messages on {shown(chosen)}")
        raise FileFormatError(
            path,
            f"no map on {shown(chosen)} at or before {at_s:g} s; the first is at {first_s:.9g} s",
        )
    with message_fields(path):
        return _grid(path, chosen, best[0], best[1], cap)


def _choose_topic(path: Path, topics: dict[str, str | None], topic: str | None) -> str:
    if topic is not None:
        if topic not in topics:
            raise FileFormatError(
                path, f"no topic {shown(topic)}; the bag has {topic_list(topics)}"
            )
        if topics[topic] != MAP_MSGTYPE:
            raise FileFormatError(
                path, f"topic {shown(topic)} holds {topics[topic]}, not {MAP_MSGTYPE}"
            )
        return topic
    maps = sorted(t for t, m in topics.items() if m == MAP_MSGTYPE)
    if len(maps) == 1:
        return maps[0]
    if "/map" in maps:
        return "/map"
    if not maps:
        raise FileFormatError(path, f"no {MAP_MSGTYPE} topic; the bag has {topic_list(topics)}")
    listed = topic_list({t: MAP_MSGTYPE for t in maps})
    raise FileFormatError(path, f"several {MAP_MSGTYPE} topics ({listed}); pass --topic")


def _stamp_s(bag_ns: int, msg: Any) -> float:
    stamp = msg.header.stamp
    if stamp.sec == 0 and stamp.nanosec == 0:
        return bag_ns * 1e-9
    return stamp.sec + stamp.nanosec * 1e-9


def _grid(path: Path, topic: str, t: float, msg: Any, max_cells: int) -> OccupancyGrid:
    where = f"the map on {shown(topic)} at {t:.9g} s"
    info = msg.info
    rows, cols = int(info.height), int(info.width)
    if rows * cols == 0:
        raise FileFormatError(path, f"{where} has no cells ({cols} x {rows})")
    if rows * cols > max_cells:
        raise FileFormatError(
            path, f"{where} has {rows} x {cols} cells, more than the limit of {max_cells}"
        )
    data = np.asarray(msg.data)
    if data.size != rows * cols:
        raise FileFormatError(
            path, f"{where} has {data.size} cells for width {cols} x height {rows}"
        )
    values = data.astype(np.int16, copy=False).reshape(rows, cols)  # row-major, row 0 first
    bad = ~((values == -1) | ((values >= 0) & (values <= 100)))
    if bad.any():
        raise FileFormatError(
            path,
            f"{where} has {int(bad.sum())} cells outside -1 (unknown) and 0..100, the first "
            f"{int(values[bad][0])}",
        )
    resolution = float(info.resolution)
    low, high = RESOLUTION_RANGE_M
    if not low <= resolution <= high:
        raise FileFormatError(
            path, f"{where} has resolution {resolution:g} m, outside [{low:g}, {high:g}]"
        )
    position, q = info.origin.position, info.origin.orientation
    x, y = float(position.x), float(position.y)
    quaternion = np.array([q.x, q.y, q.z, q.w], np.float64)
    norm = float(np.sqrt((quaternion**2).sum())) if np.isfinite(quaternion).all() else math.nan
    if not (abs(x) <= POSE_LIMIT and abs(y) <= POSE_LIMIT and 0 < norm < math.inf):
        raise FileFormatError(path, f"{where} has an origin that is not a finite pose in range")
    qx, qy, qz, qw = quaternion / norm
    if qx * qx + qy * qy > _TILT:
        raise FileFormatError(path, f"{where} has an origin tilted out of the plane")
    yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    occupancy = np.where(values < 0, np.float32(0.5), values.astype(np.float32) / 100)
    spec = GridSpec(resolution, x, y, yaw, rows=rows, cols=cols)
    return OccupancyGrid(occupancy.astype(np.float32), spec)
