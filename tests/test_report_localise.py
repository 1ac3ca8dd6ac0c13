"""The report's figure of localisation error over time, per world and paradigm (issue 14): the
error series a run's localisation stage saves, its checks, and the figure on the page."""

from __future__ import annotations

import json
import sqlite3
from html.parser import HTMLParser
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from mapbench import worlds
from mapbench.distort import distort
from mapbench.errors import FileFormatError, MapbenchError
from mapbench.localise.bench import SERIES_KEYS, error_series, read_series, write_series
from mapbench.metrics import score
from mapbench.report.localisation import world_localisation
from mapbench.report.page import Run, write_report

PNG = b"\x89PNG\r\n\x1a\n"
RESOLUTION_M = 0.2
SCHEMA = """
CREATE TABLE runs(run_id TEXT PRIMARY KEY, world TEXT, paradigm TEXT, seed INTEGER,
  localisation TEXT, config_json TEXT, status TEXT, error TEXT, metrics_json TEXT,
  timings_json TEXT, version TEXT, git_rev TEXT, host TEXT, finished_at TEXT)
"""


def _series(n: int, scale: float) -> dict[str, np.ndarray]:
    t = np.arange(n, dtype=np.float32) * np.float32(0.5)
    return {
        "times_s": t,
        "map_error_m": (scale * (1 + np.sin(t))).astype(np.float32),
        "ideal_error_m": np.full(n, 0.05, np.float32),
    }


def test_error_series_by_hand() -> None:
    # Estimates 3 m east and 4 m north of the truth: 5 m off at every step; the ideal map's
    # estimates are on the truth. Times start at 10 s and are given from the first step.
    truth = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.5], [2.0, 1.0, 1.0]])
    run = SimpleNamespace(
        times_s=np.array([10.0, 10.5, 11.0]),
        estimates=truth + np.array([3.0, 4.0, 0.2]),
        true_poses=truth,
    )
    ideal = SimpleNamespace(times_s=run.times_s, estimates=truth.copy(), true_poses=truth)
    s = error_series(SimpleNamespace(built=run, ideal=ideal))  # type: ignore[arg-type]
    assert list(s) == list(SERIES_KEYS)
    assert s["times_s"].tolist() == [0.0, 0.5, 1.0]
    assert s["map_error_m"].tolist() == [5.0, 5.0, 5.0]
    assert s["ideal_error_m"].tolist() == [0.0, 0.0, 0.0]
    assert all(v.dtype == np.float32 for v in s.values())
    with pytest.raises(MapbenchError, match="no true poses"):
        error_series(SimpleNamespace(built=run, ideal=SimpleNamespace(true_poses=None)))  # type: ignore[arg-type]


def test_series_round_trip_and_bad_files(tmp_path: Path) -> None:
    s = _series(7, 0.3)
    path = tmp_path / "localise.npz"
    write_series(path, s)
    back = read_series(path)
    assert all(np.array_equal(back[k], s[k]) for k in SERIES_KEYS)

    def bad(name: str, **arrays: Any) -> Path:
        p = tmp_path / name
        with open(p, "wb") as f:
            np.savez(f, **arrays)
        return p

    cases = [
        (bad("a.npz", times_s=s["times_s"], map_error_m=s["map_error_m"]), "ideal_error_m"),
        (bad("b.npz", **{**s, "times_s": s["times_s"].astype(np.float64)}), "float32"),
        (bad("c.npz", **{**s, "map_error_m": s["map_error_m"][:3]}), "3 values"),
        (bad("d.npz", **{**s, "ideal_error_m": np.full(7, np.nan, np.float32)}), "finite"),
        (bad("e.npz", **{**s, "times_s": s["times_s"][::-1].copy()}), "decrease"),
        (bad("f.npz", **{**s, "times_s": np.zeros((7, 1), np.float32)}), "shape"),
    ]
    (tmp_path / "g.npz").write_bytes(b"not a zip")
    cases.append((tmp_path / "g.npz", "not an error series"))
    for p, match in cases:
        with pytest.raises(FileFormatError, match=match) as e:
            read_series(p)
        assert p.name in str(e.value)


def _run(paradigm: str, seed: int, loc: str, staged: bool = True) -> Run:
    metrics: dict[str, Any] = {"cross_correlation": 0.5}
    if staged:
        metrics["localise"] = {"ate_position_m": 0.1, "gap_ate_position_m": 0.05}
    return Run(
        run_id=f"{paradigm}-{loc}-{seed}",
        world="w",
        paradigm=paradigm,
        seed=seed,
        localisation=loc,
        config={},
        status="ok",
        error="",
        metrics=metrics,
        version="",
        git_rev="",
        host="",
        finished_at="",
    )


def test_world_figure_takes_the_first_seed_of_every_paradigm(tmp_path: Path) -> None:
    runs = [
        _run(p, seed, loc) for p in ("a", "b") for seed in (1, 2) for loc in ("true", "odometry")
    ]
    for r in runs:
        (tmp_path / "runs" / r.run_id).mkdir(parents=True)
        write_series(tmp_path / "runs" / r.run_id / "localise.npz", _series(20, 0.1 * r.seed))
    # One series of the first seed is unreadable: the figure goes on without it, and says so.
    (tmp_path / "runs" / "b-odometry-1" / "localise.npz").write_bytes(b"broken")
    out = world_localisation(tmp_path, runs, tmp_path / "w.png")
    assert out is not None and out["img"] == "w.png" and out["seed"] == 1
    assert len(out["missing"]) == 1 and out["missing"][0].startswith("b (odometry): ")
    assert (tmp_path / "w.png").read_bytes()[:8] == PNG
    # Without the stage, no figure at all.
    plain = [_run("a", 0, "true", staged=False)]
    assert world_localisation(tmp_path, plain, tmp_path / "x.png") is None
    assert not (tmp_path / "x.png").exists()
    # The stage without any series (a results folder from before they were saved): no image,
    # one note per run of the first seed.
    (tmp_path / "empty").mkdir()
    out = world_localisation(tmp_path / "empty", runs, tmp_path / "y.png")
    assert out is not None and out["img"] is None and len(out["missing"]) == 4


