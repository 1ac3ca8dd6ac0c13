"""Writes each harness's seed corpus into ``sys.argv[1]`` (a scratch folder, never the repo).

From the real maps and logs of the shared data folder (``MAPBENCH_SHARED_DATA``, default
``../shared/data`` beside the checkout): the YAML files, the PGM and PNG images, each map as a
mapbench ``.npz``, and the first 48 KiB of each log's text (libFuzzer reads at most 64 KiB of
an input). Made here besides: a short simulated mapbench log (its header and TRUEPOS lines),
and small ROS bags written with rosbags (laser scans, odometry, a static transform and a map;
ROS 1 stored, bz2 and LZ4, and ROS 2 MCAP), each behind the byte that makes ``fuzz_bag.py``
read it as that kind. Prints the folder of each corpus; the shared data's seeds are missing
when it is absent.
"""

from __future__ import annotations

import gzip
import math
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from mapbench import read_map, write_map

#: Bytes of each log kept as a seed.
LOG_SEED_BYTES = 48 << 10


def main(out: Path) -> None:
    data = Path(
        os.environ.get("MAPBENCH_SHARED_DATA", Path(__file__).resolve().parents[2] / "shared/data")
    )
    corpora = {name: out / name for name in ("yaml", "pgm", "image", "npz", "log", "bag")}
    for folder in corpora.values():
        folder.mkdir(parents=True, exist_ok=True)
    maps = sorted((data / "maps").glob("*.yaml")) if (data / "maps").is_dir() else []
    for path in maps:
        (corpora["yaml"] / path.name).write_bytes(path.read_bytes())
        write_map(read_map(path), corpora["npz"] / f"{path.stem}.npz")
    for path in sorted((data / "maps").glob("*.pgm")) if maps else []:
        (corpora["pgm"] / path.name).write_bytes(path.read_bytes())
    for path in sorted((data / "maps").glob("*.png")) if maps else []:
        (corpora["image"] / path.name).write_bytes(path.read_bytes())
    logs = sorted((data / "logs").glob("*")) if (data / "logs").is_dir() else []
    for path in logs:
        with gzip.open(path) if path.suffix == ".gz" else path.open("rb") as f:
            head = f.read(LOG_SEED_BYTES)
        (corpora["log"] / path.name.removesuffix(".gz")).write_bytes(head)
    (corpora["log"] / "simulated.log").write_bytes(_simulated_log()[:LOG_SEED_BYTES])
    for name, content in _bags().items():
        (corpora["bag"] / name).write_bytes(content)
    for name, folder in corpora.items():
        print(name, folder)


def _simulated_log() -> bytes:
    from mapbench import worlds
    from mapbench.logs import write_carmen
    from mapbench.sim import simulate

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "sim.log"
        write_carmen(simulate(worlds.get("corridor"), seed=0, duration_s=3.0), path)
        return path.read_bytes()


def _bags() -> dict[str, bytes]:
    """Seed name -> the fuzz_bag input: a byte whose lowest bit is 0 for a ROS 1 bag, 1 for a
    ROS 2 MCAP file, then the file."""
    from rosbags.rosbag1 import Writer as Writer1
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer as Writer2
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ros1 = get_typestore(Stores.ROS1_NOETIC)
    # Noetic's store has no tf2_msgs; its TFMessage is this one field.
    ros1.register(
        get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage")
    )
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for codec in ("none", "bz2", "lz4"):
            path = Path(tmp) / f"{codec}.bag"
            writer = Writer1(path)
            if codec != "none":
                writer.set_compression(Writer1.CompressionFormat[codec.upper()])
            with writer:
                _fill(writer, ros1, ros1=True)
            out[f"ros1-{codec}.bag"] = b"\0" + path.read_bytes()
        writer2 = Writer2(Path(tmp) / "ros2", version=9, storage_plugin=StoragePlugin.MCAP)
        with writer2:
            _fill(writer2, get_typestore(Stores.ROS2_HUMBLE), ros1=False)
        (mcap,) = (Path(tmp) / "ros2").glob("*.mcap")
        out["ros2.mcap"] = b"\1" + mcap.read_bytes()
    return out


