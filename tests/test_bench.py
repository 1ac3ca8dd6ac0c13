"""Benchmark suites end to end: a tiny suite inline and in a process pool, crash safety under
SIGKILL and resume, suite validation, failing runs, the results table and loader."""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from mapbench import read_map
from mapbench.bench import DEFAULT_SUITE, Store, default_suite, expand, load, loads, run_suite
from mapbench.bench.cli_run import _Bar, cmd_results, cmd_suite_show, table
from mapbench.errors import FileFormatError, MapbenchError

TINY = """\
name = "tiny"
seeds = 2
localisation = ["true", "odometry"]

[worlds]
names = ["corridor", "star"]
resolution_m = 0.1

[paradigms]
names = ["konolige", "moravec-elfes+lfp"]

[sim]
duration_s = 15.0
"""
TINY_RUNS = 2 * 2 * 2 * 2

# Columns that legitimately differ between two executions of the same run.
VOLATILE = ("timings_json", "finished_at", "host")


class Boom:
    """A map builder that follows the protocol and fails on its first reading."""

    def __init__(self, grid, rig, **params):  # type: ignore[no-untyped-def]
        self.shape = (grid.rows, grid.cols)

    def integrate(self, pose, ranges_m):  # type: ignore[no-untyped-def]
        raise RuntimeError("boom: this builder always fails")

    def occupancy(self):  # type: ignore[no-untyped-def]
        return np.full(self.shape, 0.5)


def stable(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in VOLATILE} for r in rows]


def test_tiny_suite_inline(inline_run: Path, tiny_file: Path) -> None:
    out = inline_run.parent
    with Store(out) as store:
        rows = store.rows()
        assert len(store.done_ids()) == TINY_RUNS
    assert [r["run_id"] for r in rows] == sorted(r.run_id for r in expand(load(tiny_file)))
    for r in rows:
        assert r["status"] == "ok", r["error"]
        m = json.loads(r["metrics_json"])
        assert 0.0 <= m["path_analysis"]["false_negative_rate"] <= 1.0
        assert "failed_pair_cells" not in m["path_analysis"]
        assert set(json.loads(r["timings_json"])) == {"simulate", "build", "prepare", "score"}
        assert r["version"] and r["git_rev"] and r["finished_at"]
        assert read_map(out / "runs" / r["run_id"] / "map.npz").spec.resolution_m == 0.1
    # One simulated log per (world, seed), shared by the paradigms and localisations.
    assert len(list((out / "logs").glob("*.log.gz"))) == 4
    names = sorted(p.name for p in (out / "worlds").iterdir())
    assert [n for n in names if "-analysis-" not in n] == ["corridor-0.1.npz", "star-0.1.npz"]
    # One cached analysis of each ideal map (bench/prepared.py), and the lock it was made under.
    analyses = [n for n in names if "-analysis-" in n and n.endswith(".npz")]
    assert [n.split("-analysis-")[0] for n in analyses] == ["corridor-0.1", "star-0.1"]
    assert len(names) == 2 + 2 * len(analyses)
    conn = sqlite3.connect(inline_run)
    try:
        assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    finally:
        conn.close()


def test_pool_gives_identical_rows(inline_run: Path, tiny_file: Path, tmp_path: Path) -> None:
    db = run_suite(load(tiny_file), jobs=2, output=tmp_path)
    with Store(tmp_path) as a, Store(inline_run.parent) as b:
        assert stable(a.rows()) == stable(b.rows())
    assert db == tmp_path / "results.sqlite"


def test_dask_local_cluster_gives_identical_rows(
    inline_run: Path, tiny_file: Path, tmp_path: Path
) -> None:
    pytest.importorskip("distributed")
    run_suite(load(tiny_file), dask_local=2, output=tmp_path)
    with Store(tmp_path) as a, Store(inline_run.parent) as b:
        assert stable(a.rows()) == stable(b.rows())


def test_rerun_skips_finished_runs(inline_run: Path, tiny_file: Path) -> None:
    calls: list[tuple[int, int, int]] = []
    run_suite(
        load(tiny_file), jobs=1, output=inline_run.parent, progress=lambda *a: calls.append(a)
    )
    assert calls == [(0, 0, 0)]


DRIVER = """\
import sys
from mapbench.bench import load, run_suite

if __name__ == "__main__":
    run_suite(load(sys.argv[1]), jobs=1, output=sys.argv[2])
"""


def _count(db: Path, where: str = "") -> int:
    """The rows of a results file that may not exist yet (``where``: an SQL condition)."""
    if not db.exists():
        return 0
    conn = sqlite3.connect(db, timeout=5.0)
    try:
        return conn.execute(f"SELECT count(*) FROM runs {where}").fetchone()[0]
    except sqlite3.OperationalError:  # the table is not created yet
        return 0
    finally:
        conn.close()


