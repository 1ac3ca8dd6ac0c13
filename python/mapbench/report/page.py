"""The suite report: one static HTML page over a results database (DESIGN section 9).

:func:`write_report` reads the ``runs`` table of a results database and the artefacts beside
it (``runs/<run_id>/map.npz``, ``worlds/<world>-<resolution>.npz``) and writes ``index.html``
with its figures as PNG files beside it. The page is made from a jinja2 template with
autoescaping on: paradigm names, world names and error texts come from user configs and are
only ever shown as text.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import socket
import sqlite3
import subprocess
import sys
import warnings
from dataclasses import dataclass
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import jinja2
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from mapbench.errors import FileFormatError, MapbenchError
from mapbench.report.localisation import world_localisation

__all__ = [
    "LOCALISE_METRICS",
    "METRICS",
    "PURSUIT_METRICS",
    "Metric",
    "add_parser",
    "cmd_report",
    "load_runs",
    "write_report",
]


@dataclass(frozen=True)
class Metric:
    """One column of the results table."""

    key: str
    label: str
    family: str
    higher_is_better: bool
    description: str

    def value(self, metrics: dict[str, Any]) -> float | None:
        """This metric from a run's ``metrics_json`` (``None`` when absent or undefined)."""
        node: Any = metrics
        for part in self.key.split("."):
            if not isinstance(node, dict):
                return None
            node = node.get(part)
        if isinstance(node, bool) or not isinstance(node, int | float) or math.isnan(node):
            return None
        return float(node)


#: The table's columns, in order; ``family`` groups them for the rankings.
METRICS: tuple[Metric, ...] = (
    Metric("cross_correlation", "C", "cellwise", True, "Baron's cross correlation"),
    Metric("map_score_normalised", "NMS", "cellwise", True, "normalised map score"),
    Metric(
        "map_score_skill",
        "skill",
        "cellwise",
        True,
        "map-score skill 1 - S(I, G) / S(I, blank): 0 = no better than knowing nothing",
    ),
    Metric(
        "occupied_map_score_normalised",
        "NMS occ",
        "cellwise",
        True,
        "normalised occupied map score",
    ),
    Metric("path_analysis.false_negative_rate", "FN", "paths", False, "failed pairs / pairs"),
    Metric("path_analysis.false_positive_rate", "FP", "paths", False, "colliding edges / edges"),
    Metric(
        "path_analysis.false_positive_length_rate",
        "FP len",
        "paths",
        False,
        "colliding length / graph length",
    ),
    Metric(
        "path_analysis.breach_rate",
        "breach",
        "paths",
        False,
        "share of the map's traversable cells that are ideal walls or within the robot "
        "radius of one",
    ),
    Metric(
        "path_analysis.wall_crossing_rate",
        "walls crossed",
        "paths",
        False,
        "share of the ideal wall cells that the map makes traversable",
    ),
)

#: The localisation stage's columns (DESIGN section 12), shown when some run has them: the
#: error on the built map and the gap to the same robot localising on the ideal map.
LOCALISE_METRICS: tuple[Metric, ...] = (
    Metric(
        "localise.ate_position_m", "ATE", "localisation", False, "absolute trajectory error [m]"
    ),
    Metric(
        "localise.gap_ate_position_m",
        "ATE gap",
        "localisation",
        False,
        "ATE on the built map minus on the ideal map [m]",
    ),
    Metric(
        "localise.within_share",
        "within",
        "localisation",
        True,
        "share of time within 0.3 m and 10 degrees",
    ),
    Metric(
        "localise.gap_within_share",
        "within gap",
        "localisation",
        True,
        "time within tolerance on the built map minus on the ideal map",
    ),
)

#: The metrics each family's ranking averages over (DESIGN section 9).
FAMILIES: dict[str, tuple[str, ...]] = {
    "cellwise": ("C", "NMS"),
    "paths": ("FN", "FP", "breach"),
}
#: The localisation family, ranked when its columns are shown.
LOCALISE_FAMILY: dict[str, tuple[str, ...]] = {"localisation": ("ATE gap", "within gap")}

