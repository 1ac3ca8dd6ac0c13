"""The ideal map's localisation in a suite is computed once per fresh log, settings and seed
(mapbench.localise.ideal_cache): the rows are the same as without the cache, a file that fails
its checks is recomputed, never trusted."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from mapbench.errors import FileFormatError
from mapbench.localise import bench as loc_bench
from mapbench.localise import ideal_cache
from mapbench.localise.ideal_cache import IdealRun, cached_ideal, read_ideal, write_ideal
from mapbench.localise.metrics import TrajectoryErrors

# Two paradigms on one world and seed: both localise on the ideal with the same fresh log.
SUITE = """
name = "loc-cache"
seeds = 1
localisation = ["true"]
[worlds]
names = ["corridor"]
resolution_m = 0.1
[paradigms]
names = ["matthies-elfes", "konolige"]
[sim]
duration_s = 30.0
[localise]
particles = 200
min_particles = 100
"""

ERRORS = TrajectoryErrors(
    ate_position_m=0.25, ate_heading_rad=0.1, rpe_position_m=math.nan, rpe_heading_rad=math.nan,
    rpe_pairs=0, within_share=0.5, converge_time_s=None, converged=False, duration_s=3.0,
)  # fmt: skip


@pytest.fixture(autouse=True)
def _fresh_memory():  # type: ignore[no-untyped-def]
    ideal_cache.clear_memory()
    yield
    ideal_cache.clear_memory()


@pytest.fixture
def counted(monkeypatch):  # type: ignore[no-untyped-def]
    """Counts the localisation runs of the stage (built and ideal maps)."""
    calls = []
    real = loc_bench.localise

    def localise(*args, **kwargs):  # type: ignore[no-untyped-def]
        calls.append(args[0])
        return real(*args, **kwargs)

    monkeypatch.setattr(loc_bench, "localise", localise)
    return calls


def _execute_all(folder):  # type: ignore[no-untyped-def]
    from mapbench.bench import execute, loads
    from mapbench.bench.suite import expand

    specs = expand(loads(SUITE))
    assert len(specs) == 2
    rows = [execute(spec, folder) for spec in specs]
    assert all(r["status"] == "ok" for r in rows), [r["error"] for r in rows]
    return specs, rows


def _uncached(spec, folder):  # type: ignore[no-untyped-def]
    """The stage run by hand without a cache, on the map the run wrote, with its fresh log."""
    from mapbench import worlds
    from mapbench.bench.runner import _log
    from mapbench.mapfiles import read_map

    cfg = spec.config
    seed = loc_bench.fresh_seed(cfg["seed"])
    fresh = {**cfg, "seed": seed}
    log = _log(folder, replace(spec, seed=seed, config_json=json.dumps(fresh)))
    grid = read_map(folder / "runs" / spec.run_id / "map.npz")
    ideal = worlds.ideal_map(cfg["world"], cfg["resolution_m"])
    return loc_bench.stage_run(grid, ideal, log, cfg["localise"], cfg["seed"])


def test_cached_and_uncached_rows_are_identical(tmp_path, counted) -> None:  # type: ignore[no-untyped-def]
    specs, rows = _execute_all(tmp_path)
    # Three runs of the filter, not four: the second paradigm's ideal came from memory.
    assert len(counted) == 3
    files = list((tmp_path / "worlds").glob("ideal-localise-*.npz"))
    assert len(files) == 1
    for spec, row in zip(specs, rows, strict=True):
        metrics, series = _uncached(spec, tmp_path)
        # Identical: == on the JSON of the row (NaN written alike on both sides).
        cached = json.loads(row["metrics_json"])["localise"]
        assert json.dumps(cached, sort_keys=True) == json.dumps(metrics, sort_keys=True)
        saved = loc_bench.read_series(tmp_path / "runs" / spec.run_id / "localise.npz")
        for k in loc_bench.SERIES_KEYS:
            assert np.array_equal(saved[k], series[k]), k
    # The two rows share the ideal's figures bit for bit and differ on the maps'.
    a, b = (json.loads(r["metrics_json"])["localise"] for r in rows)
    assert {k: v for k, v in a.items() if k.startswith("ideal_")} == {
        k: v for k, v in b.items() if k.startswith("ideal_")
    }
    # A later process (empty memory) reads the file: one filter run per map.
    ideal_cache.clear_memory()
    counted.clear()
    again = _execute_all(tmp_path)[1]
    assert len(counted) == 2
    assert [r["metrics_json"] for r in again] == [r["metrics_json"] for r in rows]


def test_the_runner_rows_match_the_in_process_rows(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """The suite run in child processes (its own memory, the file shared) gives the rows
    run in this process with the cache, and those the uncached stage gives."""
    import sqlite3

    from mapbench.bench import loads, run_suite

    db = run_suite(loads(SUITE), jobs=1, output=tmp_path / "suite")
    got = dict(sqlite3.connect(db).execute("SELECT run_id, metrics_json FROM runs").fetchall())
    specs, rows = _execute_all(tmp_path / "direct")
    for spec, row in zip(specs, rows, strict=True):
        assert json.dumps(json.loads(got[spec.run_id])["localise"], sort_keys=True) == json.dumps(
            json.loads(row["metrics_json"])["localise"], sort_keys=True
        )


@pytest.mark.parametrize(
    "damage",
    ["garbage", "truncated", "tampered", "other key", "short series"],
)
def test_a_bad_cache_file_is_recomputed(tmp_path, counted, damage) -> None:  # type: ignore[no-untyped-def]
    rows = _execute_all(tmp_path)[1]
    (path,) = (tmp_path / "worlds").glob("ideal-localise-*.npz")
    key = path.stem.removeprefix("ideal-localise-")
    good = read_ideal(path, key, _steps(path, key))
    if damage == "garbage":
        path.write_bytes(b"not a zip file")
    elif damage == "truncated":
        path.write_bytes(path.read_bytes()[:200])
    elif damage == "tampered":
        # A value changed, the SHA-256 kept: the digest check refuses it.
        with np.load(path) as z:
            arrays = {k: z[k] for k in z.files}
        arrays["ideal_error_m"] = arrays["ideal_error_m"] + np.float32(0.5)
        np.savez(path, **arrays)
    elif damage == "other key":
        write_ideal(path, "0" * 32, good)
    else:
        write_ideal(path, key, IdealRun(good.errors, good.error_m[:-1]))
    with pytest.raises(FileFormatError, match=str(path.name)):
        read_ideal(path, key, len(good.error_m))
    ideal_cache.clear_memory()
    counted.clear()
    again = _execute_all(tmp_path)[1]
    # Both maps and the ideal once more, and the same rows as before the damage.
    assert len(counted) == 3
    assert [r["metrics_json"] for r in again] == [r["metrics_json"] for r in rows]
    back = read_ideal(path, key, len(good.error_m))
    assert np.array_equal(back.error_m, good.error_m) and back.errors == good.errors


def _steps(path, key) -> int:  # type: ignore[no-untyped-def]
    with np.load(path) as z:
        return len(z["ideal_error_m"])


def test_round_trip_keeps_nan_none_and_types(tmp_path) -> None:  # type: ignore[no-untyped-def]
    run = IdealRun(ERRORS, np.array([0.0, 0.5, 0.25], np.float32))
    write_ideal(tmp_path / "r.npz", "k", run)
    back = read_ideal(tmp_path / "r.npz", "k", 3)
    assert back.errors.to_dict().keys() == ERRORS.to_dict().keys()
    assert json.dumps(back.errors.to_dict()) == json.dumps(ERRORS.to_dict())
    assert back.errors.converge_time_s is None and isinstance(back.errors.rpe_pairs, int)
    assert np.array_equal(back.error_m, run.error_m) and back.error_m.dtype == np.float32
    with pytest.raises(FileFormatError, match="expected 4 float32 values"):
        read_ideal(tmp_path / "r.npz", "k", 4)
    with pytest.raises(FileFormatError, match="other settings"):
        read_ideal(tmp_path / "r.npz", "k2", 3)
    with pytest.raises(FileFormatError, match="not a cached"):
        read_ideal(tmp_path / "missing.npz", "k", 3)


def test_bad_errors_in_a_file_with_a_good_digest_are_refused(tmp_path) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "r.npz"
    error_m = np.zeros(2, np.float32)
    for bad in ({"ate_position_m": 1.0}, {**ERRORS.to_dict(), "rpe_pairs": 1.5}, [1, 2]):
        text = json.dumps(bad)
        np.savez(path, key=np.array("k"), errors=np.array(text), ideal_error_m=error_m,
                 sha256=np.array(ideal_cache._digest("k", text, error_m)))  # fmt: skip
        with pytest.raises(FileFormatError, match="bad errors"):
            read_ideal(path, "k", 2)


def test_memory_then_file_then_compute(tmp_path) -> None:  # type: ignore[no-untyped-def]
    made = []

    def compute() -> IdealRun:
        made.append(1)
        return IdealRun(ERRORS, np.ones(4, np.float32))

    assert cached_ideal(tmp_path, "a" * 32, 4, compute)[1] == "computed"
    assert cached_ideal(tmp_path, "a" * 32, 4, compute)[1] == "memory"
    ideal_cache.clear_memory()
    assert cached_ideal(tmp_path, "a" * 32, 4, compute)[1] == "file"
    # Another folder reads (here: computes) its own file, whatever this process holds.
    assert cached_ideal(tmp_path / "other", "a" * 32, 4, compute)[1] == "computed"
    assert len(made) == 2
    assert not list(tmp_path.glob(".tmp-*"))