def test_sigkill_then_resume(inline_run: Path, tiny_file: Path, tmp_path: Path) -> None:
    driver = tmp_path / "driver.py"
    driver.write_text(DRIVER)
    out = tmp_path / "out"
    db = out / "results.sqlite"
    proc = subprocess.Popen([sys.executable, str(driver), str(tiny_file), str(out)])
    try:
        deadline = time.monotonic() + 60.0
        while _count(db) < 2 and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    interrupted = _count(db)
    assert 2 <= interrupted < TINY_RUNS

    calls: list[tuple[int, int, int]] = []
    run_suite(load(tiny_file), jobs=1, output=out, progress=lambda *a: calls.append(a))
    assert calls[-1][2] == TINY_RUNS - interrupted
    with Store(out) as resumed, Store(inline_run.parent) as reference:
        rows = resumed.rows()
        assert len({r["run_id"] for r in rows}) == len(rows) == TINY_RUNS
        assert stable(rows) == stable(reference.rows())


def test_failing_run_is_recorded_and_the_rest_finish(tmp_path: Path) -> None:
    suite = loads(
        f"""
        seeds = [3]
        localisation = ["true"]
        [worlds]
        names = ["corridor"]
        resolution_m = 0.1
        [paradigms]
        names = ["{__name__}:Boom", "konolige"]
        [sim]
        duration_s = 5.0
        """
    )
    run_suite(suite, jobs=1, output=tmp_path)
    with Store(tmp_path) as store:
        rows = {r["paradigm"]: r for r in store.rows()}
        assert len(store.done_ids()) == 1  # the failed run is retried on resume
    bad = rows[f"{__name__}:Boom"]
    assert bad["status"] == "failed" and bad["metrics_json"] is None
    assert bad["error"] == "RuntimeError: boom: this builder always fails"
    assert rows["konolige"]["status"] == "ok"
    assert "konolige" in table(list(rows.values()))


class Killer:
    """A map builder whose process is killed (SIGKILL) on its first reading: a crash no
    Python code can catch."""

    def __init__(self, grid, rig, **params):  # type: ignore[no-untyped-def]
        self.shape = (grid.rows, grid.cols)

    def integrate(self, pose, ranges_m):  # type: ignore[no-untyped-def]
        os.kill(os.getpid(), signal.SIGKILL)

    def occupancy(self):  # type: ignore[no-untyped-def]
        return np.full(self.shape, 0.5)


def test_a_run_that_kills_its_worker_is_recorded_and_the_rest_finish(tmp_path: Path) -> None:
    # The Killer's child process dies; every other run still finishes (in the other child
    # or a new one) and the Killer's run is recorded as failed, with the same rows for the
    # others as a run with jobs=1.
    text = f"""
        seeds = [0, 1]
        localisation = ["true"]
        [worlds]
        names = ["corridor"]
        resolution_m = 0.1
        [paradigms]
        names = ["moravec-elfes", "{__name__}:Killer", "konolige"]
        [sim]
        duration_s = 5.0
        """
    run_suite(loads(text), jobs=2, output=tmp_path / "pool")
    with Store(tmp_path / "pool") as store:
        rows = store.rows()
    assert len(rows) == 6 and len({r["run_id"] for r in rows}) == 6
    killed = [r for r in rows if r["paradigm"].endswith(":Killer")]
    assert [r["status"] for r in killed] == ["failed", "failed"]
    assert all("the run's process was killed by SIGKILL" in r["error"] for r in killed)
    others = [r for r in rows if not r["paradigm"].endswith(":Killer")]
    assert all(r["status"] == "ok" for r in others)
    inline = loads(text.replace(f'"{__name__}:Killer", ', ""))
    run_suite(inline, jobs=1, output=tmp_path / "inline")
    with Store(tmp_path / "inline") as store:
        assert sorted(stable(store.rows()), key=lambda r: r["run_id"]) == sorted(
            stable(others), key=lambda r: r["run_id"]
        )


class ParentKiller:
    """A map builder that kills its process's parent (SIGKILL) on its first reading: on Dask
    the worker that runs the run's child process."""

    def __init__(self, grid, rig, **params):  # type: ignore[no-untyped-def]
        self.shape = (grid.rows, grid.cols)

    def integrate(self, pose, ranges_m):  # type: ignore[no-untyped-def]
        os.kill(os.getppid(), signal.SIGKILL)
        time.sleep(60)  # the kernel or the watchdog ends this child meanwhile

    def occupancy(self):  # type: ignore[no-untyped-def]
        return np.full(self.shape, 0.5)


def test_a_run_that_kills_its_process_on_dask_is_recorded(tmp_path: Path) -> None:
    # Each run executes in a child of its Dask worker: the Killer kills that child only, its
    # run is recorded as failed, and the worker carries on with the next run.
    pytest.importorskip("distributed")
    text = f"""
        seeds = [0]
        localisation = ["true"]
        [worlds]
        names = ["corridor"]
        resolution_m = 0.1
        [paradigms]
        names = ["{__name__}:Killer", "konolige"]
        [sim]
        duration_s = 5.0
        """
    run_suite(loads(text), dask_local=1, output=tmp_path)
    with Store(tmp_path) as store:
        rows = {r["paradigm"]: r for r in store.rows()}
    killed = rows[f"{__name__}:Killer"]
    assert killed["status"] == "failed"
    assert "the run's process was killed by SIGKILL" in killed["error"]
    assert rows["konolige"]["status"] == "ok"