def _fill(writer, store, *, ros1: bool) -> None:  # type: ignore[no-untyped-def]
    """Three laser scans between four odometry messages, the laser's static transform, and a
    4 x 3 map."""
    t_ = store.types
    serialize = store.serialize_ros1 if ros1 else store.serialize_cdr
    connections: dict[str, object] = {}

    def header(t: float, frame: str):  # type: ignore[no-untyped-def]
        sec = math.floor(t)
        stamp = t_["builtin_interfaces/msg/Time"](sec=sec, nanosec=round((t - sec) * 1e9))
        extra = {"seq": 0} if ros1 else {}
        return t_["std_msgs/msg/Header"](stamp=stamp, frame_id=frame, **extra)

    def put(topic: str, t: float, msg) -> None:  # type: ignore[no-untyped-def]
        if topic not in connections:
            connections[topic] = writer.add_connection(topic, msg.__msgtype__, typestore=store)
        writer.write(connections[topic], round(t * 1e9), serialize(msg, msg.__msgtype__))

    def pose(x: float, yaw: float):  # type: ignore[no-untyped-def]
        return t_["geometry_msgs/msg/Pose"](
            position=t_["geometry_msgs/msg/Point"](x=x, y=0.0, z=0.0),
            orientation=t_["geometry_msgs/msg/Quaternion"](
                x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)
            ),
        )

    vec = t_["geometry_msgs/msg/Vector3"]
    laser = t_["geometry_msgs/msg/TransformStamped"](
        header=header(0.0, "base_link"),
        child_frame_id="laser",
        transform=t_["geometry_msgs/msg/Transform"](
            translation=vec(x=0.2, y=0.0, z=0.1), rotation=pose(0.0, 0.0).orientation
        ),
    )
    put("/tf_static", 0.0, t_["tf2_msgs/msg/TFMessage"](transforms=[laser]))
    still = t_["geometry_msgs/msg/Twist"](
        linear=vec(x=0.0, y=0.0, z=0.0), angular=vec(x=0.0, y=0.0, z=0.0)
    )
    for k in range(4):
        put(
            "/odom",
            float(k),
            t_["nav_msgs/msg/Odometry"](
                header=header(float(k), "odom"),
                child_frame_id="base_link",
                pose=t_["geometry_msgs/msg/PoseWithCovariance"](
                    pose=pose(0.1 * k, 0.05 * k), covariance=np.zeros(36)
                ),
                twist=t_["geometry_msgs/msg/TwistWithCovariance"](
                    twist=still, covariance=np.zeros(36)
                ),
            ),
        )
        if k < 3:
            put(
                "/scan",
                k + 0.5,
                t_["sensor_msgs/msg/LaserScan"](
                    header=header(k + 0.5, "laser"),
                    angle_min=-0.5,
                    angle_max=0.5,
                    angle_increment=0.5,
                    time_increment=0.0,
                    scan_time=0.1,
                    range_min=0.1,
                    range_max=10.0,
                    ranges=np.array([1.0, 2.0 + k, np.inf], np.float32),
                    intensities=np.zeros(0, np.float32),
                ),
            )
    info = t_["nav_msgs/msg/MapMetaData"](
        map_load_time=header(3.0, "map").stamp, resolution=0.1, width=4, height=3,
        origin=pose(-1.0, 0.0),
    )  # fmt: skip
    cells = np.array([0, 0, 100, -1, 0, 50, 100, -1, 0, 0, 0, 100], np.int8)
    put(
        "/map",
        3.0,
        t_["nav_msgs/msg/OccupancyGrid"](header=header(3.0, "map"), info=info, data=cells),
    )


if __name__ == "__main__":
    main(Path(sys.argv[1]))
