"""Sensor log files: CARMEN logs (written and read back, hand-written texts, the real Radish
logs), the Udacity sonar log, and ROS 1 / ROS 2 bags written here with rosbags.

The counts checked for the real logs were found independently of mapbench with the shell
commands quoted beside them, run in ``shared/data/logs``.
"""

from __future__ import annotations

import gzip
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from mapbench.errors import FileFormatError, InvalidInputError, MapbenchError
from mapbench.logs import (
    PIONEER_3DX,
    UDACITY_SONAR,
    ReadingKind,
    SensorLog,
    SensorRig,
    Transducer,
    read_carmen,
    read_radish,
    read_rosbag,
    read_udacity_sonar,
    write_carmen,
)
from mapbench.logs.carmen import TRUTH_LINE

ARRAYS = ("times_s", "odom_poses", "ranges_m", "true_poses", "no_echo", "kinds", "true_ranges_m")
K = ReadingKind


def sonar_log() -> SensorLog:
    """4 steps of the Pioneer ring with every reading kind, a direct echo clipped to the
    maximum range (so the no-echo flags are not ``range >= max``) and an infinite true range."""
    rng = np.random.default_rng(7)
    steps = 4
    ranges = np.round(rng.uniform(0.1, 5.0, (steps, 16)), 2).astype(np.float32)
    kinds = rng.integers(1, 5, (steps, 16)).astype(np.uint8)
    kinds[0, :5] = [K.UNKNOWN, K.DIRECT, K.MULTIPATH, K.CROSSTALK, K.NONE]
    ranges[kinds == K.NONE] = 5.0
    kinds[1, 3], ranges[1, 3] = K.DIRECT, 5.0  # an echo at the limit, not a no-echo reading
    true_ranges = rng.uniform(0.1, 6.0, (steps, 16)).astype(np.float32)
    true_ranges[2, 7] = np.inf
    return SensorLog(
        rig=PIONEER_3DX,
        times_s=[0.0, 0.1, 0.2, 0.30000000000000004],
        odom_poses=rng.normal(size=(steps, 3)),
        ranges_m=ranges,
        true_poses=rng.normal(size=(steps, 3)),
        no_echo=kinds == K.NONE,
        kinds=kinds,
        true_ranges_m=true_ranges,
        meta={"seed": 7, "simulator": "mapbench"},
    )


def laser_rig(x_m: float = 0.1) -> SensorRig:
    yaws = np.linspace(-math.pi / 2, math.pi / 2, 5)
    return SensorRig(
        name="lidar5",
        kind="laser",
        transducers=tuple(Transducer(x_m, 0.0, float(a)) for a in yaws),
        beam_width_rad=0.0,
        min_range_m=0.05,
        max_range_m=8.0,
        robot_radius_m=0.2,
    )


def laser_log(x_m: float = 0.1, true_poses: bool = True) -> SensorLog:
    rng = np.random.default_rng(3)
    ranges = np.float32(rng.uniform(0.05, 8.0, (3, 5)))
    ranges[1, 2] = 8.0
    return SensorLog(
        rig=laser_rig(x_m),
        times_s=[1.0, 1.5, 2.25],
        odom_poses=rng.normal(size=(3, 3)),
        ranges_m=ranges,
        true_poses=rng.normal(size=(3, 3)) if true_poses else None,
    )


def assert_same(a: SensorLog, b: SensorLog, *, pose_atol: float = 0.0) -> None:
    assert b.rig == a.rig
    for name in ARRAYS:
        x, y = getattr(a, name), getattr(b, name)
        if x is None or y is None:
            assert x is None and y is None, name
        elif name == "true_poses" and pose_atol:
            np.testing.assert_allclose(y, x, rtol=0, atol=pose_atol)
        else:
            np.testing.assert_array_equal(y, x, err_msg=name)
            assert y.dtype == x.dtype, name


# --------------------------------------------------------------------------------------------
# CARMEN: round trips


@pytest.mark.parametrize("name", ["run.log", "run.log.gz"])
def test_sonar_log_round_trip_keeps_every_array(tmp_path: Path, name: str) -> None:
    log = sonar_log()
    write_carmen(log, tmp_path / name)
    back = read_carmen(tmp_path / name)
    assert_same(log, back)
    assert back.meta["seed"] == 7 and back.meta["reading_type"] == "SONAR"
    assert back.meta["true_pose_source"] == "line"
    assert back.meta["skipped_lines"] == back.meta["malformed_lines"] == 0


@pytest.mark.parametrize("name", ["scan.log", "scan.log.gz"])
def test_laser_log_round_trip(tmp_path: Path, name: str) -> None:
    # The FLASER pose is the laser's, 0.1 m ahead of the robot: the true poses come back
    # through one rotation, to within rounding.
    log = laser_log()
    write_carmen(log, tmp_path / name)
    back = read_carmen(tmp_path / name)
    assert_same(log, back, pose_atol=1e-12)
    assert back.meta["reading_type"] == "FLASER"


