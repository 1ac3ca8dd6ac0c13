"""The HTML report over a tiny, hand-made results folder (the runner's SQLite schema)."""

from __future__ import annotations

import argparse
import json
import shutil
import sqlite3
import subprocess
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import pytest

from mapbench import worlds
from mapbench.distort import distort
from mapbench.errors import MapbenchError
from mapbench.metrics import BASELINES, score
from mapbench.report.page import add_parser, write_report

SCRIPT = "<script>alert(1)</script>"
ERROR = "ValueError: <b>bad</b> sensor & co"
PNG = b"\x89PNG\r\n\x1a\n"
CHROMIUM = Path("/usr/bin/chromium")
RESOLUTION_M = 0.2
SCHEMA = """
CREATE TABLE runs(run_id TEXT PRIMARY KEY, world TEXT, paradigm TEXT, seed INTEGER,
  localisation TEXT, config_json TEXT, status TEXT, error TEXT, metrics_json TEXT,
  timings_json TEXT, version TEXT, git_rev TEXT, host TEXT, finished_at TEXT)
"""
#: (paradigm, localisation) -> salt-and-pepper severity: the first is the better map.
GROUPS = {
    ("moravec-elfes", "true"): 0.05,
    ("moravec-elfes", "odometry"): 0.1,
    (SCRIPT, "true"): 0.3,
}
WORLDS = ("corridor", "loop")
SEEDS = (0, 1)
#: The results table's metric columns, by header label, with the better direction.
BETTER = {"C": max, "NMS": max, "FN": min, "FP": min}


def _metrics_json(ideal, generated) -> str:  # type: ignore[no-untyped-def]
    d = score(ideal, generated).to_dict()
    pa = d["path_analysis"]
    d["path_analysis"] = {
        k: pa[k]
        for k in (
            "endpoints",
            "pairs",
            "failed_pairs",
            "false_negative_rate",
            "edges",
            "colliding_edges",
            "false_positive_rate",
            "false_positive_length_rate",
            "path_length_ratio_mean",
            "breach_rate",
            "wall_crossing_rate",
        )
    }
    return json.dumps(d)


def _insert(con: sqlite3.Connection, **row: object) -> None:
    cols = ", ".join(row)
    con.execute(
        f"INSERT INTO runs({cols}) VALUES ({', '.join('?' * len(row))})", list(row.values())
    )


@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("results")
    (root / "worlds").mkdir()
    db = root / "results.sqlite"
    con = sqlite3.connect(db)
    con.execute(SCHEMA)
    n = 0
    for world in WORLDS:
        ideal = worlds.ideal_map(world, resolution_m=RESOLUTION_M)
        ideal.write(root / "worlds" / f"{world}-{RESOLUTION_M:g}.npz")
        for (paradigm, loc), severity in GROUPS.items():
            for seed in SEEDS:
                n += 1
                run_id = f"run{n:03d}"
                generated = distort(ideal, "salt_and_pepper", severity, seed=seed)
                (root / "runs" / run_id).mkdir(parents=True)
                generated.write(root / "runs" / run_id / "map.npz")
                config = {
                    "world": world,
                    "resolution_m": RESOLUTION_M,
                    "paradigm": paradigm,
                    "seed": seed,
                    "localisation": loc,
                    "metrics": {"robot_radius_m": 0.26, "detect_range_m": 5.0},
                    "sim": {"rate_hz": 10.0 if seed else 2.0, "waypoints": None},
                    "sonar": {"critical_angle_deg": 22.5},
                }
                _insert(
                    con,
                    run_id=run_id,
                    world=world,
                    paradigm=paradigm,
                    seed=seed,
                    localisation=loc,
                    config_json=json.dumps(config),
                    status="ok",
                    error=None,
                    metrics_json=_metrics_json(ideal, generated),
                    timings_json=json.dumps({"build_s": 0.1}),
                    version="0.1.0",
                    git_rev="abc1234",
                    host="testhost",
                    finished_at=f"2026-01-01T00:00:{n:02d}",
                )
    _insert(
        con,
        run_id="failed01",
        world="loop",
        paradigm="moravec-elfes",
        seed=2,
        localisation="true",
        config_json=json.dumps({"world": "loop", "resolution_m": RESOLUTION_M}),
        status="failed",
        error=ERROR,
        metrics_json=None,
        timings_json=None,
        version="0.1.0",
        git_rev="abc1234",
        host="testhost",
        finished_at="2026-01-01T00:01:00",
    )
    con.commit()
    con.close()
    return db