def test_a_run_that_kills_its_dask_worker_is_recorded(tmp_path: Path) -> None:
    # On Dask the scheduler gives up on a task whose workers keep dying (KilledWorker; here
    # after the first death): the run is recorded as failed and run_suite returns. (Which
    # other tasks a dying worker takes with it is Dask's choice, so only the one run here.)
    dask = pytest.importorskip("dask")
    pytest.importorskip("distributed")
    text = f"""
        seeds = [0]
        localisation = ["true"]
        [worlds]
        names = ["corridor"]
        resolution_m = 0.1
        [paradigms]
        names = ["{__name__}:ParentKiller"]
        [sim]
        duration_s = 5.0
        """
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        db = run_suite(loads(text), dask_local=1, output=tmp_path)
    assert db == tmp_path / "results.sqlite"
    with Store(tmp_path) as store:
        (killed,) = store.rows()
    assert killed["status"] == "failed" and "KilledWorker" in killed["error"]


def _suite_text(**changes: str) -> str:
    """The tiny suite with lines replaced: ``{"seeds = 2": "seeds = 0"}`` style."""
    text = TINY
    for old, new in changes.items():
        assert old in text
        text = text.replace(old, new)
    return text


@pytest.mark.parametrize(
    ("old", "new", "field", "expected"),
    [
        ('"corridor", "star"', '"atlantis"', "worlds.names", "unknown world 'atlantis'"),
        ('"corridor", "star"', '"nowhere.yaml"', "worlds.names", "not found"),
        ('"konolige", ', '"elfes", ', "paradigms.names", "unknown paradigm 'elfes'"),
        ('"konolige", ', '"no.such.module:Cls", ', "paradigms.names", "no.such.module"),
        ("seeds = 2", "seeds = 0", "seeds", "a count in 1..10000"),
        ("seeds = 2", "seeds = [1, -1]", "seeds", "integers in 0..2**63-1"),
        ("seeds = 2", 'seeds = "3"', "seeds", "a count in 1..10000"),
        ("seeds = 2", "seeds = [1, 1]", "seeds", "distinct"),
        ('"true", "odometry"', '"gps"', "localisation", "expected 'true' or 'odometry'"),
        ("resolution_m = 0.1", "resolution_m = -0.1", "worlds.resolution_m", "in (0, 10]"),
        ("resolution_m = 0.1", "resolution_m = true", "worlds.resolution_m", "in (0, 10]"),
        ("duration_s = 15.0", 'duration_s = "long"', "sim.duration_s", "in (0, 86400]"),
        ("duration_s = 15.0", "odometry_noise = [1, 2]", "sim.odometry_noise", "four numbers"),
        ('name = "tiny"', "seed = 3", "seed", "unknown key; expected one of"),
        ("duration_s = 15.0", "speed = 1.0", "sim.speed", "unknown key; expected one of"),
        ("[sim]", "[metrics]\nradius = 1\n[sim]", "metrics.radius", "unknown key"),
        ('names = ["corridor", "star"]', "", "worlds.names", "missing"),
        # [paradigms.params]: checked by making the preset, as at run time.
        (
            "[sim]",
            "[paradigms.params.konolige]\nno_such_param = 3\n[sim]",
            "paradigms.params.konolige",
            "unknown parameter",
        ),
        (
            "[sim]",
            "[paradigms.params.konolige]\nhazard = -1.0\n[sim]",
            "paradigms.params.konolige",
            "hazard must be > 0",
        ),
        (
            "[sim]",
            '[paradigms.params."moravec-elfes+lfp"]\nwindow_s = 0\n[sim]',
            "paradigms.params.moravec-elfes+lfp",
            "window_s must be a number > 0",
        ),
        (
            "[sim]",
            "[paradigms.params.log-odds]\nx = 1\n[sim]",
            "paradigms.params.log-odds",
            "not a paradigm",
        ),
        (
            "[sim]",
            "[paradigms.params]\nkonolige = 3\n[sim]",
            "paradigms.params.konolige",
            "expected a table",
        ),
        ('name = "tiny"', 'name = ""', "name", "a non-empty string"),
        ('name = "tiny"', 'name = "tiny"\noutput = 3', "output", "expected a folder name"),
        # [sim]: the simulator's speeds and rate, waypoints.
        ("duration_s = 15.0", "speed_mps = 0", "sim.speed_mps", "in [0.01, 10]"),
        ("duration_s = 15.0", "turn_rate_radps = -1", "sim.turn_rate_radps", "[0.01, 10]"),
        ("duration_s = 15.0", 'rate_hz = "fast"', "sim.rate_hz", "a number in (0, 100]"),
        ("duration_s = 15.0", "waypoints = [[1, 0.8]]", "sim.waypoints", "at least 2 points"),
        ("duration_s = 15.0", 'waypoints = "here"', "sim.waypoints", "at least 2 points"),
        ("duration_s = 15.0", "waypoints = [[1, 0.8], [2]]", "sim.waypoints", "point 1: exp"),
        ("duration_s = 15.0", "waypoints = [[1, 0.8], [2, nan]]", "sim.waypoints", "finite"),
        (
            "duration_s = 15.0",
            "waypoints = [[100, 100], [1, 0.8]]",
            "sim.waypoints",
            "point 0 (100, 100): expected a free position in world 'corridor'",
        ),
        (
            "duration_s = 15.0",
            "waypoints = [[1, 0.8], [0, 0]]\n[robot]\nradius_m = 3.0",
            "robot.radius_m",
            "world 'corridor': the start pose is inside a wall",
        ),
        # [robot]: the body and the sonar rig.
        ('name = "tiny"', 'name = "tiny"\nrobot = 3', "robot", "expected a table [robot]"),
        ("[sim]", "[robot]\nsonars = 8\n[sim]", "robot.sonars", "unknown key; expected one of"),
        ("[sim]", "[robot]\nradius_m = 0\n[sim]", "robot.radius_m", "a number in (0, 10]"),
        ("[sim]", "[robot]\nbeam_width_deg = 0\n[sim]", "robot.beam_width_deg", "in (0, 180]"),
        ("[sim]", "[robot]\nbeam_width_deg = 200\n[sim]", "robot.beam_width_deg", "(0, 180]"),
        ("[sim]", "[robot]\nmin_range_m = -0.1\n[sim]", "robot.min_range_m", "in [0, 1000]"),
        (
            "[sim]",
            "[robot]\nmax_range_m = 0.05\n[sim]",
            "robot.max_range_m",
            "expected min_range_m below max_range_m, got min_range_m 0.1 and max_range_m 0.05",
        ),
        ("[sim]", "[robot]\nmin_range_m = 6\n[sim]", "robot.min_range_m", "below max_range_m"),
        ("[sim]", "[robot]\ntransducers = []\n[sim]", "robot.transducers", "at least 1 point "),
        (
            "[sim]",
            "[robot]\ntransducers = [[0.1, 0, 0], [0.1, 0]]\n[sim]",
            "robot.transducers",
            "point 1: expected [x_m, y_m, yaw_deg]",
        ),
        (
            "[sim]",
            "[robot]\ntransducers = [[0.1, 0, true]]\n[sim]",
            "robot.transducers",
            "point 0: expected [x_m, y_m, yaw_deg]",
        ),
        # [sonar]: the sonar model; degrees, integers as integers.
        ("[sim]", "[sonar]\nbeam = 30\n[sim]", "sonar.beam", "unknown key; expected one of"),
        ("[sim]", "[sonar]\nray_step_deg = 0\n[sim]", "sonar.ray_step_deg", "in (0, 180]"),
        (
            "[sim]",
            "[sonar]\ncritical_angle_deg = 95\n[sim]",
            "sonar.critical_angle_deg",
            "expected a number in [0, 90], got 95",
        ),
        ("[sim]", "[sonar]\nmax_bounces = 2.0\n[sim]", "sonar.max_bounces", "integer in 0..16"),
        ("[sim]", "[sonar]\nmax_bounces = 17\n[sim]", "sonar.max_bounces", "integer in 0..16"),
        ("[sim]", "[sonar]\nmax_bounces = true\n[sim]", "sonar.max_bounces", "an integer"),
        ("[sim]", "[sonar]\nnoise_per_m = -0.01\n[sim]", "sonar.noise_per_m", "in [0, 100]"),
        ("[sim]", "[sonar]\nnoise_base_m = inf\n[sim]", "sonar.noise_base_m", "in [0, 100]"),
        (
            "[sim]",
            "[sonar]\ncrosstalk_probability = 1.5\n[sim]",
            "sonar.crosstalk_probability",
            "a number in [0, 1]",
        ),
        (
            "[sim]",
            "[sonar]\nnormal_radius_cells = 0\n[sim]",
            "sonar.normal_radius_cells",
            "an integer in 1..16, got 0",
        ),
        ("[sim]", "[metrics]\nrobot_radius_m = 0\n[sim]", "metrics.robot_radius_m", "(0, 10]"),
    ],
)
def test_suite_validation_names_the_key(
    old: str, new: str, field: str, expected: str, tmp_path: Path
) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(_suite_text(**{old: new}))
    with pytest.raises(FileFormatError) as info:
        load(path)
    assert info.value.field == field
    assert expected in info.value.reason
    assert str(path) in str(info.value)


