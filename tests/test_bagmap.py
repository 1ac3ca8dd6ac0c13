"""A SLAM system's map as it comes, in a ROS 1 or ROS 2 bag (issue 17, part 2): the bags are
written here with rosbags, read with :func:`mapbench.logs.bagmap.read_bag_map` and scored with
``mapbench score IDEAL BAG``."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from mapbench.cli import main
from mapbench.errors import FileFormatError
from mapbench.grid import GridSpec, OccupancyGrid
from mapbench.logs.bagmap import read_bag_map
from test_logs import BagWriter


def write_map(bag: BagWriter, topic: str, t: float, cells: np.ndarray, **info) -> None:
    """An OccupancyGrid message of int8 ``cells`` (rows x cols, row 0 at the origin)."""
    T = bag.t
    yaw = info.get("yaw", 0.0)
    orientation = info.get("orientation") or bag.quaternion(yaw)
    origin = T["geometry_msgs/msg/Pose"](
        position=T["geometry_msgs/msg/Point"](x=info.get("x", 0.0), y=info.get("y", 0.0), z=0.0),
        orientation=orientation,
    )
    rows, cols = cells.shape
    meta = T["nav_msgs/msg/MapMetaData"](
        map_load_time=bag.header(t, "map").stamp,
        resolution=info.get("resolution", 0.1),
        width=info.get("width", cols),
        height=rows,
        origin=origin,
    )
    data = np.asarray(cells, np.int8).ravel() if "data" not in info else info["data"]
    msg = T["nav_msgs/msg/OccupancyGrid"](header=bag.header(t, "map"), info=meta, data=data)
    bag.write(topic, t, msg)


def bag_path(tmp_path: Path, ros1: bool, name: str = "slam") -> Path:
    return tmp_path / (f"{name}.bag" if ros1 else name)


@pytest.mark.parametrize("ros1", [True, False], ids=["ros1", "ros2"])
def test_occupancygrid_conventions(tmp_path: Path, ros1: bool) -> None:
    # data is row-major from cell (0, 0) at the origin: [-1, 0, 100] is row 0, [50, 25, 0]
    # row 1; -1 is unknown (0.5), v in 0..100 is v / 100. The origin's yaw comes from its
    # quaternion (z = sin(0.15), w = cos(0.15): 0.3 rad).
    path = bag_path(tmp_path, ros1)
    with BagWriter(path, ros1=ros1) as bag:
        cells = np.array([[-1, 0, 100], [50, 25, 0]])
        write_map(bag, "/map", 5.0, cells, x=1.0, y=2.0, yaw=0.3, resolution=0.5)
    grid = read_bag_map(path)
    np.testing.assert_array_equal(grid.data, np.float32([[0.5, 0.0, 1.0], [0.5, 0.25, 0.0]]))
    s = grid.spec
    assert (s.rows, s.cols, s.resolution_m, s.origin_x_m, s.origin_y_m) == (2, 3, 0.5, 1.0, 2.0)
    assert s.origin_yaw_rad == pytest.approx(0.3, abs=1e-12)


@pytest.mark.parametrize("ros1", [True, False], ids=["ros1", "ros2"])
def test_the_last_map_or_the_last_at_a_time(tmp_path: Path, ros1: bool) -> None:
    path = bag_path(tmp_path, ros1)
    with BagWriter(path, ros1=ros1) as bag:
        for t, value in ((1.0, 10), (2.0, 20), (3.0, 30)):
            write_map(bag, "/map", t, np.full((2, 2), value))
    assert read_bag_map(path).data[0, 0] == np.float32(0.3)
    assert read_bag_map(path, at_s=2.5).data[0, 0] == np.float32(0.2)
    assert read_bag_map(path, at_s=2.0).data[0, 0] == np.float32(0.2)
    with pytest.raises(
        FileFormatError, match=r"no map on '/map' at or before 0\.5 s; the first is"
    ):
        read_bag_map(path, at_s=0.5)


def test_the_topic_is_chosen_or_named(tmp_path: Path) -> None:
    path = tmp_path / "two.bag"
    with BagWriter(path, ros1=True) as bag:
        write_map(bag, "/map", 1.0, np.zeros((1, 1)))
        write_map(bag, "/local_map", 1.0, np.full((1, 1), 100))
        bag.odom(1.0, x=0.0, yaw=0.0)
    assert read_bag_map(path).data[0, 0] == 0.0  # several: /map
    assert read_bag_map(path, topic="/local_map").data[0, 0] == 1.0
    with pytest.raises(FileFormatError, match=r"topic '/odom' holds nav_msgs/msg/Odometry"):
        read_bag_map(path, topic="/odom")
    with pytest.raises(FileFormatError, match="no topic '/grid'; the bag has /local_map"):
        read_bag_map(path, topic="/grid")
    other = tmp_path / "other.bag"
    with BagWriter(other, ros1=True) as bag:
        write_map(bag, "/a", 1.0, np.zeros((1, 1)))
        write_map(bag, "/b", 1.0, np.zeros((1, 1)))
    with pytest.raises(FileFormatError, match=r"several .* topics \(/a .*/b .*pass --topic"):
        read_bag_map(other)


@pytest.mark.parametrize(
    ("info", "message"),
    [
        ({"data": np.array([0, 0, 101, -2], np.int8)}, "2 cells outside -1 (unknown) and 0..100"),
        ({"data": np.zeros(3, np.int8)}, "has 3 cells for width 2 x height 2"),
        ({"resolution": 0.0}, "resolution 0 m, outside"),
        ({"data": np.zeros(0, np.int8), "width": 0}, "has no cells (0 x 2)"),
        ({"x": math.inf}, "origin that is not a finite pose"),
        ({"tilt": True}, "tilted out of the plane"),
    ],
)
def test_bad_map_messages_are_one_clear_error(tmp_path: Path, info: dict, message: str) -> None:
    path = tmp_path / "bad.bag"
    with BagWriter(path, ros1=True) as bag:
        if info.pop("tilt", False):  # 90 degrees about x
            q = bag.t["geometry_msgs/msg/Quaternion"]
            info["orientation"] = q(x=math.sqrt(0.5), y=0.0, z=0.0, w=math.sqrt(0.5))
        write_map(bag, "/map", 1.0, np.zeros((2, 2)), **info)
    with pytest.raises(FileFormatError, match=re.escape(message)):
        read_bag_map(path)


def test_a_map_above_the_cell_limit_is_refused_before_converting(tmp_path: Path) -> None:
    path = tmp_path / "big.bag"
    with BagWriter(path, ros1=True) as bag:
        write_map(bag, "/map", 1.0, np.zeros((20, 30)))
    with pytest.raises(FileFormatError, match="20 x 30 cells, more than the limit of 100"):
        read_bag_map(path, max_cells=100)


# --------------------------------------------------------------------------------------------
# Through the CLI


def room() -> np.ndarray:
    """A 3 x 4 m room at 0.1 m, walls 1 cell thick, an inner wall from the bottom wall at
    column 12 up to row 18, and a post near the top-right corner: no symmetry, so a map
    read upside down or transposed does not score as the ideal."""
    p = np.zeros((30, 40), np.float32)
    p[0, :] = p[-1, :] = p[:, 0] = p[:, -1] = 1.0
    p[:18, 12] = 1.0
    p[24:26, 32:34] = 1.0
    return p


@pytest.fixture
def ideal(tmp_path: Path) -> Path:
    path = tmp_path / "ideal.yaml"
    OccupancyGrid(room(), GridSpec(0.1, 0.0, 0.0, 0.0, rows=30, cols=40)).write(path)
    return path


def scores(capsys: pytest.CaptureFixture[str], argv: list[str]) -> dict:
    capsys.readouterr()
    assert main(["score", *argv, "--json"]) == 0, capsys.readouterr().err
    return json.loads(capsys.readouterr().out)


@pytest.mark.parametrize("ros1", [True, False], ids=["ros1", "ros2"])
def test_score_a_map_from_a_bag(
    tmp_path: Path, ideal: Path, ros1: bool, capsys: pytest.CaptureFixture[str]
) -> None:
    path = bag_path(tmp_path, ros1)
    cells = (room() * 100).astype(np.int8)
    cells[10:12, 20:22] = -1  # a few cells the SLAM system did not see
    with BagWriter(path, ros1=ros1) as bag:
        write_map(bag, "/map", 10.0, cells[::-1])  # read upside down, as an image would be
        write_map(bag, "/map", 20.0, cells)
        bag.odom(20.0, x=0.0, yaw=0.0)
    last = scores(capsys, [str(ideal), str(path)])
    early = scores(capsys, [str(ideal), str(path), "--topic", "/map", "--at", "15"])
    # The last map is the ideal but for 4 unknown cells of 1200 (each (0 - 0.5)^2 in the map
    # score): no pair fails, no edge collides.
    assert last["cross_correlation"] > 0.99 and last["map_score"] == pytest.approx(4 * 0.25)
    assert last["path_analysis"]["false_negative_rate"] == 0.0
    assert last["path_analysis"]["false_positive_rate"] == 0.0
    # --at 15 takes the map of t = 10, upside down: its inner wall and post are mirrored.
    flipped = np.where(cells[::-1] < 0, 0.5, cells[::-1] / 100.0)
    assert early["map_score"] == pytest.approx(float(((room() - flipped) ** 2).sum()))
    assert early["map_score"] > 30 and early["cross_correlation"] < last["cross_correlation"]


def test_score_of_a_bag_without_the_topic_names_its_topics(
    tmp_path: Path, ideal: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "odom.bag"
    with BagWriter(path, ros1=True) as bag:
        bag.odom(0.0, x=0.0, yaw=0.0)
        bag.scan(0.5, [1.0, 2.0, 3.0])
    for argv in ([str(ideal), str(path)], [str(ideal), str(path), "--topic", "/map"]):
        capsys.readouterr()
        assert main(["score", *argv]) == 1
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("mapbench: error: ")
        assert (
            "the bag has /odom (nav_msgs/msg/Odometry), /scan (sensor_msgs/msg/LaserScan)"
            in (err[0])
        )
    assert main(["score", str(ideal), str(ideal), "--topic", "/map"]) == 1
    assert "--topic and --at are for ROS bags" in capsys.readouterr().err


def test_log_info_reads_a_sensor_bag(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "run"
    with BagWriter(path, ros1=False) as bag:
        bag.static(("base_link", "laser", 0.2, 0.0, 0.0))
        for k in range(3):
            bag.odom(float(k), x=float(k), yaw=0.0)
            bag.scan(k + 0.5, [1.0, 2.0, 3.0])
    capsys.readouterr()
    assert main(["log", "info", str(path)]) == 0
    out = capsys.readouterr().out
    # Scans at 0.5, 1.5 and 2.5 s; the last is after the last odometry (2 s) and dropped.
    assert "format         rosbag2" in out and "steps          2\n" in out
    assert "  - 1 steps outside the odometry's time span dropped" in out
    assert main(["log", "info", str(path), "--strict"]) == 1
    assert "1 findings (--strict)" in capsys.readouterr().err
