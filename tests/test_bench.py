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
from mapbench.bench.cli_run import cmd_results, cmd_suite_show, table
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


@pytest.fixture(scope="module")
def tiny_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("suite") / "tiny.toml"
    path.write_text(TINY)
    return path


@pytest.fixture(scope="module")
def inline_run(tiny_file: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("inline")
    calls: list[tuple[int, int, int]] = []
    db = run_suite(load(tiny_file), jobs=1, output=out, progress=lambda *a: calls.append(a))
    assert calls[0] == (0, 0, TINY_RUNS) and calls[-1] == (TINY_RUNS, 0, TINY_RUNS)
    return db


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
        assert set(json.loads(r["timings_json"])) == {"simulate", "build", "score"}
        assert r["version"] and r["git_rev"] and r["finished_at"]
        assert read_map(out / "runs" / r["run_id"] / "map.npz").spec.resolution_m == 0.1
    # One simulated log per (world, seed), shared by the paradigms and localisations.
    assert len(list((out / "logs").glob("*.log.gz"))) == 4
    assert sorted(p.name for p in (out / "worlds").iterdir()) == [
        "corridor-0.1.npz",
        "star-0.1.npz",
    ]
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


def _count(db: Path) -> int:
    if not db.exists():
        return 0
    conn = sqlite3.connect(db, timeout=5.0)
    try:
        return conn.execute("SELECT count(*) FROM runs").fetchone()[0]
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
        ("seeds = 2", "seeds = 0", "seeds", "a count >= 1"),
        ("seeds = 2", "seeds = [1, -1]", "seeds", "integers >= 0"),
        ("seeds = 2", 'seeds = "3"', "seeds", "a count >= 1"),
        ("seeds = 2", "seeds = [1, 1]", "seeds", "distinct"),
        ('"true", "odometry"', '"gps"', "localisation", "expected 'true' or 'odometry'"),
        ("resolution_m = 0.1", "resolution_m = -0.1", "worlds.resolution_m", "a number > 0"),
        ("resolution_m = 0.1", "resolution_m = true", "worlds.resolution_m", "a number > 0"),
        ("duration_s = 15.0", 'duration_s = "long"', "sim.duration_s", "a number > 0"),
        ("duration_s = 15.0", "odometry_noise = [1, 2]", "sim.odometry_noise", "four numbers"),
        ('name = "tiny"', "seed = 3", "seed", "unknown key; expected one of"),
        ("duration_s = 15.0", "speed = 1.0", "sim.speed", "unknown key; expected one of"),
        ("[sim]", "[metrics]\nradius = 1\n[sim]", "metrics.radius", "unknown key"),
        ('names = ["corridor", "star"]', "", "worlds.names", "missing"),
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


def test_suite_show_prints_every_run(tiny_file: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert cmd_suite_show(argparse.Namespace(suite=tiny_file)) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == f"suite 'tiny': {TINY_RUNS} runs, output mapbench-out"
    assert len(lines) == 1 + TINY_RUNS
    assert lines[1].split()[1:] == ["corridor", "konolige", "true", "0"]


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