def test_laser_log_at_the_robot_centre_round_trips_exactly(tmp_path: Path) -> None:
    log = laser_log(x_m=0.0)
    write_carmen(log, tmp_path / "scan.log")
    assert_same(log, read_carmen(tmp_path / "scan.log"))


def test_log_without_true_poses_or_truth_reads_back_without_them(tmp_path: Path) -> None:
    log = laser_log(true_poses=False)
    write_carmen(log, tmp_path / "scan.log")
    lines = (tmp_path / "scan.log").read_text().splitlines()
    assert not any(line.startswith("MAPBENCH_TRUTH") for line in lines)
    back = read_carmen(tmp_path / "scan.log")
    assert back.true_poses is None and back.true_ranges_m is None
    assert_same(log, back)


def test_gzipped_log_is_gzip_and_the_same_bytes_every_time(tmp_path: Path) -> None:
    write_carmen(sonar_log(), tmp_path / "a.log.gz")
    write_carmen(sonar_log(), tmp_path / "b.log.gz")
    data = (tmp_path / "a.log.gz").read_bytes()
    assert data[:2] == b"\x1f\x8b" and data == (tmp_path / "b.log.gz").read_bytes()
    write_carmen(sonar_log(), tmp_path / "a.log")
    assert gzip.decompress(data) == (tmp_path / "a.log").read_bytes()


def test_written_sonar_and_truth_lines_have_the_documented_fields(tmp_path: Path) -> None:
    rig = SensorRig("pair", "sonar", (Transducer(0.1, 0.2, 0.5), Transducer(-0.1, 0.0, 3.0)),
                    beam_width_rad=0.25, min_range_m=0.1, max_range_m=4.0)  # fmt: skip
    log = SensorLog(
        rig=rig,
        times_s=[12.5],
        odom_poses=[[1.0, 2.0, 0.5]],
        ranges_m=[[1.25, 4.0]],
        true_poses=[[1.5, 2.5, -0.25]],
        kinds=[[K.DIRECT, K.NONE]],
        true_ranges_m=[[1.2, np.nan]],
    )
    write_carmen(log, tmp_path / "pair.log")
    lines = (tmp_path / "pair.log").read_text().splitlines()
    # cone n r1 r2 (x y theta)*2, robot pose in the world, odometry pose, timestamps
    assert lines[-2] == (
        "SONAR 0.25 2 1.25 4 0.1 0.2 0.5 -0.1 0.0 3.0 1.5 2.5 -0.25 1.0 2.0 0.5 12.5 mapbench 12.5"
    )
    # n, kinds, no-echo flags, true ranges, timestamps
    assert lines[-1] == "MAPBENCH_TRUTH 2 1 4 0 1 1.2 nan 12.5 mapbench 12.5"
    assert "PARAM mapbench_transducers 0.1,0.2,0.5;-0.1,0.0,3.0 nohost 0" in lines
    assert_same(log, read_carmen(tmp_path / "pair.log"))


def test_write_refuses_what_the_format_cannot_hold(tmp_path: Path) -> None:
    bad_name = SensorRig("my rig", "sonar", (Transducer(0, 0, 0),), 0.5, 0.1, 5.0)
    log = SensorLog(rig=bad_name, times_s=[0.0], odom_poses=[[0, 0, 0]], ranges_m=[[1.0]])
    with pytest.raises(InvalidInputError, match="whitespace"):
        write_carmen(log, tmp_path / "x.log")
    two_origins = SensorRig("l", "laser", (Transducer(0, 0, 0), Transducer(0.1, 0, 1)), 0, 0, 5)
    log = SensorLog(rig=two_origins, times_s=[0.0], odom_poses=[[0, 0, 0]], ranges_m=[[1, 2]])
    with pytest.raises(InvalidInputError, match="one origin"):
        write_carmen(log, tmp_path / "x.log")
    log = laser_log()
    partly_known = SensorLog(
        rig=log.rig,
        times_s=log.times_s,
        odom_poses=log.odom_poses,
        ranges_m=log.ranges_m,
        true_poses=np.where([[0], [1], [0]], np.nan, log.true_poses),
    )
    with pytest.raises(InvalidInputError, match="NaN rows"):
        write_carmen(partly_known, tmp_path / "x.log")
    with pytest.raises(InvalidInputError):
        write_carmen("not a log", tmp_path / "x.log")  # type: ignore[arg-type]


# --------------------------------------------------------------------------------------------
# CARMEN: hand-written logs

# Line numbers matter below: line 7 is malformed (3 readings announced, 2 given), line 8 is of
# an unknown type. Readings of 20 are the no-return value (the largest reading).
FLASER_LOG = """\
# CARMEN Logfile
PARAM robot_frontlaser_offset 0.0 nohost 0
ODOM 0 0 0 0 0 0 0.9 host 0.9
FLASER 3 1.5 2.5 20 0 0 0 0 0 0 1.0 host 1.0
NEFF 12.5
SYNC tag 1.1 host 1.1
FLASER 3 1.5 2.5 1.1 0 0 0 0 0 1.2 host 1.2
FOO 1 2 3
FLASER 3 1.25 20 3 0.5 0 0.1 0.4 0 0.1 2.0 host 2.0
FLASER 3 1 2 3 1 0 0.2 0.9 0 0.2 3.0 host 3.0
"""