#: The pursuit stage's columns (DESIGN section 13), shown when some run has them: the
#: pursuer's figures on the built map and the gap to the same games on the ideal map.
PURSUIT_METRICS: tuple[Metric, ...] = (
    Metric("pursuit.tag_rate", "tag", "pursuit", True, "share of episodes tagged"),
    Metric(
        "pursuit.gap_tag_rate",
        "tag gap",
        "pursuit",
        True,
        "tag rate on the built map minus on the ideal map",
    ),
    Metric(
        "pursuit.median_time_to_tag_s",
        "tag time",
        "pursuit",
        False,
        "Kaplan-Meier median time to tag [s]",
    ),
    Metric(
        "pursuit.gap_restricted_mean_time_to_tag_s",
        "time gap",
        "pursuit",
        False,
        "mean time to tag (censored at the episode's end) on the built map minus on the "
        "ideal map [s]",
    ),
    Metric("pursuit.bumps_per_episode", "bumps", "pursuit", False, "bumps into walls per episode"),
)
#: The pursuit family, ranked when its columns are shown.
PURSUIT_FAMILY: dict[str, tuple[str, ...]] = {"pursuit": ("tag gap", "time gap")}

#: The later stages' columns and ranked families, by their key in a run's metrics (see
#: :mod:`mapbench.bench.stages`); a stage's are shown when some run has it.
STAGE_COLUMNS: dict[str, tuple[tuple[Metric, ...], dict[str, tuple[str, ...]]]] = {
    "localise": (LOCALISE_METRICS, LOCALISE_FAMILY),
    "pursuit": (PURSUIT_METRICS, PURSUIT_FAMILY),
}


def _columns(runs: list[Run]) -> tuple[tuple[Metric, ...], dict[str, tuple[str, ...]]]:
    """The table's metrics and ranked families for these runs: each later stage's only when
    some run has it."""
    metrics, families = METRICS, dict(FAMILIES)
    for key, (columns, family) in STAGE_COLUMNS.items():
        if any(isinstance(r.metrics.get(key), dict) for r in runs):
            metrics, families = metrics + columns, families | family
    return metrics, families


#: ``score`` keyword arguments that may be recorded in a run's metric settings.
_SCORE_SETTINGS = (
    "robot_radius_m",
    "detect_range_m",
    "min_branch_m",
    "unknown_traversable",
    "endpoint_tolerance_m",
    "known_only",
    "start",
    "align",
)

#: Row labels of the difficulty figures, with units.
_DIFFICULTY_LABELS = {
    "total_path_m": "total path [m]",
    "narrowest_passage_m": "narrowest passage [m]",
    "free_area_m2": "free area [m²]",
    "reachable_area_m2": "reachable area [m²]",
    "corner_angle_histogram": "corner angles",
}

_COLUMNS = (
    "run_id, world, paradigm, seed, localisation, config_json, status, error, metrics_json, "
    "version, git_rev, host, finished_at"
)


@dataclass(frozen=True)
class Run:
    """One row of the ``runs`` table, JSON columns decoded."""

    run_id: str
    world: str
    paradigm: str
    seed: int
    localisation: str
    config: dict[str, Any]
    status: str
    error: str
    metrics: dict[str, Any]
    version: str
    git_rev: str
    host: str
    finished_at: str

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @property
    def group(self) -> tuple[str, str]:
        return (self.paradigm, self.localisation)


def _json_object(text: str | None, path: Path, run_id: str, column: str) -> dict[str, Any]:
    if not text:
        return {}
    try:
        value = json.loads(text)
    except json.JSONDecodeError as e:
        raise FileFormatError(path, f"run {run_id}: not valid JSON ({e})", field=column) from None
    return value if isinstance(value, dict) else {}


def load_runs(db_path: str | Path) -> list[Run]:
    """Every run of a results database, sorted by world, paradigm, localisation and seed.

    Raises
    ------
    MapbenchError
        The file is missing or is not a results database.
    """
    path = Path(db_path)
    if not path.is_file():
        raise MapbenchError(f"{path}: no such results database")
    try:
        from mapbench.bench.store import connect_read_only

        con = connect_read_only(path)  # also in a folder this process cannot write
        try:
            rows = con.execute(f"SELECT {_COLUMNS} FROM runs").fetchall()
        finally:
            con.close()
    except sqlite3.DatabaseError as e:
        raise FileFormatError(path, f"not a mapbench results database ({e})") from None
    runs = []
    for r in rows:
        runs.append(
            Run(
                run_id=str(r[0]),
                world=str(r[1]),
                paradigm=str(r[2]),
                seed=int(r[3]),
                localisation=str(r[4]),
                config=_json_object(r[5], path, r[0], "config_json"),
                status=str(r[6]),
                error="" if r[7] is None else str(r[7]),
                metrics=_json_object(r[8], path, r[0], "metrics_json"),
                version=str(r[9] or ""),
                git_rev=str(r[10] or ""),
                host=str(r[11] or ""),
                finished_at=str(r[12] or ""),
            )
        )
    runs.sort(key=lambda r: (r.world, r.paradigm, r.localisation, r.seed, r.run_id))
    return runs


# --- statistics ---------------------------------------------------------------------------


