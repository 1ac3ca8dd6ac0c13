"""Hostile log files and settings (issue 16, logs): each class of defect the probe found ends
in a skipped-and-counted line or one clear error, through the API and the CLI (exit 1, one
line on stderr, no traceback); the decompression bomb also in a memory-capped subprocess.
"""

from __future__ import annotations

import gzip
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from mapbench.builders.build import build_map, grid_for
from mapbench.cli import main
from mapbench.errors import FileFormatError, InvalidInputError
from mapbench.logs import PIONEER_3DX, SensorLog, SensorRig, Transducer, read_carmen, write_carmen
from mapbench.logs.core import MAX_LOG_BYTES, count_token, read_bytes, shown

GOOD = "FLASER 3 1.5 2.5 3 0 0 0 0 0 0 1.0 h 1.0\nFLASER 3 1 2 3 1 0 0 1 0 0 2.0 h 2.0\n"


def write(tmp_path: Path, text: str, name: str = "t.log") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def one_error_line(capsys: pytest.CaptureFixture[str], argv: list[str], match: str) -> str:
    """Run the CLI: exit 1 and exactly one stderr line, ``mapbench: error: ...match...``."""
    capsys.readouterr()
    assert main(argv) == 1
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mapbench: error: "), err
    assert match in lines[0], lines[0]
    return lines[0]


# --------------------------------------------------------------------------------------------
# Counts and numbers


SONAR_GOOD = "SONAR 0.5 1 2.0 0 0 0 0 0 0 0 0 0 1.0 h 1.0\n"
ROBOTLASER_GOOD = "ROBOTLASER1 0 -1 3 1 10 0 0 1 2.0 0 0 0 0 0 0 0 0 0 0 1.0 h 1.0\n"