def write(tmp_path: Path, text: str, name: str = "t.log") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_flaser_log_skips_unknown_and_malformed_lines_and_counts_them(tmp_path: Path) -> None:
    path = write(tmp_path, FLASER_LOG)
    log = read_carmen(path)
    assert log.steps == 3
    np.testing.assert_array_equal(log.times_s, [1.0, 2.0, 3.0])
    assert log.meta["skipped_lines"] == 1 and log.meta["skipped_types"] == {"FOO": 1}
    assert log.meta["malformed_lines"] == 1
    assert log.meta["malformed"] == [f"{path}:7: FLASER: 3 readings need 14 fields, got 13"]
    assert log.meta["line_counts"] == {
        "FLASER": 4, "FOO": 1, "NEFF": 1, "ODOM": 1, "PARAM": 1, "SYNC": 1,
    }  # fmt: skip
    # 3 beams over 180 degrees; the largest reading is the maximum range and no echo.
    np.testing.assert_allclose(log.rig.poses()[:, 2], [-math.pi / 2, 0, math.pi / 2])
    assert log.rig.kind == "laser" and log.rig.max_range_m == 20.0
    np.testing.assert_array_equal(log.no_echo, [[0, 0, 1], [0, 1, 0], [0, 0, 0]])
    # Odometry from the FLASER line, no true poses without TRUEPOS lines (pose="auto").
    np.testing.assert_array_equal(log.odom_poses[1], [0.4, 0.0, 0.1])
    assert log.true_poses is None
    assert read_carmen(path, pose="line").true_poses[1].tolist() == [0.5, 0.0, 0.1]


def test_strict_raises_at_the_malformed_line(tmp_path: Path) -> None:
    with pytest.raises(FileFormatError, match=r"t\.log: line 7: FLASER: 3 readings need 14") as e:
        read_carmen(write(tmp_path, FLASER_LOG), strict=True)
    assert e.value.line == 7


@pytest.mark.parametrize(
    ("line", "reason"),
    [
        ("FLASER 2 1 2 nan 0 0 0 0 0 1.0 h 1.0", "FLASER: pose is not finite"),
        ("FLASER 2 1 -2 0 0 0 0 0 0 1.0 h 1.0", "FLASER: a range is not finite or outside"),
        ("FLASER 2 1 x 0 0 0 0 0 0 1.0 h 1.0", "FLASER: 'x' is not a number"),
        ("FLASER two 1 2 0 0 0 0 0 0 1.0 h 1.0", "FLASER: field 2 must be the number"),
        ("FLASER 2 1 2 0 0 0 0 0 0 inf h 1.0", "FLASER: timestamp is not finite"),
        ("ODOM 1 2 3 h 1.0", "ODOM: expected 10 fields, got 6"),
        ("MAPBENCH_TRUTH 2 1 1 0 0 1 1 1.0 h 1.0", "MAPBENCH_TRUTH: must follow the FLASER"),
    ],
)
def test_each_kind_of_malformed_line_is_named(tmp_path: Path, line: str, reason: str) -> None:
    good = "FLASER 2 1 2 0 0 0 0 0 0 0.5 h 0.5\n"
    path = write(tmp_path, good + "PARAM p 1\n" + line + "\n")
    log = read_carmen(path)
    assert log.steps == 1 and log.meta["malformed_lines"] == 1
    assert log.meta["malformed"][0].startswith(f"{path}:3: {reason}")
    with pytest.raises(FileFormatError, match="line 3"):
        read_carmen(path, strict=True)


OUT_OF_ORDER = """\
FLASER 2 1 1 0 0 0 0 0 0 1.0 h 1.0
FLASER 2 3 3 0 0 0 0 0 0 3.0 h 3.0
FLASER 2 2 2 0 0 0 0 0 0 2.0 h 2.0
"""


def test_backwards_timestamps_are_refused_naming_the_line(tmp_path: Path) -> None:
    path = write(tmp_path, OUT_OF_ORDER)
    with pytest.raises(FileFormatError, match=r"line 3: timestamp 2\.0 is earlier .*order='time'"):
        read_carmen(path, order="refuse")
    with pytest.raises(InvalidInputError, match="order must be one of"):
        read_carmen(path, order="sorted")


def test_backwards_timestamps_keep_the_file_order_by_default(tmp_path: Path) -> None:
    # The third line's 2.0 follows 3.0: kept third, its time raised to 3.0.
    log = read_carmen(write(tmp_path, OUT_OF_ORDER))
    np.testing.assert_array_equal(log.times_s, [1.0, 3.0, 3.0])
    np.testing.assert_array_equal(log.ranges_m[:, 0], [1.0, 3.0, 2.0])
    assert log.meta["out_of_order"] == 1 and log.meta["order"] == "file"
    assert log.meta["raised_timestamps"] == 1 and log.meta["largest_backward_s"] == 1.0