def _mean_std(values: list[float]) -> tuple[float, float] | None:
    """Mean and sample standard deviation (0 for a single value); ``None`` when empty."""
    if not values:
        return None
    mean = sum(values) / len(values)
    if len(values) < 2:
        return mean, 0.0
    var = sum((v - mean) ** 2 for v in values) / (len(values) - 1)
    return mean, math.sqrt(var)


#: Decimals shown in the results tables.
_DIGITS = 3


def _table(
    runs: list[Run], groups: list[tuple[str, str]], metrics: tuple[Metric, ...] = METRICS
) -> list[dict[str, Any]]:
    """One row per (paradigm, localisation): the cells with mean, std, n; the best marks are
    set by :func:`_significance`."""
    rows = []
    for paradigm, loc in groups:
        mine = [r for r in runs if r.group == (paradigm, loc)]
        cells = []
        for m in metrics:
            vals = [v for r in mine if (v := m.value(r.metrics)) is not None]
            cells.append({"stats": _mean_std(vals), "n": len(vals), "best": False})
        rows.append({"paradigm": paradigm, "localisation": loc, "runs": len(mine), "cells": cells})
    for row in rows:
        for cell in row["cells"]:
            stats = cell.pop("stats")
            cell["text"] = _cell_text(stats, cell["n"], row["runs"])
            cell["mean"] = None if stats is None else stats[0]
    return rows


def _comparisons(
    runs: list[Run], localisation: str, metrics: tuple[Metric, ...] = METRICS
) -> dict[str, Any]:
    """Per metric label, the paired comparison of the paradigms run with ``localisation``
    (:func:`mapbench.stats.compare_groups`); runs pair by world and seed, so two paradigms'
    runs on the same log are compared."""
    from mapbench.stats import compare_groups

    mine = [r for r in runs if r.localisation == localisation]
    out = {}
    for m in metrics:
        values: dict[str, dict[tuple[str, int], float | None]] = {}
        for r in mine:
            values.setdefault(r.paradigm, {})[(r.world, r.seed)] = m.value(r.metrics)
        # The page shows the tests' verdicts, not the intervals.
        out[m.label] = compare_groups(values, higher_is_better=m.higher_is_better, interval=False)
    return out


def _significance(
    runs: list[Run],
    rows: list[dict[str, Any]],
    metrics: tuple[Metric, ...] = METRICS,
    families: dict[str, tuple[str, ...]] = FAMILIES,
) -> dict[str, Any]:
    """Marks a cell best only where its paradigm is significantly better than every other of
    the same localisation (Wilcoxon signed-rank over the paired runs, Holm over the pairs);
    returns what the page says of it: per localisation and metric the best or "tied", and the
    who-beats-whom matrices per metric family."""
    from mapbench.stats import ALPHA, min_seeds

    summary = []
    matrices = []
    for loc in sorted({row["localisation"] for row in rows}):
        comps = _comparisons(runs, loc, metrics)
        cells = []
        for j, m in enumerate(metrics):
            comp = comps[m.label]
            for row in rows:
                if row["localisation"] == loc and row["paradigm"] == comp.best:
                    row["cells"][j]["best"] = True
            if comp.best is not None:
                text = comp.best
            elif not comp.tests:
                text = "n/a"
            else:
                text = "tied (underpowered)" if comp.underpowered else "tied"
            cells.append(text)
        pairs = max((len(c.tests) for c in comps.values()), default=0)
        n = min((t.n for c in comps.values() for t in c.tests), default=0)
        summary.append(
            {
                "localisation": loc,
                "cells": cells,
                "pairs": pairs,
                "n": n,
                "needed": min_seeds(pairs) if pairs else 0,
            }
        )
        names = sorted({row["paradigm"] for row in rows if row["localisation"] == loc})
        for family, labels in families.items():
            grid = [
                [
                    ""
                    if a == b
                    else f"{sum(comps[label].beats(a, b) for label in labels)}/{len(labels)}"
                    for b in names
                ]
                for a in names
            ]
            matrices.append(
                {
                    "family": family,
                    "localisation": loc,
                    "metrics": list(labels),
                    "names": names,
                    "grid": grid,
                }
            )
    return {"alpha": ALPHA, "summary": summary, "matrices": matrices}


def _cell_text(stats: tuple[float, float] | None, n: int, runs: int) -> str:
    """``mean ± std``, with the runs for which the figure is undefined counted beside it."""
    if stats is None:
        return "n/a"
    text = f"{stats[0]:.{_DIGITS}f} ± {stats[1]:.{_DIGITS}f}"
    return text if n == runs else f"{text} ({runs - n} n/a)"


