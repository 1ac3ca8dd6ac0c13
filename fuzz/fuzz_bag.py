"""atheris harness of the ROS bag readers: the fuzzed bytes are a ROS 1 ``.bag`` or a ROS 2
``.mcap`` file (the first byte's lowest bit picks which), read as a sensor log by
``read_log`` and as a map by ``read_bag_map``. Compressed ROS 1 chunks decompress within
:data:`harness.MAX_BYTES`."""

import atheris
from harness import check
from logharness import MAX_BYTES, SCRATCH, check_log, read_log, run

with atheris.instrument_imports(include=["mapbench", "rosbags"]):
    # rosbags too: the readers import it only when they first read a bag.
    import rosbags.highlevel
    import rosbags.rosbag1
    import rosbags.rosbag2  # noqa: F401

    from mapbench.logs.bagmap import read_bag_map

PATHS = (SCRATCH / "run.bag", SCRATCH / "run.mcap")


def test_one_input(data: bytes) -> None:
    if not data:
        return
    path = PATHS[data[0] & 1]
    path.write_bytes(data[1:])
    check_log(lambda: read_log(path, max_bytes=MAX_BYTES))
    check(lambda: read_bag_map(path, max_bytes=MAX_BYTES))


if __name__ == "__main__":
    run(test_one_input)