def test_sort_orders_the_steps_by_time_and_reports_it(tmp_path: Path) -> None:
    log = read_carmen(write(tmp_path, OUT_OF_ORDER), order="time")
    np.testing.assert_array_equal(log.times_s, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(log.ranges_m[:, 0], [1.0, 2.0, 3.0])
    assert log.meta["out_of_order"] == 1 and log.meta["order"] == "time"
    assert log.meta["raised_timestamps"] == 0


# CARMEN's own SONAR lines (no poses): odometry from ODOM lines (one out of order, sorted
# before interpolating), truth from TRUEPOS lines, both linear in time.
CARMEN_SONAR = """\
ODOM 0 0 0 0 0 0 0.0 h 0.0
ODOM 2 0 0.2 0 0 0 2.0 h 2.0
ODOM 1 0 0.1 0 0 0 1.0 h 1.0
TRUEPOS 10 0 3.1 0 0 0 0.0 h 0.0
TRUEPOS 12 0 -3.1 0 0 0 2.0 h 2.0
SONAR 0.5 2 1.5 2.5 0.1 0 0 -0.1 0 3.14 0.5 h 0.5
SONAR 0.5 2 1.75 3 0.1 0 0 -0.1 0 3.14 1.5 h 1.5
"""


def test_carmen_sonar_takes_odometry_from_odom_and_truth_from_truepos(tmp_path: Path) -> None:
    log = read_carmen(write(tmp_path, CARMEN_SONAR))
    assert log.rig.kind == "sonar" and log.rig.beam_width_rad == 0.5
    assert log.rig.transducers == (Transducer(0.1, 0, 0), Transducer(-0.1, 0, 3.14))
    assert log.meta["odom_source"] == "ODOM" and log.meta["odom_out_of_order"] == 1
    np.testing.assert_allclose(log.odom_poses, [[0.5, 0, 0.05], [1.5, 0, 0.15]])
    # Heading from 3.1 to -3.1 the short way, through pi: 0.5 s of 2 s is a quarter of 0.083.
    step = 2 * math.pi - 6.2
    np.testing.assert_allclose(log.true_poses[0], [10.5, 0, 3.1 + step / 4])
    np.testing.assert_allclose(log.true_poses[1], [11.5, 0, 3.1 + 3 * step / 4 - 2 * math.pi])
    assert log.meta["true_pose_source"] == "truepos"
    assert read_carmen(write(tmp_path, CARMEN_SONAR), pose="none").true_poses is None


def test_laser_pose_on_the_line_is_moved_back_to_the_robot(tmp_path: Path) -> None:
    # Laser 0.2 m ahead of the robot, robot heading 90 degrees: the robot is 0.2 m behind
    # (in -y) the laser.
    text = "PARAM robot_frontlaser_offset 0.2\nFLASER 1 3 5 5.2 1.5707963267948966 0 0 0 1 h 1\n"
    log = read_carmen(write(tmp_path, text), pose="line")
    np.testing.assert_allclose(log.true_poses, [[5.0, 5.0, math.pi / 2]], atol=1e-12)
    assert log.rig.transducers == (Transducer(0.2, 0, 0),)


def test_robotlaser1_lines_give_the_laser_settings_and_mounting(tmp_path: Path) -> None:
    # start -0.5 rad, fov 1, resolution 0.5, max 8; robot at (1, 2, 0), laser at (1.3, 2, 0):
    # mounted 0.3 m ahead. The old form (no remissions, no turn_axis) and the new one.
    settings = "ROBOTLASER1 0 -0.5 1 0.5 8 0.01 0 3 1 8 2"
    text = (
        f"{settings} 0 1.3 2 0 1 2 0 0 0 0.5 0.2 0 1.0 h 1.0\n"
        f"{settings} 1.3 2 0 1 2 0 0 0 0.5 0.2 2.0 h 2.0\n"
        "FLASER 3 1 2 3 0 0 0 0 0 0 9.0 h 9.0\n"
    )
    log = read_carmen(write(tmp_path, text))
    assert log.meta["reading_type"] == "ROBOTLASER1" and log.steps == 2
    assert log.rig.max_range_m == 8.0
    np.testing.assert_allclose(log.rig.poses(), [[0.3, 0, -0.5], [0.3, 0, 0], [0.3, 0, 0.5]])
    np.testing.assert_array_equal(log.no_echo, [[0, 1, 0], [0, 1, 0]])
    np.testing.assert_array_equal(log.odom_poses, [[1, 2, 0], [1, 2, 0]])
    with pytest.raises(InvalidInputError, match="ROBOTLASER1"):
        read_carmen(write(tmp_path, text), pose="line")


def test_a_log_with_sonar_and_laser_needs_a_choice(tmp_path: Path) -> None:
    path = write(tmp_path, CARMEN_SONAR + OUT_OF_ORDER)
    with pytest.raises(FileFormatError, match="sensor='sonar' or sensor='laser'"):
        read_carmen(path)
    assert read_carmen(path, sensor="sonar").steps == 2
    assert read_carmen(path, sensor="laser", order="time").steps == 3


def test_rig_and_max_range_arguments_override_the_log(tmp_path: Path) -> None:
    path = write(tmp_path, FLASER_LOG)
    log = read_carmen(path, max_range_m=10.0)
    assert log.rig.max_range_m == 10.0
    np.testing.assert_array_equal(log.ranges_m[0], [1.5, 2.5, 10.0])  # 20 -> 10, no echo
    rig = SensorRig("mine", "laser", tuple(Transducer(0, 0, a) for a in (-1, 0, 1)), 0, 0, 25)
    assert read_carmen(path, rig=rig).rig == rig
    with pytest.raises(InvalidInputError, match="sonar"):
        read_carmen(path, rig=rig, sensor="sonar")


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("# nothing\nODOM 0 0 0 0 0 0 1 h 1\n", "no reading lines"),
        ("FLASER 1 2 0 0 0 0 0 0 1 h 1\n", "pose='truepos' but the log has no valid TRUEPOS"),
        ("FLASER 1 x 0 0 0 0 0 0 1 h 1\n", "no valid FLASER lines"),
        ("PARAM mapbench_rig_kind sonar\nSONAR 1 1 1 0 0 0 1 h 1\n", "bad mapbench rig header"),
    ],
)
def test_logs_that_cannot_be_read_say_why(tmp_path: Path, text: str, message: str) -> None:
    pose = "truepos" if "truepos" in message else "auto"
    with pytest.raises(FileFormatError, match=message):
        read_carmen(write(tmp_path, text), pose=pose)


