"""The suite's cache of ideal-map analyses (mapbench.bench.prepared): computed once per world
and metric settings, shared by every child process through the file beside the ideal map,
and recomputed, never trusted, when that file is corrupt or written for something else."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mapbench import read_map, worlds
from mapbench.bench import Store, loads, run_suite
from mapbench.bench import prepared as cache
from mapbench.bench.store import scalar_metrics
from mapbench.metrics import score
from mapbench.metrics.prepared import write_analysis

METRICS = {"robot_radius_m": 0.26, "detect_range_m": 5.0, "min_branch_m": 0.5}


@pytest.fixture
def fresh_memory(monkeypatch: pytest.MonkeyPatch) -> None:
    """This process's analyses forgotten, as in a new child process."""
    monkeypatch.setattr(cache, "_memory", type(cache._memory)())


def test_computed_once_then_read_from_memory_and_file(tmp_path: Path, fresh_memory) -> None:  # type: ignore[no-untyped-def]
    ideal = worlds.ideal_map("corridor", resolution_m=0.1)
    ideal_file = tmp_path / "worlds" / "corridor-0.1.npz"
    a, how = cache.cached_analysis(ideal, ideal_file, METRICS)
    assert how == "computed"
    path = cache.analysis_path(ideal_file, METRICS)
    assert path.is_file() and path.parent == ideal_file.parent
    # No temporary file left; the lock file that made other processes wait stays.
    assert sorted(p.name for p in path.parent.iterdir()) == [path.name, path.name + ".lock"]
    b, how = cache.cached_analysis(ideal, ideal_file, METRICS)
    assert how == "memory" and b is a
    cache._memory.clear()
    c, how = cache.cached_analysis(ideal, ideal_file, METRICS)
    assert how == "file" and c is not a
    gen = read_map_like(ideal)
    assert score(c, gen).to_dict() == score(ideal, gen, **METRICS).to_dict()
    # Other settings: another file.
    other = {**METRICS, "robot_radius_m": 0.2}
    assert cache.analysis_path(ideal_file, other) != path
    _, how = cache.cached_analysis(ideal, ideal_file, other)
    assert how == "computed"


def read_map_like(ideal):  # type: ignore[no-untyped-def]
    from mapbench.distort import distort

    return distort(ideal, "salt_and_pepper", 0.1, seed=5)


@pytest.mark.parametrize("damage", ["truncated", "garbage", "other_settings", "other_world"])
def test_a_bad_cache_file_is_recomputed_and_replaced(
    tmp_path: Path, fresh_memory, damage: str
) -> None:  # type: ignore[no-untyped-def]
    ideal = worlds.ideal_map("corridor", resolution_m=0.1)
    ideal_file = tmp_path / "corridor-0.1.npz"
    path = cache.analysis_path(ideal_file, METRICS)
    good, _ = cache.cached_analysis(ideal, ideal_file, METRICS)
    cache._memory.clear()
    if damage == "truncated":
        path.write_bytes(path.read_bytes()[:200])
    elif damage == "garbage":
        path.write_bytes(os.urandom(4096))
    elif damage == "other_settings":
        other, _ = cache.cached_analysis(ideal, ideal_file, {**METRICS, "min_branch_m": 0.2})
        write_analysis(other, path)
    else:
        star = worlds.ideal_map("star", resolution_m=0.1)
        other, _ = cache.cached_analysis(star, tmp_path / "star-0.1.npz", METRICS)
        write_analysis(other, path)
    cache._memory.clear()
    again, how = cache.cached_analysis(ideal, ideal_file, METRICS)
    assert how == "computed"
    gen = read_map_like(ideal)
    assert score(again, gen).to_dict() == score(good, gen).to_dict()
    cache._memory.clear()
    _, how = cache.cached_analysis(ideal, ideal_file, METRICS)
    assert how == "file"  # the bad file was replaced by a good one


def test_another_process_reads_the_file(tmp_path: Path, fresh_memory) -> None:  # type: ignore[no-untyped-def]
    ideal = worlds.ideal_map("loop", resolution_m=0.1)
    ideal_file = tmp_path / "loop-0.1.npz"
    cache.cached_analysis(ideal, ideal_file, METRICS)
    code = (
        "import json, sys; from pathlib import Path; from mapbench import worlds; "
        "from mapbench.bench.prepared import cached_analysis; "
        "a, how = cached_analysis(worlds.ideal_map('loop', resolution_m=0.1), "
        "Path(sys.argv[1]), json.loads(sys.argv[2])); print(how)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, str(ideal_file), json.dumps(METRICS)],
        capture_output=True,
        text=True,
        check=True,
    )
    assert out.stdout.strip() == "file"


def test_processes_that_start_together_compute_it_once(tmp_path: Path) -> None:
    code = (
        "import sys; from pathlib import Path; from mapbench import worlds; "
        "from mapbench.bench.prepared import cached_analysis; "
        "ideal = worlds.ideal_map('office', resolution_m=0.1); print('go', flush=True); "
        "a, how = cached_analysis(ideal, Path(sys.argv[1]), "
        f"{METRICS!r}); print(how)"
    )
    ideal_file = tmp_path / "office-0.1.npz"
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", code, str(ideal_file)], stdout=subprocess.PIPE, text=True
        )
        for _ in range(3)
    ]
    said = sorted(p.communicate(timeout=120)[0].split()[-1] for p in procs)
    assert said == ["computed", "file", "file"]


SUITE = """\
name = "prepared"
seeds = {seeds}
localisation = ["true"]

[worlds]
names = ["corridor", "loop"]
resolution_m = 0.1

[paradigms]
names = ["konolige"]

[sim]
duration_s = 10.0
"""


def test_suite_children_share_one_analysis_per_world(tmp_path: Path) -> None:
    out = tmp_path / "out"
    run_suite(loads(SUITE.format(seeds=1)), jobs=2, output=out)
    files = sorted((out / "worlds").glob("*-analysis-*.npz"))
    assert [f.name.split("-analysis-")[0] for f in files] == ["corridor-0.1", "loop-0.1"]
    stamps = {f: (f.stat().st_ino, f.stat().st_mtime_ns) for f in files}
    # More runs of the same worlds, in new child processes: they read the files, which stay
    # as they were (a recomputed analysis would have replaced them).
    run_suite(loads(SUITE.format(seeds=2)), jobs=2, output=out)
    assert {f: (f.stat().st_ino, f.stat().st_mtime_ns) for f in files} == stamps
    with Store(out) as store:
        rows = store.rows()
    assert len(rows) == 4 and all(r["status"] == "ok" for r in rows)
    # Every row's figures are those of scoring its map against the plain ideal map.
    for r in rows:
        cfg = json.loads(r["config_json"])
        ideal = worlds.ideal_map(cfg["world"], resolution_m=cfg["resolution_m"])
        grid = read_map(out / "runs" / r["run_id"] / "map.npz")
        want = score(ideal, grid, **cfg["metrics"]).to_dict()
        assert json.loads(r["metrics_json"]) == json.loads(json.dumps(scalar_metrics(want)))
        assert "prepare" in json.loads(r["timings_json"])
    assert np.isfinite([json.loads(r["timings_json"])["score"] for r in rows]).all()