def _baseline_rows(
    ideal: Any, run: Run, metrics: tuple[Metric, ...] = METRICS
) -> list[dict[str, Any]]:
    # ``ideal``: the ideal map or its analysis (``_Analyses``).
    """The trivial maps of :func:`mapbench.metrics.baselines`, scored with ``run``'s settings,
    as rows of a world's table (never marked best)."""
    from mapbench.metrics import BASELINES, baselines

    rows = []
    for name, result in baselines(ideal, **_score_kwargs(run)).items():
        d = result.to_dict()
        cells = []
        for m in metrics:
            v = m.value(d)
            text = "n/a" if v is None else f"{v:.{_DIGITS}f}"
            cells.append({"text": text, "n": int(v is not None), "best": False, "mean": v})
        rows.append(
            {
                "paradigm": f"baseline: {name.replace('_', ' ')}",
                "title": BASELINES[name],
                "localisation": "",
                "runs": "",
                "cells": cells,
            }
        )
    return rows


def _rankings(
    rows: list[dict[str, Any]],
    metrics: tuple[Metric, ...] = METRICS,
    families: dict[str, tuple[str, ...]] = FAMILIES,
) -> list[dict[str, Any]]:
    """Per family: the rows ordered by their mean rank over the family's metrics (rank 1 the
    best; ties share the better rank; a metric a row lacks counts as last)."""
    index = {m.label: j for j, m in enumerate(metrics)}
    out = []
    for family, labels in families.items():
        entries = []
        for row in rows:
            ranks = []
            for label in labels:
                j = index[label]
                sign = 1.0 if metrics[j].higher_is_better else -1.0
                mine = row["cells"][j]["mean"]
                if mine is None:
                    ranks.append(len(rows))
                    continue
                better = sum(
                    1
                    for other in rows
                    if other["cells"][j]["mean"] is not None
                    and sign * other["cells"][j]["mean"] > sign * mine
                )
                ranks.append(better + 1)
            entries.append(
                {
                    "paradigm": row["paradigm"],
                    "localisation": row["localisation"],
                    "ranks": ranks,
                    "mean_rank": sum(ranks) / len(ranks),
                }
            )
        entries.sort(key=lambda e: (e["mean_rank"], e["paradigm"], e["localisation"]))
        for place, e in enumerate(entries, start=1):
            e["place"] = place
        out.append({"family": family, "metrics": list(labels), "entries": entries})
    return out


# --- figures ------------------------------------------------------------------------------


def _save(fig: Figure, path: Path) -> None:
    fig.savefig(path, dpi=90)
    fig.clear()


def _world_map_path(root: Path, run: Run) -> Path:
    res = run.config.get("resolution_m")
    if not isinstance(res, int | float) or isinstance(res, bool):
        raise MapbenchError(f"run {run.run_id}: config_json has no resolution_m")
    from mapbench.bench.runner import ideal_path

    return ideal_path(root, run.world, float(res))


def _score_kwargs(run: Run) -> dict[str, Any]:
    settings = run.config.get("metrics") or run.metrics.get("settings") or {}
    kwargs = {k: settings[k] for k in _SCORE_SETTINGS if settings.get(k) is not None}
    if "start" in kwargs:
        kwargs["start"] = tuple(kwargs["start"])
    return kwargs


def _ideal_figure(ideal: Any, run: Run, path: Path) -> list[tuple[str, str]]:
    """Draws the ideal map with its Voronoi graph; returns the difficulty figures as rows."""
    from mapbench.metrics import MetricWarning, environment_difficulty
    from mapbench.report.figures import plot_graph, plot_map

    kwargs = _score_kwargs(run)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MetricWarning)
        d = environment_difficulty(
            ideal,
            **{k: kwargs[k] for k in ("robot_radius_m", "min_branch_m") if k in kwargs},
        )
    fig = Figure(figsize=(6, 5), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    plot_map(ax, ideal, title="ideal map with its Voronoi graph")
    plot_graph(ax, d.graph)
    _save(fig, path)
    figures = d.to_dict()
    bins = figures.pop("corner_angle_bins_deg")
    rows = []
    for key, value in figures.items():
        if isinstance(value, float):
            text = "n/a" if math.isnan(value) else f"{value:.2f}"
        elif isinstance(value, dict):
            text = ", ".join(f"{v} {k}" for k, v in value.items())
        elif isinstance(value, list):
            text = ", ".join(
                f"{lo}-{hi}°: {n}" for lo, hi, n in zip(bins[:-1], bins[1:], value, strict=True)
            )
        else:
            text = str(value)
        rows.append((_DIFFICULTY_LABELS.get(key, key.replace("_", " ")), text))
    return rows


def _run_figure(analysis: Any, run: Run, generated: Any, path: Path) -> str:
    """Draws the path analysis of one run's map, scored against the ideal map's ``analysis``
    (``_Analyses``); returns a one-line summary."""
    from mapbench.metrics import MetricWarning, score
    from mapbench.report.figures import plot_path_analysis

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MetricWarning)
        result = score(analysis, generated, **_score_kwargs(run))
    fig = Figure(figsize=(6, 5), layout="constrained")
    FigureCanvasAgg(fig)
    plot_path_analysis(fig.subplots(), analysis.ideal, result)
    _save(fig, path)
    pa = result.path_analysis
    breach = "n/a" if math.isnan(pa.breach_rate) else f"{pa.breach_rate:.1%}"
    return (
        f"{pa.failed_pair_count} of {pa.pairs} pairs failed, "
        f"{len(pa.colliding_edges)} of {pa.edges} edges collide, "
        f"{breach} of the traversable cells breach the ideal walls"
    )