def test_unreadable_files_and_bad_arguments(tmp_path: Path) -> None:
    with pytest.raises(FileFormatError, match="cannot read"):
        read_carmen(tmp_path / "missing.log")
    with pytest.raises(FileFormatError, match="gzip"):
        read_carmen(write(tmp_path, "FLASER 1 2 0 0 0 0 0 0 1 h 1\n", "plain.log.gz"))
    path = write(tmp_path, OUT_OF_ORDER)
    for bad in ({"sensor": "lidar"}, {"pose": "best"}, {"max_range_m": -1.0}, {"rig": "x"}):
        with pytest.raises(InvalidInputError):
            read_carmen(path, **bad)  # type: ignore[arg-type]


_FUZZ_TOKENS = [
    "nan", "inf", "-1", "x", "", "0", "3", "1e309", "FLASER", "SONAR", TRUTH_LINE, "#",
    # Issue 16's classes: Unicode digits, overflowing and far values, huge integers.
    "\u00b2", "\u0663", "1_0", "3.5e38", "1e308", "-1e308", "9" * 5000, "1e-320",
    "# MAPBENCH_META", '{"steps":', "[[[[", "PARAM", "mapbench_transducers",
]  # fmt: skip


@settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    base=st.sampled_from(["flaser", "carmen-sonar", "mapbench-sonar"]),
    edits=st.lists(
        st.tuples(st.integers(0, 10**6), st.integers(0, 10**6), st.sampled_from(_FUZZ_TOKENS)),
        min_size=1,
        max_size=4,
    ),
    options=st.sampled_from(
        [{}, {"order": "time"}, {"strict": True}, {"pose": "line", "order": "refuse"}]
    ),
)
def test_mangled_logs_read_or_fail_cleanly(tmp_path: Path, base, edits, options) -> None:
    # Token replacements anywhere: the reader returns a valid log or raises a MapbenchError
    # (which the CLI prints as one line), never anything else.
    if base == "mapbench-sonar":
        write_carmen(sonar_log(), tmp_path / "base.log")
        text = (tmp_path / "base.log").read_text()
    else:
        text = FLASER_LOG if base == "flaser" else CARMEN_SONAR
    lines = text.splitlines()
    for line_at, token_at, token in edits:
        tokens = lines[line_at % len(lines)].split(" ")
        tokens[token_at % len(tokens)] = token
        lines[line_at % len(lines)] = " ".join(tokens)
    path = write(tmp_path, "\n".join(lines) + "\n", "fuzz.log")
    try:
        log = read_carmen(path, **options)
    except MapbenchError:
        return
    assert isinstance(log, SensorLog) and (np.diff(log.times_s) >= 0).all()


# --------------------------------------------------------------------------------------------
# The real logs


@pytest.mark.shared_data
def test_every_real_log_loads(shared_data: Path) -> None:
    logs = shared_data / "logs"
    found = sorted(p.name for p in logs.iterdir())
    assert found == [
        "aces-corrected.log.gz",
        "intel-corrected.log.gz",
        "udacity-sonar-measurement.txt",
        "udacity-sonar-poses.txt",
    ], "a new log: teach this test how to read it"
    for name in found[:2]:
        assert read_radish(logs / name).steps > 0
    udacity = read_udacity_sonar(logs / found[2], logs / found[3])
    assert udacity.steps > 0