@pytest.mark.parametrize(
    ("good", "line"),
    [
        (GOOD, "FLASER \u00b2 1 2 3 0 0 0 0 0 0 1.5 h 1.5"),  # superscript two: isdigit() holds
        (GOOD, "FLASER \u0663 1 2 3 0 0 0 0 0 0 1.5 h 1.5"),  # Arabic-Indic three: int() reads it
        (GOOD, "FLASER 0000000003 1 2 3 0 0 0 0 0 0 1.5 h 1.5"),  # ten digits: not a count
        (GOOD, "FLASER 3 1 \u0662 3 0 0 0 0 0 0 1.5 h 1.5"),  # a number in another script
        (GOOD, "FLASER 3 1 2_0 3 0 0 0 0 0 0 1.5 h 1.5"),  # a digit separator float() takes
        (SONAR_GOOD, "SONAR 0.5 \u00b2 2.0 0 0 0 0 0 0 0 0 0 1.5 h 1.5"),
        (ROBOTLASER_GOOD, "ROBOTLASER1 0 -1 3 1 10 0 0 \u00b2 2.0 0 0 0 0 0 0 0 0 0 0 1.5 h 1.5"),
    ],
)
def test_a_count_or_number_not_in_ascii_digits_is_a_malformed_line(
    tmp_path: Path, good: str, line: str, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write(tmp_path, good + line + "\n")
    log = read_carmen(path)
    kind = line.split()[0]
    assert log.steps == good.count("\n") and log.meta["malformed_lines"] == 1
    assert log.meta["malformed"][0].startswith(f"{path}:{good.count(chr(10)) + 1}: {kind}")
    with pytest.raises(FileFormatError, match=f"line {good.count(chr(10)) + 1}: {kind}"):
        read_carmen(path, strict=True)
    assert main(["log", "info", str(path)]) == 0
    assert "1 malformed lines skipped" in capsys.readouterr().out


def test_a_truth_line_with_a_unicode_count_is_skipped(tmp_path: Path) -> None:
    log = SensorLog(
        rig=PIONEER_3DX,
        times_s=[0.0, 0.1],
        odom_poses=np.zeros((2, 3)),
        ranges_m=np.ones((2, 16)),
        kinds=np.ones((2, 16), np.uint8),
    )
    write_carmen(log, tmp_path / "s.log")
    text = (
        (tmp_path / "s.log").read_text().replace("MAPBENCH_TRUTH 16 ", "MAPBENCH_TRUTH \u00b2 ", 1)
    )
    back = read_carmen(write(tmp_path, text, "u.log"))
    assert back.steps == 2 and back.meta["malformed_lines"] == 1
    assert "MAPBENCH_TRUTH: expected 16 readings" in back.meta["malformed"][0]
    assert back.kinds[0].tolist() == [0] * 16 and back.kinds[1].tolist() == [1] * 16


def test_count_token_takes_one_to_nine_ascii_digits() -> None:
    assert [count_token(t) for t in ("0", "7", "999999999")] == [0, 7, 999999999]
    odd = ("\u00b2", "\u0661", "1" * 10, "+3", "3.0", "", "1" * 5000)
    assert [count_token(t) for t in odd] == [None] * 7


def test_shown_values_are_short() -> None:
    assert len(shown("x" * 10**6)) < 60 and len(shown(10**5000)) < 60
    assert shown([[1]] * 10**5) == "a list" and shown(1.5) == "1.5"


# --------------------------------------------------------------------------------------------
# The writer's meta comment


def test_meta_comment_never_overrides_the_counted_figures(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # 2 steps, 1 s apart; the comment claims 123456789 steps and a string duration.
    meta = '# MAPBENCH_META {"steps": 123456789, "duration_s": "long", "seed": 3, "format": "x"}'
    path = write(tmp_path, meta + "\n" + GOOD)
    log = read_carmen(path)
    s = log.summary()
    assert s["steps"] == 2 and s["duration_s"] == 1.0 and s["seed"] == 3
    assert log.meta["format"] == "carmen"
    assert main(["log", "info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "steps          2\n" in out and "duration       1.0 s" in out
    assert main(["log", "info", str(path), "--json"]) == 0
    assert '"steps": 2,' in capsys.readouterr().out


@pytest.mark.parametrize(
    ("comment", "reason"),
    [
        ("[" * 30_000 + "]" * 30_000, "nested deeper than 8"),
        ('{"a": ' * 50 + "1" + "}" * 50, "nested deeper than 8"),
        ('{"x": "' + "y" * 70_000 + '"}', "longer than 65536"),
        ('{"n": ' + "9" * 5000 + "}", "must be a JSON object"),  # int()'s digit limit
        ('"just a string"', "must be a JSON object"),
    ],
)
def test_hostile_meta_comments_are_malformed_lines(
    tmp_path: Path, comment: str, reason: str, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write(tmp_path, "# MAPBENCH_META " + comment + "\n" + GOOD)
    log = read_carmen(path)
    assert log.steps == 2 and log.meta["malformed_lines"] == 1
    assert reason in log.meta["malformed"][0] and len(log.meta["malformed"][0]) < 200
    assert main(["log", "info", str(path)]) == 0
    assert "1 malformed lines skipped" in capsys.readouterr().out


# --------------------------------------------------------------------------------------------
# Sizes and special files


def _bomb(path: Path, members: int, line: bytes = b"ODOM 0 0 0 0 0 0 1 h 1\n") -> int:
    """A gzip file of ``members`` identical members of 1 MiB of ``line`` each: a few KB on
    disk per MiB decompressed. Returns the decompressed size."""
    block = line * (2**20 // len(line))
    member = gzip.compress(block, mtime=0)
    path.write_bytes(member * members)
    return len(block) * members


def test_a_gzip_log_is_refused_once_it_decompresses_past_the_limit(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "bomb.log.gz"
    size = _bomb(path, 3)
    assert path.stat().st_size < 20_000 and size > 3 * 10**6
    with pytest.raises(FileFormatError, match="decompresses to more than 2097152 bytes"):
        read_carmen(path, max_bytes=2 * 2**20)
    assert len(read_bytes(path, max_bytes=4 * 2**20)) == size
    with pytest.raises(FileFormatError, match="more than 1000 lines"):
        read_bytes(path, max_lines=1000)
    with pytest.raises(InvalidInputError, match="max_bytes must be an integer >= 1"):
        read_carmen(path, max_bytes=0)
    one_error_line(
        capsys, ["log", "info", str(path), "--max-bytes", "1000000"], "decompresses to more"
    )


def test_a_plain_log_above_the_limit_is_refused_by_its_size(tmp_path: Path) -> None:
    path = write(tmp_path, GOOD * 100)
    with pytest.raises(FileFormatError, match=r"is \d+ bytes, above the limit of 1000 bytes"):
        read_carmen(path, max_bytes=1000)


@pytest.mark.skipif(sys.platform != "linux", reason="RLIMIT_AS as Linux counts it")
@pytest.mark.parametrize(
    ("line", "message"),
    [
        (b"# " + b"x" * 1021 + b"\n", "decompresses to more than"),  # bytes run out first
        (b"ODOM 0 0 0 0 0 0 1 h 1\n", "has more than 2000000 lines"),  # lines run out first
    ],
)
def test_a_gigabyte_gzip_bomb_fails_cleanly_in_a_memory_capped_process(
    tmp_path: Path, line: bytes, message: str
) -> None:
    # 1 GiB decompressed from about 1 MB; the process may use 900 MiB of address space in all
    # (Python, numpy and the 256 MiB limit), well below what the bomb would take.
    path = tmp_path / "bomb.log.gz"
    assert _bomb(path, 1024, line) > 3 * MAX_LOG_BYTES and path.stat().st_size < 5 * 2**20
    script = textwrap.dedent(
        f"""
        import resource, sys
        resource.setrlimit(resource.RLIMIT_AS, (900 * 2**20, 900 * 2**20))
        from mapbench.cli import main
        sys.exit(main(["log", "info", {str(path)!r}]))
        """
    )
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, env=env, timeout=300
    )
    assert done.returncode == 1, done.stderr
    assert done.stderr.count("\n") == 1 and message in done.stderr


@pytest.mark.parametrize("kind", ["device", "symlink", "fifo", "folder"])
def test_special_files_are_refused_before_reading(
    tmp_path: Path, kind: str, capsys: pytest.CaptureFixture[str]
) -> None:
    if kind == "device":
        path = Path("/dev/zero")
    elif kind == "symlink":
        path = tmp_path / "zero.log.gz"
        path.symlink_to("/dev/zero")
    elif kind == "fifo":
        path = tmp_path / "pipe.log"
        os.mkfifo(path)  # nobody writes: reading it would wait for ever
    else:
        path = tmp_path / "dir.log"
        path.mkdir()
    expected = {
        "device": "a character device",
        "symlink": "a character device",
        "fifo": "a FIFO",
        "folder": "a folder",
    }[kind]
    with pytest.raises(FileFormatError, match=f"is {expected}, not a regular file"):
        read_carmen(path)
    if kind != "folder":  # a folder is a ROS 2 bag to `log info`
        one_error_line(capsys, ["log", "info", str(path)], "not a regular file")


# --------------------------------------------------------------------------------------------
# Numbers out of range


def test_a_far_pose_is_a_malformed_line_and_the_rest_builds(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write(tmp_path, GOOD + "FLASER 3 1 2 3 1e308 0 0 1e308 0 0 3.0 h 3.0\n")
    log = read_carmen(path)
    assert log.steps == 2 and "pose is not finite or outside +-1e+09" in log.meta["malformed"][0]
    out = tmp_path / "m.npz"
    assert main(["build", "log-odds", str(path), "-o", str(out), "--pose", "odometry"]) == 0


def test_a_sensor_log_refuses_poses_beyond_the_limit() -> None:
    with pytest.raises(InvalidInputError, match="odom_poses must be finite and within"):
        SensorLog(
            rig=PIONEER_3DX, times_s=[0.0], odom_poses=[[1e308, 0, 0]], ranges_m=np.ones((1, 16))
        )
    with pytest.raises(InvalidInputError, match="true_poses must be NaN rows"):
        SensorLog(
            rig=PIONEER_3DX,
            times_s=[0.0],
            odom_poses=[[0, 0, 0]],
            ranges_m=np.ones((1, 16)),
            true_poses=[[0, 1e300, 0]],
        )
    with pytest.raises(InvalidInputError, match="times_s must be finite and within"):
        SensorLog(
            rig=PIONEER_3DX, times_s=[1e300], odom_poses=[[0, 0, 0]], ranges_m=np.ones((1, 16))
        )


@pytest.mark.parametrize("resolution", [5e-324, 1e-300, 1e-12])
def test_a_tiny_resolution_is_one_error_not_an_overflow(
    tmp_path: Path, resolution: float, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write(tmp_path, GOOD)
    log = read_carmen(path)
    with pytest.raises(InvalidInputError, match="would exceed"):
        grid_for(log, log.odom_poses, resolution)
    with pytest.raises(InvalidInputError, match="would exceed"):
        build_map(log, "log-odds", pose="odometry", resolution_m=resolution)
    argv = ["build", "log-odds", str(path), "-o", str(tmp_path / "m.npz"), "--pose", "odometry"]
    one_error_line(capsys, [*argv, "--resolution", repr(resolution)], "would exceed")


def test_a_range_above_float32_skips_its_line_only(tmp_path: Path) -> None:
    path = write(tmp_path, GOOD + "FLASER 3 1 3.5e38 3 0 0 0 0 0 0 3.0 h 3.0\n")
    log = read_carmen(path)
    assert log.steps == 2 and log.meta["malformed_lines"] == 1
    assert "a range is not finite or outside [0, 1e+06] m" in log.meta["malformed"][0]


@pytest.mark.parametrize(
    ("value", "reason"),
    [
        ("nan,0,0", "bad mapbench rig header"),
        ("0,0,1e9", "bad mapbench rig header"),
        ("0,0,\u0663", "bad mapbench rig header"),
    ],
)
def test_transducer_poses_in_the_header_are_checked(
    tmp_path: Path, value: str, reason: str, capsys: pytest.CaptureFixture[str]
) -> None:
    log = SensorLog(
        rig=SensorRig("one", "sonar", (Transducer(0.0, 0.0, 0.0),), 0.5, 0.1, 5.0),
        times_s=[0.0],
        odom_poses=[[0, 0, 0]],
        ranges_m=[[1.0]],
    )
    write_carmen(log, tmp_path / "s.log")
    text = (tmp_path / "s.log").read_text()
    text = text.replace(
        "PARAM mapbench_transducers 0.0,0.0,0.0", f"PARAM mapbench_transducers {value}"
    )
    path = write(tmp_path, text, "bad.log")
    with pytest.raises(FileFormatError, match=reason):
        read_carmen(path)
    one_error_line(capsys, ["log", "info", str(path)], reason)


def test_a_rig_refuses_non_finite_or_far_mountings() -> None:
    for bad in (Transducer(float("nan"), 0, 0), Transducer(0, 0, 1e9), Transducer(0, 2e3, 0)):
        with pytest.raises(InvalidInputError, match="transducer poses must be finite"):
            SensorRig("r", "laser", (bad,), 0.0, 0.0, 5.0)
    with pytest.raises(InvalidInputError, match="beam_width_rad 7 is above 2 pi"):
        SensorRig("r", "sonar", (Transducer(0, 0, 0),), 7.0, 0.0, 5.0)


def test_simulate_with_a_non_finite_duration_is_one_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    for duration in ("nan", "inf", "-1"):
        argv = ["simulate", "corridor", "--duration", duration, "-o", str(tmp_path / "r.log")]
        one_error_line(capsys, argv, "duration_s must be finite and > 0")


def test_findings_quote_the_file_without_formatting_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # The first malformed line's reason quotes its token, braces and all.
    path = write(tmp_path, GOOD + "FLASER 3 1 {n}{ 3 0 0 0 0 0 0 1.5 h 1.5\n")
    capsys.readouterr()
    assert main(["log", "info", str(path)]) == 0
    assert "'{n}{' is not a number" in capsys.readouterr().out


def test_a_true_range_beyond_float32_skips_its_truth_line(tmp_path: Path) -> None:
    # Found by the log fuzz test: 3.5e38 became inf in float32 with an overflow warning.
    log = SensorLog(
        rig=PIONEER_3DX,
        times_s=[0.0, 0.1],
        odom_poses=np.zeros((2, 3)),
        ranges_m=np.ones((2, 16)),
        true_ranges_m=np.full((2, 16), 2.0),
    )
    write_carmen(log, tmp_path / "s.log")
    text = (tmp_path / "s.log").read_text()
    first_truth = next(line for line in text.splitlines() if line.startswith("MAPBENCH_TRUTH"))
    tokens = first_truth.split(" ")
    tokens[2 + 2 * 16] = "3.5e38"  # the first true range
    back = read_carmen(write(tmp_path, text.replace(first_truth, " ".join(tokens)), "t.log"))
    assert (
        back.meta["malformed_lines"] == 1 and "a true range is not nan" in back.meta["malformed"][0]
    )
    assert np.isnan(back.true_ranges_m[0]).all() and (back.true_ranges_m[1] == 2.0).all()