def _world_baselines(
    analyses: _Analyses, runs: list[Run], metrics: tuple[Metric, ...] = METRICS
) -> list[dict[str, Any]]:
    """The baseline rows of one world's table, scored with the settings of its first run (none
    when its ideal map cannot be read: the world's section says why)."""
    try:
        analysis = analyses.analysis(runs[0])
    except (MapbenchError, OSError):
        return []
    return _baseline_rows(analysis, runs[0], metrics)


class _Analyses:
    """The ideal maps of a report's worlds and their analyses (:func:`mapbench.metrics.prepare`),
    each read or worked out once per world and metric settings: the world's baselines and the
    figure of every run are scored against it (the same scores as against the map itself, as
    in a suite's runs), instead of analysing the ideal map anew for each."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self._maps: dict[Path, Any] = {}
        self._analyses: dict[tuple[Path, str], Any] = {}

    def ideal(self, run: Run) -> Any:
        """The ideal map of ``run``'s world (MapbenchError or OSError when it cannot be read)."""
        from mapbench.mapfiles import read_map

        path = _world_map_path(self.root, run)
        if path not in self._maps:
            self._maps[path] = read_map(path)
        return self._maps[path]

    def analysis(self, run: Run) -> Any:
        """The analysis of ``run``'s ideal map for its metric settings."""
        from mapbench.metrics.prepared import IDEAL_SETTINGS, prepare

        ideal = self.ideal(run)
        given = {k: v for k, v in _score_kwargs(run).items() if k in IDEAL_SETTINGS}
        key = (_world_map_path(self.root, run), json.dumps(given, sort_keys=True))
        if key not in self._analyses:
            self._analyses[key] = prepare(ideal, **given)
        return self._analyses[key]


#: The metrics a sweep figure draws against each swept setting, by label.
_SWEEP_METRICS = ("skill", "FN", "FP", "breach")


def _sweep_label(value: Any) -> str:
    return json.dumps(value) if isinstance(value, (list, dict)) else str(value)


def _sweeps(runs: list[Run], out: Path) -> list[dict[str, Any]]:
    """One figure per swept setting (the runs' ``config["sweep"]``): each metric of
    :data:`_SWEEP_METRICS` against the setting's values, one line per paradigm and
    localisation, the mean over the runs of each value (all worlds, seeds and other swept
    settings) with a band of one standard deviation."""
    swept = [r for r in runs if r.ok and isinstance(r.config.get("sweep"), dict)]
    keys = sorted({k for r in swept for k in r.config["sweep"]})
    metrics = [m for m in METRICS if m.label in _SWEEP_METRICS]
    figures = []
    for ki, key in enumerate(keys):
        labels: list[str] = []
        for r in swept:
            if key in r.config["sweep"]:
                text = _sweep_label(r.config["sweep"][key])
                if text not in labels:
                    labels.append(text)
        fig = Figure(figsize=(3.2 * len(metrics), 3.2), layout="constrained")
        FigureCanvasAgg(fig)
        axes = fig.subplots(1, len(metrics), squeeze=False)[0]
        groups = sorted({r.group for r in swept})
        for ax, m in zip(axes, metrics, strict=True):
            for paradigm, loc in groups:
                means, lows, highs = [], [], []
                for label in labels:
                    vals = [
                        v
                        for r in swept
                        if r.group == (paradigm, loc)
                        and _sweep_label(r.config["sweep"].get(key)) == label
                        and (v := m.value(r.metrics)) is not None
                    ]
                    stats = _mean_std(vals)
                    mean, std = stats if stats is not None else (math.nan, math.nan)
                    means.append(mean)
                    lows.append(mean - std)
                    highs.append(mean + std)
                xs = list(range(len(labels)))
                (line,) = ax.plot(xs, means, marker="o", ms=3, label=f"{paradigm} ({loc})")
                ax.fill_between(xs, lows, highs, color=line.get_color(), alpha=0.12)
            ax.set_xticks(range(len(labels)), labels, rotation=20, fontsize=7)
            ax.set_title(f"{m.label} {'↑' if m.higher_is_better else '↓'}", fontsize=10)
            ax.grid(alpha=0.3)
        axes[-1].legend(fontsize=6, loc="best")
        fig.suptitle(f"against {key}", fontsize=10)
        name = f"sweep{ki}.png"
        _save(fig, out / name)
        figures.append({"key": key, "values": labels, "img": name})
    return figures