@pytest.mark.shared_data
@pytest.mark.parametrize(
    ("name", "counts", "no_return_m", "no_returns", "backwards", "odom_backwards"),
    [
        # zcat intel-corrected.log.gz | awk '{print $1}' | sort | uniq -c
        #   -> 2 #, 910 FLASER, 910 NEFF, 14541 ODOM, 2 PARAM
        # zcat intel-corrected.log.gz | awk '$1=="FLASER"{for(i=3;i<=182;i++) if ($i==81.83) c++}
        #   END{print c}'  -> 4172
        # zcat intel-corrected.log.gz | awk '$1=="FLASER"{if ($189+0 < t) c++; t=$189+0}
        #   END{print c}'  -> 4  (and with $1=="ODOM" and $8: 1498)
        (
            "intel-corrected.log.gz",
            {"FLASER": 910, "NEFF": 910, "ODOM": 14541, "PARAM": 2},
            81.83,
            4172,
            4,
            1498,
        ),
        # The same commands on aces-corrected.log.gz: 2 #, 440 FLASER, 440 NEFF, 7814 ODOM,
        # 4 PARAM; 620 readings of 50; 0 FLASER and 440 ODOM timestamps going backwards.
        (
            "aces-corrected.log.gz",
            {"FLASER": 440, "NEFF": 440, "ODOM": 7814, "PARAM": 4},
            50.0,
            620,
            0,
            440,
        ),
    ],
)
def test_radish_logs_match_an_independent_count(
    shared_data: Path,
    name: str,
    counts: dict[str, int],
    no_return_m: float,
    no_returns: int,
    backwards: int,
    odom_backwards: int,
) -> None:
    log = read_radish(shared_data / "logs" / name)
    meta = log.meta
    assert log.steps == counts["FLASER"] and meta["line_counts"] == counts
    assert meta["skipped_lines"] == 0 and meta["malformed_lines"] == 0
    assert meta["out_of_order"] == backwards and meta["odom_out_of_order"] == odom_backwards
    assert log.rig.n == 180 and log.rig.max_range_m == pytest.approx(no_return_m)
    assert int(log.no_echo.sum()) == no_returns
    assert (np.diff(log.times_s) >= 0).all()
    # Every FLASER line is followed by an ODOM copy of its corrected pose.
    assert meta["odom_source"] == "reconstructed" and meta["odom_copies"] == counts["FLASER"]
    # The rebuilt odometry moves like the corrected poses from scan to scan, give or take.
    odom_step = np.hypot(*np.diff(log.odom_poses[:, :2], axis=0).T)
    true_step = np.hypot(*np.diff(log.true_poses[:, :2], axis=0).T)
    assert np.median(np.abs(odom_step - true_step)) < 0.05


@pytest.mark.shared_data
def test_intel_odometry_is_rebuilt_from_the_odom_lines(shared_data: Path) -> None:
    # zcat intel-corrected.log.gz | sed -n '174,176p;186,187p' (cut): the last ODOM line
    # before the first scan, the scan's corrected pose, and the last ODOM before the second.
    log = read_radish(shared_data / "logs" / "intel-corrected.log.gz")
    first_odom = np.array([0.698035, -0.0132843, -0.460915])
    corrected = np.array([0.600266, -0.0320327, -0.354665])
    before_second = np.array([0.60258, -0.034798, -0.920053])
    np.testing.assert_array_equal(log.odom_poses[0], first_odom)
    np.testing.assert_array_equal(log.true_poses[0], corrected)
    # The odometry's motion between the scans, seen from the first corrected pose, applied
    # to the first odometry pose.
    c, s = math.cos(corrected[2]), math.sin(corrected[2])
    dx, dy = before_second[:2] - corrected[:2]
    forward, left = c * dx + s * dy, -s * dx + c * dy
    c0, s0 = math.cos(first_odom[2]), math.sin(first_odom[2])
    expected = [
        first_odom[0] + c0 * forward - s0 * left,
        first_odom[1] + s0 * forward + c0 * left,
        first_odom[2] + before_second[2] - corrected[2],
    ]
    np.testing.assert_allclose(log.odom_poses[1], expected, atol=1e-12)


@pytest.mark.shared_data
def test_intel_log_with_order_refuse_names_its_first_backwards_scan(shared_data: Path) -> None:
    with pytest.raises(FileFormatError, match=r"line 5647: timestamp 940\.54"):
        read_carmen(shared_data / "logs" / "intel-corrected.log.gz", order="refuse")