def test_invalid_toml_names_the_file(tmp_path: Path) -> None:
    path = tmp_path / "broken.toml"
    path.write_text("seeds = [1,")
    with pytest.raises(FileFormatError, match=r"broken\.toml: not valid TOML"):
        load(path)


def test_run_ids_are_hashes_of_the_resolved_config() -> None:
    runs = expand(loads(TINY))
    for r in runs:
        canonical = json.dumps(r.config, sort_keys=True, separators=(",", ":"))
        assert r.run_id == hashlib.sha256(canonical.encode()).hexdigest()[:16]
    # The same runs written in another order and with defaults spelled out: the same ids.
    other = loads(
        TINY.replace('"corridor", "star"', '"star", "corridor"').replace(
            "seeds = 2", "seeds = [1, 0]\noutput = 'elsewhere'"
        )
    )
    assert sorted(r.run_id for r in expand(other)) == sorted(r.run_id for r in runs)
    assert len({r.run_id for r in runs}) == len(runs) == TINY_RUNS


def test_default_suite_is_the_papers_experiment() -> None:
    suite = default_suite()
    assert suite.worlds[0] == "star" and len(suite.worlds) == 6
    assert set(suite.paradigms) == {
        f"{p}{lfp}" for p in ("moravec-elfes", "matthies-elfes", "konolige") for lfp in ("", "+lfp")
    }
    assert suite.seeds == (0, 1, 2, 3, 4) and suite.localisation == ("true", "odometry")
    runs = expand(suite)
    assert len(runs) == 6 * 6 * 5 * 2 == len({r.run_id for r in runs})
    assert runs[0].world == "star"
    assert "star" in DEFAULT_SUITE
    # Whole tours (no duration), the ring read at 2 Hz.
    sim = runs[0].config["sim"]
    assert sim["duration_s"] is None and sim["rate_hz"] == 2.0