@pytest.fixture(scope="module")
def report(results: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_report(results, tmp_path_factory.mktemp("report"))


class _Page(HTMLParser):
    """Collects every start tag, and the rows of tables by id as (text, classes) cells."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.tags: list[tuple[str, dict[str, str | None]]] = []
        self.tables: dict[str, list[list[tuple[str, set[str]]]]] = {}
        self.heads: dict[str, list[tuple[str, dict[str, str | None]]]] = {}
        self.text: list[str] = []
        self._table: str | None = None
        self._section = ""
        self._cell: list[str] | None = None
        self._attrs: dict[str, str | None] = {}

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        self.tags.append((tag, a))
        if tag == "table":
            self._table = a.get("id")
        elif self._table and tag in ("thead", "tbody"):
            self._section = tag
        elif self._table and tag == "tr" and self._section == "tbody":
            self.tables.setdefault(self._table, []).append([])
        elif self._table and tag in ("td", "th"):
            self._cell, self._attrs = [], a

    def handle_endtag(self, tag: str) -> None:
        if tag == "table":
            self._table = None
        elif tag in ("td", "th") and self._cell is not None and self._table:
            text = "".join(self._cell).strip()
            if self._section == "tbody":
                classes = set((self._attrs.get("class") or "").split())
                self.tables[self._table][-1].append((text, classes))
            else:
                self.heads.setdefault(self._table, []).append((text, self._attrs))
            self._cell = None

    def handle_data(self, data: str) -> None:
        self.text.append(data)
        if self._cell is not None:
            self._cell.append(data)


def _parse(index: Path) -> _Page:
    page = _Page()
    page.feed(index.read_text(encoding="utf-8"))
    page.close()
    return page


def test_one_row_per_paradigm_and_localisation(report: Path) -> None:
    rows = _parse(report).tables["results"]
    assert sorted((r[0][0], r[1][0]) for r in rows) == sorted(GROUPS)
    assert all(int(r[2][0]) == len(WORLDS) * len(SEEDS) for r in rows)
    per_world = _parse(report).tables["results-per-world"]
    real = [r for r in per_world if not r[1][0].startswith("baseline: ")]
    assert len(real) == len(WORLDS) * len(GROUPS)


def test_every_world_table_ends_with_its_baselines_never_marked_best(report: Path) -> None:
    rows = _parse(report).tables["results-per-world"]
    for world in WORLDS:
        mine = [r for r in rows if r[0][0] == world]
        names = [r[1][0] for r in mine if r[1][0].startswith("baseline: ")]
        assert names == [f"baseline: {n.replace('_', ' ')}" for n in BASELINES]
        # The baselines come after the paradigms' rows and carry no best mark.
        assert [r[1][0].startswith("baseline: ") for r in mine] == [False] * len(GROUPS) + [
            True
        ] * len(BASELINES)
        assert not any("best" in c[1] for r in mine[len(GROUPS) :] for c in r)
        blank = next(r for r in mine if r[1][0] == "baseline: blank")
        heads = [text.split()[0] for text, _ in _parse(report).heads["results-per-world"]]
        # The blank map: C undefined (constant), skill exactly 0, every pair failed.
        assert blank[heads.index("C")][0] == "n/a"
        assert blank[heads.index("skill")][0] == "0.000"
        assert blank[heads.index("FN")][0] == "1.000"


def _synthetic_run(paradigm: str, seed: int, metrics: dict, **fields: object) -> Any:
    """A finished run of world "w" with these metrics (no maps: for the table functions)."""
    from mapbench.report.page import Run

    row = {
        "run_id": f"{paradigm}{seed}",
        "world": "w",
        "paradigm": paradigm,
        "seed": seed,
        "localisation": "true",
        "config": {},
        "status": "ok",
        "error": "",
        "metrics": metrics,
        "version": "",
        "git_rev": "",
        "host": "",
        "finished_at": "",
    }
    row.update(fields)
    return Run(**row)  # type: ignore[arg-type]


def test_an_undefined_figure_is_counted_not_averaged() -> None:
    from mapbench.report.page import METRICS, _table

    def run(seed: int, cc: float | None):  # type: ignore[no-untyped-def]
        return _synthetic_run("p", seed, {"cross_correlation": cc, "map_score_normalised": 0.5})

    # Two of three runs have C (0.2 and 0.4): their mean 0.300, std 0.141, and one n/a.
    rows = _table([run(0, 0.2), run(1, None), run(2, 0.4)], [("p", "true")])
    c = [m.label for m in METRICS].index("C")
    assert rows[0]["cells"][c]["text"] == "0.300 ± 0.141 (1 n/a)"
    assert rows[0]["cells"][c]["mean"] == pytest.approx(0.3)
    nms = [m.label for m in METRICS].index("NMS")
    assert rows[0]["cells"][nms]["text"] == "0.500 ± 0.000"


def test_summary_counts_ok_and_failed_runs(report: Path) -> None:
    text = "".join(_parse(report).text)
    n_ok = len(WORLDS) * len(GROUPS) * len(SEEDS)
    assert f"{n_ok} ok, 1 failed" in text
    assert "abc1234" in text and "testhost" in text and "0.1.0" in text


def test_every_image_is_a_png_beside_the_page(report: Path) -> None:
    srcs = [a["src"] for tag, a in _parse(report).tags if tag == "img"]
    # Per world: the ideal map and one map per paradigm.
    assert len(srcs) == len(WORLDS) * (1 + len({p for p, _ in GROUPS}))
    for src in srcs:
        assert src is not None and "/" not in src
        path = report.parent / src
        assert path.read_bytes()[:8] == PNG


def test_names_and_errors_are_escaped_text(report: Path) -> None:
    page = _parse(report)
    tags = {tag for tag, _ in page.tags}
    assert "script" not in tags and "b" not in tags
    html = report.read_text(encoding="utf-8")
    assert SCRIPT not in html and "&lt;script&gt;alert(1)&lt;/script&gt;" in html
    assert any(row[0][0] == SCRIPT for row in page.tables["results"])
    failed = page.tables["failed"]
    assert len(failed) == 1 and failed[0][0][0] == "failed01" and failed[0][-1][0] == ERROR


def test_settings_of_the_runs_are_listed(report: Path) -> None:
    # Every resolved setting once, with its distinct values (the failed run has none).
    rows = {r[0][0]: r[1][0] for r in _parse(report).tables["settings-table"]}
    assert rows == {
        "metrics.detect_range_m": "5.0",
        "metrics.robot_radius_m": "0.26",
        "resolution_m": f"{RESOLUTION_M}",
        "sim.rate_hz": "2.0, 10.0",
        "sim.waypoints": "none",
        "sonar.critical_angle_deg": "22.5",
    }


def test_no_best_is_marked_when_the_seeds_are_too_few(report: Path) -> None:
    # 2 seeds x 2 worlds: at most 4 paired runs, whose smallest Wilcoxon p-value (2 / 2**4)
    # is far above 0.05; no mark survives, every top is "tied (underpowered)", and the page
    # says how many seeds it would take.
    page = _parse(report)
    for table in ("results", "results-per-world"):
        assert not any("best" in c[1] for r in page.tables[table] for c in r), table
    sig = page.tables["significance"]
    assert {r[0][0] for r in sig} == {"true", "odometry"}
    assert all(c[0] in ("tied (underpowered)", "n/a") for r in sig for c in r[2:])
    text = "".join(page.text)
    assert "are too few for any difference to be significant" in text
    assert "beats-paths-true" in {a.get("id") for _, a in page.tags}


def _runs(severities: dict[str, float], seeds: int) -> list:  # type: ignore[type-arg]
    """Synthetic runs: per paradigm, C = 1 - severity plus seeded noise of sd 0.01."""
    import numpy as np

    rng = np.random.default_rng(5)
    return [
        _synthetic_run(p, seed, {"cross_correlation": 1.0 - sev + float(rng.normal(0, 0.01))})
        for p, sev in severities.items()
        for seed in range(seeds)
    ]


def test_best_is_marked_only_when_significantly_better_than_every_other() -> None:
    from mapbench.report.page import METRICS, _significance, _table

    c = [m.label for m in METRICS].index("C")
    # 12 seeds: "good" is 0.1 better than both others on every seed (p = 2 / 2**12 before
    # Holm); "mid" and "low" differ by 0.05.
    runs = _runs({"good": 0.0, "mid": 0.1, "low": 0.15}, 12)
    rows = _table(runs, [(p, "true") for p in ("good", "low", "mid")])
    sig = _significance(runs, rows)
    marked = [row["paradigm"] for row in rows if row["cells"][c]["best"]]
    assert marked == ["good"]
    assert sig["summary"][0]["cells"][c] == "good"
    cellwise = next(m for m in sig["matrices"] if m["family"] == "cellwise")
    names = cellwise["names"]
    # good beats both on C (1 of the family's 2 metrics: NMS is absent here).
    assert cellwise["grid"][names.index("good")][names.index("low")] == "1/2"
    assert cellwise["grid"][names.index("low")][names.index("good")] == "0/2"
    # Two equal paradigms on top: neither is significantly better than the other, so no mark.
    runs = _runs({"a": 0.0, "b": 0.0, "low": 0.2}, 12)
    rows = _table(runs, [(p, "true") for p in ("a", "b", "low")])
    sig = _significance(runs, rows)
    assert not any(row["cells"][c]["best"] for row in rows)
    assert sig["summary"][0]["cells"][c] == "tied"


def test_rankings_cover_both_families(report: Path) -> None:
    page = _parse(report)
    for family in ("cellwise", "paths"):
        rows = page.tables[f"ranking-{family}"]
        assert [r[0][0] for r in rows] == [str(i) for i in range(1, len(GROUPS) + 1)]
    assert page.tables["ranking-cellwise"][-1][1][0] == SCRIPT


def test_cli_writes_the_report(results: Path, tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    parser = argparse.ArgumentParser()
    add_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["report", str(results), "-o", str(tmp_path / "out")])
    assert args.func(args) == 0
    assert (tmp_path / "out" / "index.html").is_file()
    assert "index.html" in capsys.readouterr().out


def test_missing_or_foreign_database_is_one_error(tmp_path: Path) -> None:
    with pytest.raises(MapbenchError, match="no such results database"):
        write_report(tmp_path / "nope.sqlite", tmp_path / "out")
    other = tmp_path / "other.sqlite"
    sqlite3.connect(other).close()
    with pytest.raises(MapbenchError, match="not a mapbench results database"):
        write_report(other, tmp_path / "out")


@pytest.mark.skipif(not CHROMIUM.exists(), reason=f"{CHROMIUM} not installed (Debian chromium)")
def test_page_renders_in_headless_chromium(report: Path, tmp_path: Path) -> None:
    shot = tmp_path / "shot.png"
    subprocess.run(
        [
            shutil.which("chromium") or str(CHROMIUM),
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--no-first-run",
            f"--user-data-dir={tmp_path / 'profile'}",
            f"--screenshot={shot}",
            "--window-size=1400,2000",
            report.resolve().as_uri(),
        ],
        check=True,
        capture_output=True,
        timeout=120,
    )
    data = shot.read_bytes()
    assert data[:8] == PNG and len(data) > 20_000


@pytest.mark.skipif(
    not CHROMIUM.exists(), reason="/usr/bin/chromium not installed (Debian chromium)"
)
def test_page_in_chromium_driven_by_playwright(report: Path, tmp_path: Path) -> None:
    # The page as a browser shows it: one table row per paradigm and localisation, every image
    # decoded, the paradigm named <script>alert(1)</script> shown as text and never run.
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright not installed")
    dialogs: list[str] = []
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(
            executable_path=str(CHROMIUM),
            args=[
                "--no-sandbox",
                "--disable-gpu",
                "--disable-background-networking",
                "--disable-component-update",
                "--disable-sync",
                "--no-first-run",
            ],
        )
        try:
            page = browser.new_page()
            page.on("dialog", lambda d: (dialogs.append(d.message), d.dismiss()))
            page.goto(report.resolve().as_uri())
            rows = page.locator("#results tbody tr")
            assert rows.count() == len(GROUPS)
            images = page.evaluate(
                "Array.from(document.images).map(i => [i.complete, i.naturalWidth])"
            )
            assert images and all(done and width > 0 for done, width in images)
            assert page.evaluate("document.querySelectorAll('script').length") == 0
            assert page.get_by_text(SCRIPT).count() >= 1
            page.screenshot(path=str(tmp_path / "page.png"), full_page=True)
        finally:
            browser.close()
    assert dialogs == []
    assert (tmp_path / "page.png").read_bytes()[:8] == PNG


def test_sweep_figures_one_per_swept_setting(tmp_path: Path) -> None:
    from mapbench.report.page import _sweeps

    metrics = {"map_score_skill": 0.5, "path_analysis": {"breach_rate": 0.1}}
    runs = [
        _synthetic_run(
            "p",
            seed,
            metrics,
            run_id=f"{surface}{noise[0]}{seed}",
            config={"sweep": {"sonar.surface": surface, "sim.odometry_noise": noise}},
        )
        for surface in ("smooth", "rough")
        for noise in ([0, 0, 0, 0], [0.002, 0.001, 0.002, 0.0005])
        for seed in (0, 1)
    ]
    figs = _sweeps(runs, tmp_path)
    assert [f["key"] for f in figs] == ["sim.odometry_noise", "sonar.surface"]
    assert figs[1]["values"] == ["smooth", "rough"]
    for f in figs:
        assert (tmp_path / f["img"]).read_bytes()[:8] == PNG
    assert _sweeps([r for r in runs if False], tmp_path) == []


def test_localisation_columns_appear_only_with_the_stage() -> None:
    from mapbench.report.page import LOCALISE_METRICS, METRICS, _columns, _table

    def run(seed: int, with_stage: bool):  # type: ignore[no-untyped-def]
        metrics: dict = {"cross_correlation": 0.5}
        if with_stage:
            metrics["localise"] = {"ate_position_m": 0.1 + seed, "gap_ate_position_m": 0.05}
        return _synthetic_run("p", seed, metrics)

    assert _columns([run(0, False)])[0] == METRICS
    runs = [run(0, True), run(1, True)]
    metrics, families = _columns(runs)
    assert metrics == METRICS + LOCALISE_METRICS and "localisation" in families
    rows = _table(runs, [("p", "true")], metrics)
    ate = [m.label for m in metrics].index("ATE")
    assert rows[0]["cells"][ate]["text"] == "0.600 ± 0.707"


def test_figures_and_baselines_score_against_one_analysis_per_world(
    results: Path, tmp_path: Path
) -> None:
    # The report analyses each world's ideal map once per metric settings and scores every
    # figure's map and the baselines against that analysis: the same results as scoring
    # against the ideal map itself.
    from mapbench.mapfiles import read_map
    from mapbench.metrics import baselines
    from mapbench.report import page

    runs = [r for r in page.load_runs(results) if r.ok]
    analyses = page._Analyses(results.parent)
    for world in WORLDS:
        mine = [r for r in runs if r.world == world]
        first = analyses.analysis(mine[0])
        assert all(analyses.analysis(r) is first for r in mine)
        assert analyses.ideal(mine[0]) is first.ideal
        run = mine[-1]
        generated = read_map(results.parent / "runs" / run.run_id / "map.npz")
        kwargs = page._score_kwargs(run)
        direct = score(first.ideal, generated, **kwargs)
        got = page._run_figure(first, run, generated, tmp_path / f"{world}.png")
        pa = direct.path_analysis
        assert got.startswith(f"{pa.failed_pair_count} of {pa.pairs} pairs failed, ")
        assert f"{len(pa.colliding_edges)} of {pa.edges} edges collide" in got
        want = {k: v.to_dict() for k, v in baselines(first.ideal, **kwargs).items()}
        assert page._baseline_rows(first, run) == page._baseline_rows(first.ideal, run)
        assert {k: v.to_dict() for k, v in baselines(first, **kwargs).items()} == want


def _files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def test_a_helper_process_draws_the_same_report(
    results: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # With two cores a helper process draws every other world; the page and every figure are
    # byte for byte those drawn in this process alone.
    from mapbench.report import page

    monkeypatch.setattr(page, "_helpers", lambda worlds: 1)
    write_report(results, tmp_path / "helped")
    monkeypatch.setattr(page, "_helpers", lambda worlds: 0)
    write_report(results, tmp_path / "alone")
    helped, alone = _files(tmp_path / "helped"), _files(tmp_path / "alone")
    assert sorted(helped) == sorted(alone) and "world1-ideal.png" in helped
    assert helped == alone


def test_a_helper_that_fails_leaves_its_worlds_or_raises_their_error(
    results: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import socket
    from multiprocessing.connection import Connection

    from mapbench.report import page

    # The helper dies before answering: its worlds are drawn here, with a warning, and the
    # report is the one drawn without a helper.
    monkeypatch.setattr(page, "_helpers", lambda worlds: 1)
    monkeypatch.setattr(page, "_HELPER", "import sys; sys.exit(3)")
    with pytest.warns(RuntimeWarning, match=r"helper process ended \(exit status 3\)"):
        write_report(results, tmp_path / "report")
    monkeypatch.setattr(page, "_helpers", lambda worlds: 0)
    write_report(results, tmp_path / "alone")
    assert _files(tmp_path / "report") == _files(tmp_path / "alone")
    # An error in the helper's work is handed back to be raised in the caller.
    ours, theirs = socket.socketpair()
    a, b = Connection(ours.detach()), Connection(theirs.detach())
    a.send((str(tmp_path / "absent.sqlite"), str(tmp_path / "out"), [0], []))
    page._serve_worlds(b)
    status, error = a.recv()
    assert status == "error" and isinstance(error, MapbenchError)