@pytest.mark.shared_data
def test_udacity_log_units(shared_data: Path) -> None:
    logs = shared_data / "logs"
    log = read_udacity_sonar(
        logs / "udacity-sonar-measurement.txt", logs / "udacity-sonar-poses.txt"
    )
    # wc -l: 413 rows in each file; join <(cut -d' ' -f1 m) <(cut -d' ' -f1 p) | wc -l: 413.
    assert log.steps == 413 and log.rig == UDACITY_SONAR
    assert log.meta["unmatched_measurements"] == log.meta["unmatched_poses"] == 0
    # awk '{for(i=2;i<=9;i++) if($i==5110) a++; else if ($i>5000) b++} END{print a, b}'
    #   -> 1068 23
    assert log.meta["no_echo_readings"] == 1068 and log.meta["beyond_limit_readings"] == 23
    assert int(log.no_echo.sum()) == 1068 + 23
    # First row: 1686487 5110 5110 2320 2360 5110 5110 2160 1190 (mm; 5110 = no echo).
    assert log.times_s[0] == 1686.487
    np.testing.assert_array_equal(log.ranges_m[0], np.float32([5, 5, 2.32, 2.36, 5, 5, 2.16, 1.19]))
    np.testing.assert_array_equal(log.no_echo[0], [1, 1, 0, 0, 1, 1, 0, 0])
    # Last pose row: 1779324 16842 -9437 2631 (mm, mm, tenths of a degree).
    np.testing.assert_allclose(log.true_poses[-1], [16.842, -9.437, math.radians(263.1)])
    np.testing.assert_array_equal(log.odom_poses, log.true_poses)


def test_udacity_reader_joins_on_time_and_names_bad_rows(tmp_path: Path) -> None:
    m = write(tmp_path, "10 100 200 300 400 500 600 700 5110\n20 1 2 3 4 5 6 7 8\n", "m.txt")
    p = write(tmp_path, "20 1000 -2000 900\n30 0 0 0\n", "p.txt")
    log = read_udacity_sonar(m, p)
    assert log.steps == 1 and log.times_s[0] == 0.02
    assert log.meta["unmatched_measurements"] == 1 and log.meta["unmatched_poses"] == 1
    np.testing.assert_allclose(log.true_poses[0], [1.0, -2.0, math.pi / 2])
    with pytest.raises(FileFormatError, match=r"p\.txt: line 2: expected 4 numbers, got 3"):
        read_udacity_sonar(m, write(tmp_path, "20 0 0 0\n30 0 0\n", "p.txt"))
    with pytest.raises(FileFormatError, match="line 2: timestamp 20 repeats"):
        read_udacity_sonar(m, write(tmp_path, "20 0 0 0\n20 1 1 1\n", "p.txt"))


# --------------------------------------------------------------------------------------------
# ROS bags


def _ros_types(ros1: bool):
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    if ros1:  # the Noetic store has no tf2_msgs; its definition is one line
        store.register(
            get_types_from_msg(
                "geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"
            )
        )
    return store


class BagWriter:
    """Builds the messages of one typestore and writes them with rosbags."""

    def __init__(self, path: Path, ros1: bool) -> None:
        self.ros1 = ros1
        self.store = _ros_types(ros1)
        self.t = self.store.types
        self.writer = Writer1(path) if ros1 else Writer2(path, version=9)
        self.connections: dict[str, object] = {}

    def __enter__(self) -> BagWriter:
        self.writer.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.writer.close()

    def header(self, t: float, frame: str):
        sec = math.floor(t)
        stamp = self.t["builtin_interfaces/msg/Time"](sec=sec, nanosec=round((t - sec) * 1e9))
        extra = {"seq": 0} if self.ros1 else {}
        return self.t["std_msgs/msg/Header"](stamp=stamp, frame_id=frame, **extra)

    def write(self, topic: str, t: float, msg) -> None:
        msgtype = msg.__msgtype__
        if topic not in self.connections:
            self.connections[topic] = self.writer.add_connection(
                topic, msgtype, typestore=self.store
            )
        serialize = self.store.serialize_ros1 if self.ros1 else self.store.serialize_cdr
        self.writer.write(self.connections[topic], round(t * 1e9), serialize(msg, msgtype))

    def quaternion(self, yaw: float):
        return self.t["geometry_msgs/msg/Quaternion"](
            x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)
        )

    def odom(self, t: float, x: float, yaw: float) -> None:
        T = self.t
        zero = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
        pose = T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=x, y=0.0, z=0.0),
            orientation=self.quaternion(yaw),
        )
        msg = T["nav_msgs/msg/Odometry"](
            header=self.header(t, "odom"),
            child_frame_id="base_link",
            pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](
                twist=T["geometry_msgs/msg/Twist"](linear=zero, angular=zero),
                covariance=np.zeros(36),
            ),
        )
        self.write("/odom", t, msg)

    def static(self, *frames: tuple[str, str, float, float, float]) -> None:
        T = self.t
        transforms = [
            T["geometry_msgs/msg/TransformStamped"](
                header=self.header(0.0, parent),
                child_frame_id=child,
                transform=T["geometry_msgs/msg/Transform"](
                    translation=T["geometry_msgs/msg/Vector3"](x=x, y=y, z=0.1),
                    rotation=self.quaternion(yaw),
                ),
            )
            for parent, child, x, y, yaw in frames
        ]
        self.write("/tf_static", 0.0, T["tf2_msgs/msg/TFMessage"](transforms=transforms))

    def scan(self, t: float, ranges: list[float]) -> None:
        msg = self.t["sensor_msgs/msg/LaserScan"](
            header=self.header(t, "laser"),
            angle_min=-0.5, angle_max=0.5, angle_increment=0.5, time_increment=0.0,
            scan_time=0.1, range_min=0.1, range_max=10.0,
            ranges=np.array(ranges, np.float32), intensities=np.zeros(0, np.float32),
        )  # fmt: skip
        self.write("/scan", t, msg)

    def sonar(self, topic: str, t: float, value: float) -> None:
        msg = self.t["sensor_msgs/msg/Range"](
            header=self.header(t, topic.strip("/")),
            radiation_type=0, field_of_view=0.5, min_range=0.1, max_range=4.0, range=value,
        )  # fmt: skip
        self.write(topic, t, msg)