def test_suite_show_prints_every_run(tiny_file: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cmd_suite_show(argparse.Namespace(suite=tiny_file)) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == f"suite 'tiny': {TINY_RUNS} runs, output mapbench-out"
    assert len(lines) == 1 + 5 + TINY_RUNS
    assert lines[6].split()[1:] == ["corridor", "konolige", "true", "0"]


def test_suite_show_prints_the_resolved_settings(
    tiny_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """One line per table, every resolved setting as key=value: the file's duration, the
    defaults of the rest, the Pioneer's 16 sonars, the metrics taken from the robot and the
    default run timeout."""
    assert cmd_suite_show(argparse.Namespace(suite=tiny_file)) == 0
    lines = capsys.readouterr().out.splitlines()[1:6]
    suite = load(tiny_file)
    tables = {}
    for line in lines:
        name, *pairs = line.split()
        tables[name] = dict(pair.split("=", 1) for pair in pairs)
    assert list(tables) == ["[sim]", "[robot]", "[sonar]", "[metrics]", "[run]"]
    for name in ("sim", "robot", "sonar", "metrics", "run"):
        assert list(tables[f"[{name}]"]) == list(getattr(suite, name)), name
    assert tables["[sim]"]["duration_s"] == "15"
    assert tables["[sim]"]["odometry_noise"] == "[0.002,0.001,0.002,0.0005]"
    assert tables["[sim]"]["waypoints"] == "voronoi-tour"
    assert tables["[robot]"]["transducers"] == "16x[x,y,yaw]"
    assert tables["[sonar]"]["max_bounces"] == "2"
    assert tables["[metrics]"] == {
        "detect_range_m": "5",
        "min_branch_m": "0.5",
        "robot_radius_m": "0.26",
    }
    assert tables["[run]"] == {"timeout_s": "3600"}


def test_suite_show_counts_one_run_in_the_singular(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    one = tmp_path / "one.toml"
    one.write_text(
        TINY.replace("seeds = 2", "seeds = 1")
        .replace('["true", "odometry"]', '["true"]')
        .replace('"corridor", "star"', '"corridor"')
        .replace('"konolige", "moravec-elfes+lfp"', '"konolige"')
        + "waypoints = [[1, 0.8], [2, 0.8], [3, 0.8]]\n"
    )
    assert cmd_suite_show(argparse.Namespace(suite=one)) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "suite 'tiny': 1 run, output mapbench-out"
    assert "waypoints=3x[x,y]" in lines[1].split()
    assert len(lines) == 1 + 5 + 1


def test_progress_bar_stays_after_the_runs_and_vanishes_on_an_error(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """stderr not a terminal: the finished bar is one line; after an exception, nothing, so
    that the CLI's error is its only line."""
    with _Bar() as bar:
        bar(0, 0, 4)
        bar(4, 1, 4)
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and "4/4" in err and "1 failed" in err

    def stopped() -> None:
        with _Bar() as bar:
            bar(0, 0, 4)
            bar(2, 0, 4)
            raise MapbenchError("the runs stopped")

    with pytest.raises(MapbenchError, match="the runs stopped"):
        stopped()
    assert capsys.readouterr().err == ""


def test_results_table_and_csv(
    inline_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    csv_path = tmp_path / "runs.csv"
    assert cmd_results(argparse.Namespace(db=inline_run, csv=csv_path)) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].split()[:4] == ["world", "paradigm", "pose", "n"]
    assert "false_negative_rate" in out[0]
    assert len(out) == 2 + 8 + 1  # header, rule, world x paradigm x pose, the csv line
    assert " +- " in out[2]
    lines = csv_path.read_text().splitlines()
    assert len(lines) == 1 + TINY_RUNS and "false_negative_rate" in lines[0]


def test_results_of_a_missing_file(tmp_path: Path) -> None:
    with pytest.raises(MapbenchError, match="no such results file"):
        cmd_results(argparse.Namespace(db=tmp_path / "none.sqlite", csv=None))


def test_results_load_without_pandas(inline_run: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import mapbench.results

    monkeypatch.setitem(sys.modules, "pandas", None)
    with pytest.raises(MapbenchError, match="needs pandas"):
        mapbench.results.load(inline_run)


def test_results_load(inline_run: Path) -> None:
    pytest.importorskip("pandas")
    import mapbench.results

    df = mapbench.results.load(inline_run)
    assert len(df) == TINY_RUNS and list(df["run_id"]) == sorted(df["run_id"])
    assert {"false_negative_rate", "cross_correlation", "build_s", "config"} <= set(df.columns)


# Robot, sensor and sonar settings: resolved into the config, the log cache key, the simulator.

ALL_DEFAULTS = """
[sim]
duration_s = 15
odometry_noise = [0.002, 0.001, 0.002, 0.0005]
speed_mps = 0.3
turn_rate_radps = 0.6
rate_hz = 10
[robot]
radius_m = 0.26
beam_width_deg = 30
min_range_m = 0.1
max_range_m = 5
transducers = [
    [0.069, 0.136, 90], [0.114, 0.119, 50], [0.148, 0.078, 30], [0.166, 0.027, 10],
    [0.166, -0.027, -10], [0.148, -0.078, -30], [0.114, -0.119, -50], [0.069, -0.136, -90],
    [-0.157, -0.136, -90], [-0.203, -0.119, -130], [-0.237, -0.078, -150],
    [-0.255, -0.027, -170], [-0.255, 0.027, 170], [-0.237, 0.078, 150],
    [-0.203, 0.119, 130], [-0.157, 0.136, 90],
]
[sonar]
ray_step_deg = 1
critical_angle_deg = 22.5
max_bounces = 2
noise_base_m = 0.01
noise_per_m = 0.015
crosstalk_probability = 0
normal_radius_cells = 3
[metrics]
robot_radius_m = 0.26
detect_range_m = 5
min_branch_m = 0.5
"""


def test_defaults_are_resolved_into_the_config() -> None:
    from mapbench.bench.suite import simulation_arguments
    from mapbench.logs.sensorlog import PIONEER_3DX
    from mapbench.sim import OdometryNoise, SonarModel

    suite = loads(TINY)
    assert suite.rig == PIONEER_3DX and suite.sonar_model == SonarModel()
    config = expand(suite)[0].config
    assert config["sim"] == {
        "duration_s": 15.0,
        "odometry_noise": [0.002, 0.001, 0.002, 0.0005],
        "speed_mps": 0.3,
        "turn_rate_radps": 0.6,
        "rate_hz": 10.0,
        "waypoints": None,
    }
    robot = dict(config["robot"])
    ring = robot.pop("transducers")
    assert robot == {
        "radius_m": 0.26,
        "beam_width_deg": 30.0,
        "min_range_m": 0.1,
        "max_range_m": 5.0,
    }
    assert (
        len(ring) == 16 and ring[0] == [0.069, 0.136, 90.0] and ring[11] == [-0.255, -0.027, -170.0]
    )
    assert config["sonar"] == {
        "ray_step_deg": 1.0,
        "critical_angle_deg": 22.5,
        "max_bounces": 2,
        "noise_base_m": 0.01,
        "noise_per_m": 0.015,
        "crosstalk_probability": 0.0,
        "normal_radius_cells": 3,
        "surface": "mirror",
    }
    assert config["metrics"] == {"detect_range_m": 5.0, "min_branch_m": 0.5, "robot_radius_m": 0.26}
    # What the runner passes to simulate(): the simulator's own defaults, exactly.
    args = simulation_arguments(config)
    assert args.pop("rig") == PIONEER_3DX and args.pop("sonar") == SonarModel()
    assert args.pop("odometry_noise") == OdometryNoise()
    assert args == {
        "world": "corridor",
        "seed": 0,
        "resolution_m": 0.1,
        "duration_s": 15.0,
        "waypoints": None,
        "speed_mps": 0.3,
        "turn_rate_radps": 0.6,
        "rate_hz": 10.0,
    }
    # Every default spelled out (integers where the default is a float): the same runs.
    spelled = loads(TINY.replace("[sim]\nduration_s = 15.0\n", ALL_DEFAULTS))
    assert [r.run_id for r in expand(spelled)] == [r.run_id for r in expand(suite)]


def test_metric_radius_and_range_follow_the_robot() -> None:
    robot = "[robot]\nradius_m = 0.2\nmax_range_m = 3.0\n[sim]"
    suite = loads(_suite_text(**{"[sim]": robot}))
    assert suite.metrics == {"detect_range_m": 3.0, "min_branch_m": 0.5, "robot_radius_m": 0.2}
    assert suite.rig.robot_radius_m == 0.2 and suite.rig.max_range_m == 3.0
    assert suite.rig.name == "pioneer3dx"  # the ring is the Pioneer's
    given = loads(_suite_text(**{"[sim]": "[metrics]\nrobot_radius_m = 0.3\n" + robot}))
    assert given.metrics["robot_radius_m"] == 0.3 and given.metrics["detect_range_m"] == 3.0
    ring = loads(
        _suite_text(**{"[sim]": "[robot]\ntransducers = [[0.2, 0, 0], [0, 0.2, 90.0]]\n[sim]"})
    )
    assert ring.rig.n == 2 and ring.rig.name == "custom"
    assert ring.rig.transducers[1].yaw_rad == pytest.approx(np.pi / 2)
    assert ring.robot["transducers"] == [[0.2, 0.0, 0.0], [0.0, 0.2, 90.0]]
    sonar = loads(_suite_text(**{"[sim]": "[sonar]\ncritical_angle_deg = 45\n[sim]"}))
    assert sonar.sonar_model.critical_angle_rad == pytest.approx(np.pi / 4)


def _log_keys(text: str) -> dict[tuple[str, int], set[str]]:
    keys: dict[tuple[str, int], set[str]] = {}
    for r in expand(loads(text)):
        keys.setdefault((r.world, r.seed), set()).add(r.log_key)
    return keys


@pytest.mark.parametrize(
    "change",
    [
        "[sonar]\nmax_bounces = 1",
        "[sonar]\nnoise_per_m = 0.02",
        "[robot]\nmax_range_m = 4.0",
        "[robot]\nradius_m = 0.25",
        "[robot]\ntransducers = [[0.2, 0, 0]]",
        "[sim]\nduration_s = 15.0\nrate_hz = 5",
        "[sim]\nduration_s = 15.0\nodometry_noise = [0, 0, 0, 0]",
    ],
)
def test_log_key_is_split_by_what_changes_the_log(change: str) -> None:
    base = _log_keys(TINY)
    # One log per (world, seed): shared by the paradigms and the localisations.
    assert len(base) == 4 and all(len(v) == 1 for v in base.values())
    text = TINY.replace("[sim]\nduration_s = 15.0\n", "") + change + "\n"
    if "[sim]" not in change:
        text += "[sim]\nduration_s = 15.0\n"
    changed = _log_keys(text)
    assert changed.keys() == base.keys()
    for k in base:
        assert len(changed[k]) == 1 and changed[k].isdisjoint(base[k])


def test_log_key_is_not_split_by_paradigms_localisation_or_metrics() -> None:
    base = expand(loads(TINY))
    other = expand(
        loads(
            TINY.replace('"konolige", "moravec-elfes+lfp"', '"matthies-elfes"').replace(
                '["true", "odometry"]', '["odometry"]'
            )
            + "[metrics]\nmin_branch_m = 1.0\ndetect_range_m = 4.0\n"
        )
    )
    keys = {(r.world, r.seed): r.log_key for r in base}
    assert {(r.world, r.seed): r.log_key for r in other} == keys
    assert not {r.run_id for r in other} & {r.run_id for r in base}


def test_runs_of_one_log_share_its_reading(tmp_path: Path) -> None:
    # The runs of a world and seed read one log file; a worker keeps what it read for the next
    # of them (the same object: SensorLog is immutable), equal to reading the file afresh, and
    # reads the file again once it is written anew.
    from mapbench.bench import runner
    from mapbench.logs.carmen import read_carmen

    runs = [r for r in expand(loads(TINY)) if (r.world, r.seed) == ("corridor", 0)]
    assert len(runs) == 4 and len({r.log_key for r in runs}) == 1
    runner._read_log.cache_clear()
    logs = [runner._log(tmp_path, r) for r in runs]
    assert all(log is logs[0] for log in logs)
    path = runner.log_path(tmp_path, runs[0])
    fresh = read_carmen(path)
    np.testing.assert_array_equal(logs[0].ranges_m, fresh.ranges_m)
    np.testing.assert_array_equal(logs[0].true_poses, fresh.true_poses)
    assert not logs[0].ranges_m.flags.writeable
    data = path.read_bytes()
    path.write_bytes(data)  # rewritten: a new modification time
    os.utime(path, ns=(time.time_ns(), time.time_ns() + 10**9))
    assert runner._log(tmp_path, runs[0]) is not logs[0]


def test_suite_settings_reach_the_simulator(tmp_path: Path) -> None:
    from mapbench.bench.suite import simulation_arguments
    from mapbench.logs.carmen import read_carmen
    from mapbench.logs.sensorlog import ReadingKind
    from mapbench.sim import SonarModel, simulate

    suite = loads(
        """
        seeds = [0]
        [worlds]
        names = ["corridor"]
        resolution_m = 0.1
        [paradigms]
        names = ["konolige", "moravec-elfes"]
        [sim]
        waypoints = [[4.0, 0.8], [1.0, 0.8]]
        speed_mps = 0.5
        rate_hz = 5
        [robot]
        radius_m = 0.2
        max_range_m = 3.0
        [sonar]
        critical_angle_deg = 90
        """
    )
    run_suite(suite, jobs=1, output=tmp_path)
    with Store(tmp_path) as store:
        rows = store.rows()
    assert len(rows) == 4 and all(r["status"] == "ok" for r in rows), rows
    for r in rows:
        settings = json.loads(r["metrics_json"])["settings"]
        assert settings["robot_radius_m"] == 0.2 and settings["detect_range_m"] == 3.0
        assert json.loads(r["config_json"])["sonar"]["critical_angle_deg"] == 90.0
    (path,) = (tmp_path / "logs").glob("*.log.gz")  # one log for both paradigms and poses
    log = read_carmen(path)
    assert log.rig.max_range_m == 3.0 and log.rig.robot_radius_m == 0.2
    assert log.rig.n == 16 and log.meta["speed_mps"] == 0.5
    np.testing.assert_allclose(np.diff(log.times_s), 0.2)
    # The robot drove out to the first waypoint and back to the second.
    assert log.true_poses is not None
    assert np.abs(log.true_poses[:, 0].max() - 4.0) < 0.1
    np.testing.assert_allclose(log.true_poses[-1, :2], [1.0, 0.8], atol=0.1)
    # Every echo is direct at a critical angle of 90 degrees, and within the rig's range;
    # with the default sonar model the same drive has multipath echoes.
    assert (log.kinds != ReadingKind.MULTIPATH).all()
    assert (log.kinds == ReadingKind.DIRECT).any() and log.ranges_m.max() <= 3.0
    args = simulation_arguments(expand(suite)[0].config)
    default = simulate(**{**args, "sonar": SonarModel()})
    assert (default.kinds == ReadingKind.MULTIPATH).any()


def test_map_file_worlds_have_stable_ids_and_appear_in_the_report(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # A suite with a ROS map file as its world: the run ids do not depend on the folder
    # mapbench runs in or on how the suite's path is written; editing the map changes them;
    # and `mapbench run` (the CLI, end to end) prints the table and the report path, and the
    # report shows the map file's ideal map.
    from mapbench import worlds
    from mapbench.cli import main

    maps = tmp_path / "maps"
    maps.mkdir()
    worlds.ideal_map("corridor", 0.1).write(maps / "corr.yaml")
    suite_dir = tmp_path / "suites"
    suite_dir.mkdir()
    suite = suite_dir / "s.toml"
    suite.write_text(
        'name = "mapfile"\nseeds = 1\nlocalisation = ["true"]\n'
        '[worlds]\nnames = ["../maps/corr.yaml"]\nresolution_m = 0.1\n'
        '[paradigms]\nnames = ["moravec-elfes"]\n[sim]\nduration_s = 8.0\n'
    )
    ids = {}
    for cwd, path in ((tmp_path, suite), (suite_dir, Path("s.toml")), (maps, suite)):
        monkeypatch.chdir(cwd)
        ids[str(cwd)] = [r.run_id for r in expand(load(path))]
    assert len({tuple(v) for v in ids.values()}) == 1
    before = next(iter(ids.values()))

    monkeypatch.chdir(tmp_path)
    out = tmp_path / "out"
    assert main(["run", str(suite), "-o", str(out), "--jobs", "1"]) == 0
    printed = capsys.readouterr().out
    assert "moravec-elfes" in printed and "report" in printed
    index = out / "report" / "index.html"
    assert index.is_file() and str(index) in printed
    page = index.read_text(encoding="utf-8")
    assert "no ideal map" not in page and 'alt="ideal map of ' in page

    # An edited map (one cell more of wall) is another world: new ids, a new log.
    grid = read_map(maps / "corr.yaml")
    data = grid.data.copy()
    data[data.shape[0] // 2, data.shape[1] // 2] = 1.0
    grid.with_data(data).write(maps / "corr.yaml")
    after = [r.run_id for r in expand(load(suite))]
    assert after != before


def test_git_rev_names_the_code_that_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    # From a checkout: a 40-hex revision, "-dirty" when tracked files were changed; the
    # extension records the revision it was built from, the fallback outside a checkout.
    import re

    from mapbench import _core
    from mapbench.bench import store

    pattern = re.compile(r"[0-9a-f]{40}(-dirty)?")
    store.git_rev.cache_clear()
    rev = store.git_rev()
    built = _core.build_git_rev()
    assert built == "" or pattern.fullmatch(built)
    assert rev == "unknown" or pattern.fullmatch(rev)
    # Outside a checkout (git fails): the build's revision, or "unknown".
    monkeypatch.setattr(store, "_git", lambda args, cwd: None)
    store.git_rev.cache_clear()
    try:
        assert store.git_rev() == (built or "unknown")
    finally:
        monkeypatch.undo()
        store.git_rev.cache_clear()