def _figure_run(runs: list[Run]) -> Run:
    """The run whose map represents a paradigm in a world: true pose if present, first seed."""
    return min(runs, key=lambda r: (r.localisation != "true", r.seed, r.localisation, r.run_id))


def _world_section(
    root: Path, out: Path, wi: int, world: str, here: list[Run], analyses: _Analyses
) -> dict[str, Any]:
    """The figures of world ``wi`` (its ok runs ``here``), written to ``out``, and the
    section of the page that shows them."""
    from mapbench.mapfiles import read_map

    section: dict[str, Any] = {
        "name": world,
        "ideal_img": None,
        "difficulty": [],
        "note": None,
        "maps": [],
        "localise": None,
        "pursuit_img": None,
    }
    try:
        ideal = analyses.ideal(here[0])
    except (MapbenchError, OSError) as e:
        section["note"] = f"no ideal map: {e}"
        return section
    name = f"world{wi}-ideal.png"
    section["difficulty"] = _ideal_figure(ideal, here[0], out / name)
    section["ideal_img"] = name
    for pi, paradigm in enumerate(sorted({r.paradigm for r in here})):
        run = _figure_run([r for r in here if r.paradigm == paradigm])
        entry: dict[str, Any] = {
            "paradigm": paradigm,
            "localisation": run.localisation,
            "seed": run.seed,
            "run_id": run.run_id,
            "img": None,
            "summary": "",
        }
        section["maps"].append(entry)
        try:
            generated = read_map(root / "runs" / run.run_id / "map.npz")
        except (MapbenchError, OSError) as e:
            entry["summary"] = f"no map: {e}"
            continue
        name = f"world{wi}-paradigm{pi}.png"
        entry["summary"] = _run_figure(analyses.analysis(run), run, generated, out / name)
        entry["img"] = name
    section["localise"] = world_localisation(root, here, out / f"world{wi}-localise.png")
    section["pursuit_img"] = _pursuit_figure(here, out / f"world{wi}-pursuit.png")
    return section


def _world_part(
    root: Path,
    out: Path,
    ok: list[Run],
    wi: int,
    world: str,
    analyses: _Analyses,
    columns: tuple[Any, Any],
) -> dict[str, Any]:
    """Everything of world ``wi`` of the page: its table (rows, tests, baselines) and its
    section of figures (written to ``out``); ``columns`` is :func:`_columns` of ``ok``."""
    metrics, families = columns
    mine = [r for r in ok if r.world == world]
    entry: dict[str, Any] = {
        "name": world,
        "rows": _table(mine, sorted({r.group for r in mine}), metrics),
    }
    entry["significance"] = _significance(mine, entry["rows"], metrics, families)
    entry["baselines"] = _world_baselines(analyses, mine, metrics)
    return {"entry": entry, "section": _world_section(root, out, wi, world, mine, analyses)}


#: The helper's first lines: take the parent's ``sys.path`` (which may be what finds mapbench
#: itself), then work out the worlds it is sent.
_HELPER = """\
import sys
from multiprocessing.connection import Connection
conn = Connection(int(sys.argv[1]))
sys.path[:] = conn.recv()
from mapbench.report.page import _serve_worlds
_serve_worlds(conn)
"""


def _serve_worlds(conn: Any) -> None:
    """The helper's work (after :data:`_HELPER`): ``(db, out, indices, warning filters)`` in,
    the parts of those worlds out (or the exception that stopped it)."""
    db, out, indices, filters = conn.recv()
    warnings.filters[:] = filters  # the caller's, so a warning it turns into an error does so here
    try:
        ok = [r for r in load_runs(Path(db)) if r.ok]
        worlds = sorted({r.world for r in ok})
        analyses = _Analyses(Path(db).parent)
        columns = _columns(ok)
        parts = [
            _world_part(Path(db).parent, Path(out), ok, i, worlds[i], analyses, columns)
            for i in indices
        ]
        conn.send(("ok", parts))
    except Exception as e:  # handed to the parent, which raises it
        conn.send(("error", e))