def test_ros2_bag_laser_scans_with_odometry(tmp_path: Path) -> None:
    path = tmp_path / "run"
    with BagWriter(path, ros1=False) as bag:
        # The laser 0.2 m ahead of base_link, through a mount frame turned 90 degrees left.
        bag.static(("base_link", "mount", 0.2, 0.0, math.pi / 2), ("mount", "laser", 0.0, 0.0, 0.0))
        for k in range(4):
            bag.odom(float(k), x=float(k), yaw=0.1 * k)
            bag.scan(k + 0.5, [1.0 + k, math.inf, 11.0 if k else math.nan])
    log = read_rosbag(path)
    # Scans at 0.5, 1.5 and 2.5 s; the one at 3.5 s is after the last odometry.
    np.testing.assert_allclose(log.times_s, [0.5, 1.5, 2.5])
    assert log.meta["dropped_steps"] == 1 and log.meta["format"] == "rosbag2"
    np.testing.assert_array_equal(log.ranges_m, [[1, 10, 10], [2, 10, 10], [3, 10, 10]])
    np.testing.assert_array_equal(log.no_echo, [[0, 1, 1]] * 3)
    np.testing.assert_allclose(log.odom_poses, [[0.5, 0, 0.05], [1.5, 0, 0.15], [2.5, 0, 0.25]])
    np.testing.assert_allclose(
        log.rig.poses(), [[0.2, 0, math.pi / 2 + a] for a in (-0.5, 0, 0.5)], atol=1e-12
    )
    assert (log.rig.kind, log.rig.min_range_m, log.rig.max_range_m) == (
        "laser",
        float(np.float32(0.1)),
        10.0,
    )
    assert log.true_poses is None


def test_ros1_bag_range_topics_make_sonar_steps_of_complete_sets(tmp_path: Path) -> None:
    path = tmp_path / "run.bag"
    with BagWriter(path, ros1=True) as bag:
        bag.static(
            ("base_link", "sonar0", 0.1, 0.05, 0.3), ("base_link", "sonar1", 0.1, -0.05, -0.3)
        )
        bag.odom(0.0, x=0.0, yaw=0.0)
        bag.odom(1.0, x=1.0, yaw=0.0)
        bag.sonar("/sonar0", 0.1, 1.0)
        bag.sonar("/sonar1", 0.2, math.inf)  # no echo
        bag.sonar("/sonar0", 0.3, 2.0)  # superseded by the next
        bag.sonar("/sonar0", 0.35, 2.5)
        bag.sonar("/sonar1", 0.4, 3.0)
        bag.sonar("/sonar0", 0.5, 3.5)  # an incomplete set
    log = read_rosbag(path)
    np.testing.assert_allclose(log.times_s, [0.2, 0.4])
    np.testing.assert_array_equal(log.ranges_m, [[1.0, 4.0], [2.5, 3.0]])
    np.testing.assert_array_equal(log.no_echo, [[0, 1], [0, 0]])
    np.testing.assert_allclose(log.odom_poses, [[0.2, 0, 0], [0.4, 0, 0]])
    assert log.meta["superseded_readings"] == 1 and log.meta["incomplete_readings"] == 1
    assert log.meta["format"] == "rosbag1" and log.meta["topics"] == ["/sonar0", "/sonar1"]
    np.testing.assert_allclose(log.rig.poses(), [[0.1, 0.05, 0.3], [0.1, -0.05, -0.3]], atol=1e-12)
    assert (log.rig.kind, log.rig.beam_width_rad, log.rig.max_range_m) == ("sonar", 0.5, 4.0)


def test_bag_without_sensor_transforms_needs_transducers(tmp_path: Path) -> None:
    path = tmp_path / "run.bag"
    with BagWriter(path, ros1=True) as bag:
        bag.odom(0.0, x=0.0, yaw=0.0)
        bag.odom(1.0, x=1.0, yaw=0.0)
        bag.sonar("/sonar0", 0.5, 1.0)
    with pytest.raises(FileFormatError, match="'sonar0' in /tf_static; pass transducers="):
        read_rosbag(path)
    log = read_rosbag(path, transducers=[Transducer(0.2, 0.0, 0.0)])
    assert log.rig.transducers == (Transducer(0.2, 0.0, 0.0),) and log.steps == 1
    with pytest.raises(FileFormatError, match="no topic '/scan'"):
        read_rosbag(path, scan_topic="/scan")
    with pytest.raises(FileFormatError, match="cannot read the bag"):
        read_rosbag(tmp_path / "missing.bag")