def test_the_figure_draws_one_line_per_paradigm_and_the_ideal() -> None:
    from mapbench.localise.figures import ERROR_FLOOR_M, world_error_figure

    series = {
        "odometry": {"a": _series(10, 1.0)},
        "true": {"a": _series(10, 0.0), "b": _series(10, 2.0)},
    }
    fig = world_error_figure(series, title="w")
    first, second = fig.axes
    # True-pose maps first, then odometry; a line per paradigm after the dashed ideal.
    assert first.get_title() == "maps built from true poses"
    assert second.get_title() == "maps built from odometry"
    assert [ln.get_label() for ln in first.get_lines()] == ["ideal map", "a", "b"]
    assert first.get_lines()[0].get_linestyle() == "--"
    # Paradigm a of the true panel has zero error: drawn at the floor of the log scale.
    assert np.all(first.get_lines()[1].get_ydata() == np.float32(ERROR_FLOOR_M))
    assert first.get_yscale() == "log"


def _insert(con: sqlite3.Connection, **row: object) -> None:
    cols = ", ".join(row)
    con.execute(
        f"INSERT INTO runs({cols}) VALUES ({', '.join('?' * len(row))})", list(row.values())
    )


def _results(root: Path, *, staged: bool, series: bool) -> Path:
    """A results folder of world "loop": two paradigms x true pose x seeds 0 and 1, with the
    localisation stage's metrics when ``staged`` and its series files when ``series``."""
    (root / "worlds").mkdir(parents=True)
    ideal = worlds.ideal_map("loop", resolution_m=RESOLUTION_M)
    ideal.write(root / "worlds" / f"loop-{RESOLUTION_M:g}.npz")
    db = root / "results.sqlite"
    con = sqlite3.connect(db)
    con.execute(SCHEMA)
    for k, (paradigm, severity) in enumerate((("good", 0.02), ("bad", 0.2))):
        for seed in (0, 1):
            run_id = f"run{k}{seed}"
            generated = distort(ideal, "salt_and_pepper", severity, seed=seed)
            (root / "runs" / run_id).mkdir(parents=True)
            generated.write(root / "runs" / run_id / "map.npz")
            metrics = score(ideal, generated).to_dict()
            metrics = {k: v for k, v in metrics.items() if not isinstance(v, dict)}
            if staged:
                metrics["localise"] = {
                    "ate_position_m": 0.1 + severity,
                    "gap_ate_position_m": severity,
                    "within_share": 1 - severity,
                    "gap_within_share": -severity,
                }
            if series:
                write_series(root / "runs" / run_id / "localise.npz", _series(30, severity))
            config = {"world": "loop", "resolution_m": RESOLUTION_M, "seed": seed,
                      "metrics": {"robot_radius_m": 0.26, "detect_range_m": 5.0}}  # fmt: skip
            _insert(
                con,
                run_id=run_id,
                world="loop",
                paradigm=paradigm,
                seed=seed,
                localisation="true",
                config_json=json.dumps(config),
                status="ok",
                error=None,
                metrics_json=json.dumps(metrics),
                timings_json="{}",
                version="0.1.0",
                git_rev="abc",
                host="h",
                finished_at=f"2026-01-01T00:00:0{k}",
            )
    con.commit()
    con.close()
    return db


class _Tags(HTMLParser):
    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.imgs: list[str] = []
        self.text: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        if tag == "img":
            self.imgs.append(dict(attrs).get("src") or "")

    def handle_data(self, data: str) -> None:
        self.text.append(data)


def _page(index: Path) -> _Tags:
    p = _Tags()
    p.feed(index.read_text(encoding="utf-8"))
    return p


def test_the_page_shows_the_figure_per_world(tmp_path: Path) -> None:
    db = _results(tmp_path / "with", staged=True, series=True)
    index = write_report(db, tmp_path / "report")
    page = _page(index)
    text = "".join(page.text)
    assert "Localisation error over time" in text and "seed\n0" in text
    assert "world0-localise.png" in page.imgs
    # Every image the page shows is a PNG beside it, the new figure too.
    for src in page.imgs:
        assert (index.parent / src).read_bytes()[:8] == PNG
    assert "No series" not in text


def test_the_page_says_when_the_series_are_missing(tmp_path: Path) -> None:
    index = write_report(_results(tmp_path / "old", staged=True, series=False), tmp_path / "r1")
    page = _page(index)
    text = "".join(page.text)
    assert "Localisation error over time" in text
    assert not any("localise" in src for src in page.imgs)
    assert text.count("No series: ") == 2
    # Without the stage the page has no such section.
    index = write_report(_results(tmp_path / "none", staged=False, series=False), tmp_path / "r2")
    assert "Localisation error over time" not in "".join(_page(index).text)
