"""The public logs through the CLI as a new user runs them (issue 17, part 1): the Radish Intel
and ACES logs (and the Udacity sonar log at the end):
``mapbench log info`` reports findings and exits 0, ``--strict`` makes them fatal; ``build
--pose true`` builds from the corrected poses and ``--pose odometry`` from the raw odometry
rebuilt from the ODOM lines, and the odometry map scores clearly worse against the corrected
map than the corrected map against itself (drift).

The expected counts come from the shell commands quoted in ``tests/test_logs.py``. Each log
is built once per session at 0.1 m (log-odds, the fastest paradigm) and the tests read the
maps; skipped with the reason when the shared data is absent.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mapbench.cli import main
from mapbench.logs import read_log
from mapbench.logs.core import between, compose
from mapbench.mapfiles import read_map

pytestmark = pytest.mark.shared_data

LOGS = {"intel": "intel-corrected.log.gz", "aces": "aces-corrected.log.gz"}


@pytest.fixture(scope="session")
def radish_maps(shared_data: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict]:
    """Per log: its path and the maps built from the corrected poses and the raw odometry."""
    out = tmp_path_factory.mktemp("radish")
    maps: dict[str, dict] = {}
    for name, file in LOGS.items():
        log = shared_data / "logs" / file
        built = {"log": log}
        for pose in ("true", "odometry"):
            path = out / f"{name}-{pose}.yaml"
            argv = ["build", "log-odds", str(log), "-o", str(path), "--resolution", "0.1"]
            assert main([*argv, "--pose", pose]) == 0
            built[pose] = path
        maps[name] = built
    return maps


def score_json(capsys: pytest.CaptureFixture[str], ideal: Path, generated: Path) -> dict:
    capsys.readouterr()
    assert main(["score", str(ideal), str(generated), "--json"]) == 0
    return json.loads(capsys.readouterr().out)


@pytest.mark.parametrize(
    ("name", "steps", "findings"),
    [
        (
            "intel",
            910,
            [
                "4 FLASER timestamps go backwards (by up to 0.86 s): kept in file order, "
                "4 timestamps raised",
                "1498 ODOM timestamps go backwards: the odometry is rebuilt from them in file "
                "order",
            ],
        ),
        (
            "aces",
            440,
            ["440 ODOM timestamps go backwards: the odometry is rebuilt from them in file order"],
        ),
    ],
)
def test_log_info_reports_the_findings_and_exits_0(
    shared_data: Path,
    capsys: pytest.CaptureFixture[str],
    name: str,
    steps: int,
    findings: list[str],
) -> None:
    log = shared_data / "logs" / LOGS[name]
    capsys.readouterr()
    assert main(["log", "info", str(log)]) == 0
    out = capsys.readouterr().out
    assert "format         radish-corrected (true poses: the corrected poses" in out
    assert f"steps          {steps}\n" in out and "true poses     yes" in out
    assert f"findings       {len(findings)}\n" in out
    assert [line[4:] for line in out.splitlines() if line.startswith("  - ")] == findings
    assert main(["log", "info", str(log), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["steps"] == steps and [f["text"] for f in summary["findings"]] == findings
    # --strict: the first finding is fatal, as one line.
    assert main(["log", "info", str(log), "--strict"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("mapbench: error: ")
    first = "line 5647: timestamp 940.54 is earlier" if name == "intel" else "1 findings (--strict)"
    assert first in err[0]


def test_the_format_can_be_named(
    shared_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = shared_data / "logs" / LOGS["aces"]
    capsys.readouterr()
    assert main(["log", "info", str(log), "--format", "carmen"]) == 0
    out = capsys.readouterr().out
    assert "format         carmen\n" in out and "true poses     no" in out
    assert main(["log", "info", str(log), "--format", "radish", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["format"] == "radish-corrected"
    # As a plain CARMEN log it has no true poses: the error says what to do.
    argv = ["build", "log-odds", str(log), "-o", str(tmp_path / "m.yaml"), "--format", "carmen"]
    assert main(argv) == 1
    assert "--format radish" in capsys.readouterr().err


def test_the_maps_are_the_corrected_and_the_odometry_ones(
    radish_maps: dict[str, dict], capsys: pytest.CaptureFixture[str]
) -> None:
    for name, built in radish_maps.items():
        log = read_log(built["log"])
        true_map, odom_map = read_map(built["true"]), read_map(built["odometry"])
        # The odometry starts within 0.15 m and 0.11 rad of the corrected pose (the last ODOM
        # pose before the first scan), then drifts away from it.
        start_gap = log.odom_poses[0] - log.true_poses[0]
        assert np.hypot(*start_gap[:2]) < 0.15 and abs(start_gap[2]) < 0.11
        odometry_seen_from_start = between(
            np.repeat(log.odom_poses[:1], log.steps, 0), log.odom_poses
        )
        placed = compose(np.repeat(log.true_poses[:1], log.steps, 0), odometry_seen_from_start)
        drift_m = np.hypot(*(placed[:, :2] - log.true_poses[:, :2]).T)
        assert drift_m.max() > 10.0, name  # 61.8 m (Intel), 18.1 m (ACES)
        # Drifted walls smear over a larger area than the corrected ones.
        assert odom_map.spec.cells > 1.2 * true_map.spec.cells, name
        assert true_map.occupied.any() and true_map.free.any()


@pytest.mark.parametrize("name", ["intel", "aces"])
def test_the_odometry_map_drifts_the_corrected_one_does_not(
    radish_maps: dict[str, dict], capsys: pytest.CaptureFixture[str], name: str
) -> None:
    built = radish_maps[name]
    itself = score_json(capsys, built["true"], built["true"])
    drifted = score_json(capsys, built["true"], built["odometry"])
    pa_self, pa_odom = itself["path_analysis"], drifted["path_analysis"]
    # Against itself (as an ideal map, thresholded at 0.5): no failed pair, no colliding edge.
    assert pa_self["false_negative_rate"] == 0.0 and pa_self["false_positive_rate"] == 0.0
    assert itself["cross_correlation"] > 0.7 and itself["map_score_normalised"] > 0.9
    # The odometry map: walls in the wrong places (measured 0.06 and 0.13), most pairs fail
    # and most of its Voronoi edges collide (0.64 / 0.80 Intel, 0.83 / 0.81 ACES).
    assert drifted["cross_correlation"] < 0.3
    assert drifted["map_score_normalised"] < itself["map_score_normalised"] - 0.05
    assert pa_odom["false_negative_rate"] > 0.5 and pa_odom["false_positive_rate"] > 0.5


def test_udacity_log_info_and_build(
    shared_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # The measurement file is recognised by its rows of numbers; the poses file is found by
    # its name. 23 readings lie beyond the 5000 mm limit (the awk count of test_logs.py).
    log = shared_data / "logs" / "udacity-sonar-measurement.txt"
    capsys.readouterr()
    assert main(["log", "info", str(log)]) == 0
    out = capsys.readouterr().out
    assert "format         udacity-sonar" in out and "steps          413\n" in out
    assert "  - 23 readings beyond the sensor limit taken as no echo" in out
    argv = ["build", "log-odds", str(log), "-o", str(tmp_path / "u.npz"), "--resolution", "0.1"]
    assert main(argv) == 0
    lone = tmp_path / "rows.txt"
    lone.write_text(log.read_text())
    assert main(["log", "info", str(lone)]) == 1
    assert "needs its poses file" in capsys.readouterr().err
    assert main(["log", "info", str(lone), "--udacity-poses", str(log.with_name("x"))]) == 1