def _helpers(worlds: int) -> int:
    """How many helper processes draw worlds beside this one: one when two cores are free to
    this process and there are two worlds or more, else none."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cores = os.cpu_count() or 1
    return 1 if cores >= 2 and worlds >= 2 else 0


def _world_parts(
    db: Path, out: Path, ok: list[Run], analyses: _Analyses, columns: tuple[Any, Any]
) -> list[dict[str, Any]]:
    """:func:`_world_part` of every world in order. With two cores, a helper process (a fresh
    interpreter: nothing of the caller's ``__main__`` runs in it) draws every other world
    while this one draws the rest; the figures and the page are the same either way. An
    error in the helper's work is raised here; a helper that ends without answering (it could
    not start, say) leaves its worlds to this process, with a RuntimeWarning."""
    worlds = sorted({r.world for r in ok})
    root = db.parent
    if not _helpers(len(worlds)):
        return [_world_part(root, out, ok, i, w, analyses, columns) for i, w in enumerate(worlds)]
    theirs = list(range(1, len(worlds), 2))
    parent_end, child_end = socket.socketpair()
    try:
        proc = subprocess.Popen(
            [sys.executable, "-c", _HELPER, str(child_end.fileno())],
            pass_fds=(child_end.fileno(),),
            stdin=subprocess.DEVNULL,
        )
    finally:
        child_end.close()
    conn = Connection(parent_end.detach())
    mine: dict[int, dict[str, Any]] = {}
    try:
        try:
            conn.send(list(sys.path))
            conn.send((str(db), str(out), theirs, list(warnings.filters)))
        except OSError:
            pass  # it has already ended: found below
        for i in range(0, len(worlds), 2):
            mine[i] = _world_part(root, out, ok, i, worlds[i], analyses, columns)
        try:
            status, answer = conn.recv()
        except (EOFError, OSError):
            proc.wait()
            warnings.warn(
                f"the report's helper process ended (exit status {proc.returncode}) before "
                "drawing its worlds; drawing them here",
                RuntimeWarning,
                stacklevel=3,
            )
            status, answer = (
                "ok",
                [_world_part(root, out, ok, i, worlds[i], analyses, columns) for i in theirs],
            )
        if status != "ok":
            raise answer
        mine.update(zip(theirs, answer, strict=True))
    except BaseException:
        proc.kill()  # its worlds are not wanted any more
        raise
    finally:
        conn.close()
        proc.wait()
    return [mine[i] for i in range(len(worlds))]


def _pooled_tags(runs: list[Run], prefix: str) -> tuple[int, int]:
    """Tagged and played episodes of ``runs``' pursuit stage, pooled (``prefix`` "" for the
    built map, "ideal_" for the ideal)."""
    k = n = 0
    for r in runs:
        m = r.metrics.get("pursuit")
        rate = m.get(f"{prefix}tag_rate") if isinstance(m, dict) else None
        count = m.get(f"{prefix}episodes") if isinstance(m, dict) else None
        if isinstance(rate, int | float) and isinstance(count, int) and count > 0:
            k, n = k + round(rate * count), n + count
    return k, n


def _pursuit_figure(runs: list[Run], path: Path) -> str | None:
    """The world's tag rate per paradigm and localisation (episodes pooled over seeds, Wilson
    95 % intervals) beside the ideal map's (each seed's ideal games counted once); None when
    no run played the pursuit stage."""
    from scipy import stats

    from mapbench.pursuit.figures import plot_tag_rates

    def wilson(k: int, n: int) -> tuple[float, float, float]:
        ci = stats.binomtest(k, n).proportion_ci(0.95, method="wilson")
        return (k / n, float(ci.low), float(ci.high))

    groups = sorted({r.group for r in runs if isinstance(r.metrics.get("pursuit"), dict)})
    if not groups:
        return None
    labels, built = [], []
    for g in groups:
        k, n = _pooled_tags([r for r in runs if r.group == g], "")
        if n:
            labels.append(f"{g[0]} ({g[1]})")
            built.append(wilson(k, n))
    by_seed = {r.seed: r for r in runs if isinstance(r.metrics.get("pursuit"), dict)}
    k, n = _pooled_tags(list(by_seed.values()), "ideal_")
    fig = Figure(figsize=(6.5, 0.45 * len(labels) + 1.4), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    plot_tag_rates(ax, labels, built, wilson(k, n) if n else None)
    ax.set_title("pursuit: tag rate per paradigm", fontsize="small")
    _save(fig, path)
    return path.name


# --- the page -----------------------------------------------------------------------------


def _distinct(values: list[str]) -> str:
    found = sorted({v for v in values if v})
    return ", ".join(found) if found else "unknown"


def _finished_range(runs: list[Run]) -> str:
    times = sorted(r.finished_at for r in runs if r.finished_at)
    if not times:
        return "unknown"
    return times[0] if times[0] == times[-1] else f"{times[0]} to {times[-1]}"


def _environment() -> jinja2.Environment:
    return jinja2.Environment(
        loader=jinja2.PackageLoader("mapbench.report", "templates"),
        autoescape=True,
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
    )


#: The tables of a run's resolved config that describe how it was simulated and scored.
_SETTING_TABLES = ("sim", "robot", "sonar", "metrics")


def _settings(runs: list[Run]) -> list[dict[str, str]]:
    """Every setting of the runs' resolved configs (``resolution_m`` and the keys of
    :data:`_SETTING_TABLES`, dotted), with its distinct values: what the suite simulated and
    how it scored, so a reader of the page need not open the database."""
    values: dict[str, set[str]] = {}

    def add(key: str, value: Any) -> None:
        text = json.dumps(value, sort_keys=True) if isinstance(value, (list, dict)) else value
        values.setdefault(key, set()).add("none" if text is None else str(text))

    for r in runs:
        if "resolution_m" in r.config:
            add("resolution_m", r.config["resolution_m"])
        for table in _SETTING_TABLES:
            settings = r.config.get(table)
            if isinstance(settings, dict):
                for k, v in settings.items():
                    add(f"{table}.{k}", v)

    def order(text: str) -> tuple[int, float, str]:
        try:
            return (0, float(text), text)
        except ValueError:
            return (1, 0.0, text)

    return [
        {"key": k, "values": ", ".join(sorted(v, key=order))} for k, v in sorted(values.items())
    ]


def write_report(db_path: str | Path, out_dir: str | Path) -> Path:
    """Writes the HTML report of a results database; returns the path of ``index.html``.

    Parameters
    ----------
    db_path : str or Path
        The results database (SQLite, table ``runs``), with ``runs/<run_id>/map.npz`` and
        ``worlds/<world>-<resolution>.npz`` beside it.
    out_dir : str or Path
        Created when missing; gets ``index.html`` and the PNG figures it shows.

    Returns
    -------
    Path
        ``out_dir / "index.html"``.
    """
    db = Path(db_path)
    runs = load_runs(db)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    ok = [r for r in runs if r.ok]
    analyses = _Analyses(db.parent)
    metrics, families = _columns(ok)
    groups = sorted({r.group for r in ok})
    parts = _world_parts(db, out, ok, analyses, (metrics, families))
    per_world = [p["entry"] for p in parts]
    rows = _table(ok, groups, metrics)
    significance = _significance(ok, rows, metrics, families)
    page = (
        _environment()
        .get_template("report.html.j2")
        .render(
            db_name=db.name,
            runs_ok=len(ok),
            runs_failed=len(runs) - len(ok),
            versions=_distinct([r.version for r in runs]),
            git_revs=_distinct([r.git_rev for r in runs]),
            hosts=_distinct([r.host for r in runs]),
            finished=_finished_range(runs),
            worlds_count=len({r.world for r in runs}),
            seeds=sorted({r.seed for r in runs}),
            metrics=metrics,
            rows=rows,
            significance=significance,
            per_world=per_world,
            rankings=_rankings(rows, metrics, families),
            worlds=[p["section"] for p in parts],
            sweeps=_sweeps(runs, out),
            failed=[r for r in runs if not r.ok],
            settings=_settings(runs),
        )
    )
    index = out / "index.html"
    index.write_text(page, encoding="utf-8")
    return index


# --- command line -------------------------------------------------------------------------


def cmd_report(args: argparse.Namespace) -> int:
    """``mapbench report RESULTS.sqlite -o DIR``."""
    out = args.output if args.output is not None else Path(args.results).parent / "report"
    index = write_report(args.results, out)
    print(f"wrote {index}")
    return 0


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Adds the ``report`` subcommand to a ``parser.add_subparsers()`` object."""
    p = subparsers.add_parser("report", help="write the HTML report of a results database")
    p.add_argument("results", type=Path, metavar="RESULTS.sqlite", help="the results database")
    p.add_argument(
        "-o",
        "--output",
        type=Path,
        metavar="DIR",
        help="output folder (default: report/ beside the database)",
    )
    p.set_defaults(func=cmd_report)
    return p
