"""Figures of maps, Voronoi graphs and path analyses.

Plot functions draw into a given matplotlib ``Axes`` and never call ``plt.show()``; figure
builders return a ``matplotlib.figure.Figure`` made without pyplot, so nothing here needs a
display. For notebooks, :func:`load_run` reads one run of a results database (its map, the
ideal map and the path analysis, scored again with the run's settings) and
:func:`draw_run_map`, :func:`draw_run_graph` and :func:`draw_run_overlay` draw it on an
``Axes`` of yours, returning the artists they add.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure

from mapbench.errors import MapbenchError

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.image import AxesImage

    from mapbench.grid import OccupancyGrid
    from mapbench.kernels import VoronoiGraph
    from mapbench.metrics import ScoreResult

__all__ = [
    "RunMaps",
    "draw_run_graph",
    "draw_run_map",
    "draw_run_overlay",
    "load_run",
    "metric_response_figure",
    "plot_graph",
    "plot_map",
    "plot_path_analysis",
    "save_score_figure",
    "score_figure",
]

#: Occupancy drawn as map_server does: free white, occupied black, unknown grey.
_GREYS = ListedColormap(np.linspace(1.0, 0.0, 256)[:, None].repeat(3, axis=1))


def _extent(grid: OccupancyGrid) -> tuple[float, float, float, float]:
    s = grid.spec
    return (s.origin_x_m, s.origin_x_m + s.width_m, s.origin_y_m, s.origin_y_m + s.height_m)


def plot_map(ax: Axes, grid: OccupancyGrid, *, title: str | None = None) -> None:
    """Draws an occupancy grid in world metres (row 0 at the bottom). Grids with a yaw are
    drawn in their own frame."""
    ax.imshow(
        grid.data,
        cmap=_GREYS,
        vmin=0.0,
        vmax=1.0,
        origin="lower",
        extent=_extent(grid),
        interpolation="nearest",
    )
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal")
    if title:
        ax.set_title(title)


def plot_graph(
    ax: Axes,
    graph: VoronoiGraph,
    *,
    color: str = "tab:blue",
    highlight: list[int] | None = None,
    highlight_color: str = "tab:orange",
) -> None:
    """Draws a Voronoi graph: edges as polylines, junctions as dots, dead ends as squares;
    edges listed in ``highlight`` in ``highlight_color``."""
    marked = set(highlight or ())
    lines = [graph.edge_xy(i) for i in range(graph.n_edges)]
    plain = [ln for i, ln in enumerate(lines) if i not in marked]
    hot = [ln for i, ln in enumerate(lines) if i in marked]
    ax.add_collection(LineCollection(plain, colors=color, linewidths=1.0))
    if hot:
        ax.add_collection(LineCollection(hot, colors=highlight_color, linewidths=2.0))
    xy = graph.node_xy
    kinds = np.array(graph.node_kinds)
    for kind, marker in (("junction", "o"), ("dead_end", "s"), ("loop", "D"), ("isolated", "x")):
        sel = kinds == kind
        if sel.any():
            ax.plot(xy[sel, 0], xy[sel, 1], marker, ms=3, color=color, ls="none", label=kind)


def plot_path_analysis(ax: Axes, ideal: OccupancyGrid, result: ScoreResult) -> None:
    """The generated map with the ideal Voronoi graph, failed pairs as red segments between
    their endpoints and colliding generated edges in orange."""
    pa = result.path_analysis
    gen = result.generated if result.generated is not None else ideal
    plot_map(ax, gen, title="generated: failed pairs (red), colliding edges (orange)")
    plot_graph(ax, pa.ideal_graph, color="tab:blue")
    plot_graph(ax, pa.generated_graph, color="tab:green", highlight=pa.colliding_edges)
    if len(pa.failed_pairs):
        x, y = ideal.spec.cell_to_world(pa.endpoints[:, 0], pa.endpoints[:, 1])
        segs = [[(x[a], y[a]), (x[b], y[b])] for a, b in pa.failed_pairs.tolist()]
        ax.add_collection(LineCollection(segs, colors="red", linewidths=0.8, alpha=0.6))


def score_figure(ideal: OccupancyGrid, result: ScoreResult) -> Figure:
    """Ideal map with its Voronoi graph beside the generated map with the path analysis."""
    fig = Figure(figsize=(12, 5.5), layout="constrained")
    FigureCanvasAgg(fig)
    left, right = fig.subplots(1, 2, sharex=True, sharey=True)
    plot_map(left, ideal, title="ideal with its Voronoi graph")
    plot_graph(left, result.path_analysis.ideal_graph)
    plot_path_analysis(right, ideal, result)
    d = result.to_dict()
    pa = d["path_analysis"]
    c = d["cross_correlation"]
    fig.suptitle(
        f"C = {'n/a' if c is None else f'{c:.3f}'}"
        f"   NMS = {result.map_score.normalised:.3f}"
        f"   FN = {pa['failed_pairs']}/{pa['pairs']}   FP = {pa['colliding_edges']}/{pa['edges']}"
    )
    return fig


def save_score_figure(
    ideal: OccupancyGrid, result: ScoreResult, path: str | os.PathLike[str]
) -> None:
    """Writes :func:`score_figure` to a PNG (or any format matplotlib knows by the suffix)."""
    score_figure(ideal, result).savefig(path, dpi=120)


def metric_response_figure(
    curves: dict[str, list[dict[str, float | None]]], *, title: str = ""
) -> Figure:
    """One panel per metric, one line per distortion: the metric against the severity (from
    :func:`mapbench.report.validation.metric_response`)."""
    from mapbench.report.validation import METRICS

    fig = Figure(figsize=(2.6 * len(METRICS), 3.6), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, len(METRICS))
    for ax, (key, label) in zip(axes, METRICS.items(), strict=True):
        for kind, rows in curves.items():
            xs = [r["severity"] for r in rows]
            ys = [np.nan if r[key] is None else r[key] for r in rows]
            ax.plot(xs, ys, marker="o", ms=3, label=kind)
        ax.set_title(label, fontsize=10)
        ax.set_xlabel("severity")
        ax.grid(alpha=0.3)
    axes[-1].legend(fontsize=7, loc="best")
    if title:
        fig.suptitle(title)
    return fig


# --- one run of a results database, for notebooks -------------------------------------------


@dataclass(frozen=True)
class RunMaps:
    """One finished run of a results database, ready to draw (:func:`load_run`).

    Attributes
    ----------
    run_id, world, paradigm, localisation : str
        The run's columns in the results database.
    seed : int
        The run's seed.
    ideal : OccupancyGrid
        The world's ideal map, as the run saved it.
    generated : OccupancyGrid
        The map the paradigm built, as the run saved it.
    result : ScoreResult
        :func:`mapbench.metrics.score` of ``generated`` against ``ideal`` with the run's
        metric settings: the same numbers as the run's row, with the graphs, failed pairs and
        colliding edges that the row does not keep.
    """

    run_id: str
    world: str
    paradigm: str
    localisation: str
    seed: int
    ideal: OccupancyGrid
    generated: OccupancyGrid
    result: ScoreResult


def load_run(results: str | os.PathLike[str], run_id: str) -> RunMaps:
    """Reads one run of a results database for drawing: the maps its folder keeps
    (``worlds/`` and ``runs/<run_id>/map.npz`` beside ``results.sqlite``) and their score.

    Parameters
    ----------
    results : str or path
        ``results.sqlite``, or the output folder holding it (``mapbench-out``).
    run_id : str
        A run id of that database (the ``run_id`` column of :func:`mapbench.results.load`).

    Returns
    -------
    RunMaps

    Raises
    ------
    MapbenchError
        The database is missing or not a results database, it has no run ``run_id``, the run
        did not finish (``failed``), or its maps are missing from the folder.
    """
    from mapbench.bench.runner import ideal_path
    from mapbench.mapfiles import read_map
    from mapbench.metrics import MetricWarning, score
    from mapbench.report.page import load_runs

    db = Path(results)
    if db.is_dir():
        db = db / "results.sqlite"
    found = [r for r in load_runs(db) if r.run_id == run_id]
    if not found:
        raise MapbenchError(f"{db}: no run {run_id!r}")
    run = found[0]
    if not run.ok:
        raise MapbenchError(f"{db}: run {run_id} did not finish ({run.status}: {run.error})")
    cfg = run.config
    root = db.parent
    try:
        ideal = read_map(ideal_path(root, cfg["world"], float(cfg["resolution_m"])))
        generated = read_map(root / "runs" / run_id / "map.npz")
    except KeyError as e:
        raise MapbenchError(f"{db}: run {run_id}: config_json has no {e.args[0]}") from None
    except (MapbenchError, OSError) as e:
        raise MapbenchError(f"{db}: run {run_id}: {e}") from None
    kwargs: dict[str, Any] = dict(cfg.get("metrics") or {})
    if kwargs.get("start") is not None:
        kwargs["start"] = tuple(kwargs["start"])
    with warnings.catch_warnings():
        # An undefined metric is NaN in the result, as in the row; the drawing does not need it.
        warnings.simplefilter("ignore", MetricWarning)
        result = score(ideal, generated, **kwargs)
    return RunMaps(
        run_id=run.run_id,
        world=run.world,
        paradigm=run.paradigm,
        localisation=run.localisation,
        seed=run.seed,
        ideal=ideal,
        generated=generated,
        result=result,
    )


def draw_run_map(
    ax: Axes, run: RunMaps, *, which: Literal["generated", "ideal"] = "generated"
) -> AxesImage:
    """Draws the run's generated (or ideal) map on ``ax`` in world metres, free white,
    occupied black, unknown grey, titled with the run; returns the image."""
    grid = _which(run, which)
    plot_map(ax, grid, title=f"{run.world}: {_label(run) if which == 'generated' else 'ideal'}")
    return ax.images[-1]


def draw_run_graph(
    ax: Axes,
    run: RunMaps,
    *,
    which: Literal["generated", "ideal"] = "generated",
    color: str = "tab:green",
) -> LineCollection:
    """Draws the Voronoi graph of the run's generated (or ideal) map on ``ax`` (edges as
    polylines, junctions as dots, dead ends as squares), over whatever ``ax`` shows already;
    returns the edges' collection (one segment chain per graph edge)."""
    _which(run, which)
    pa = run.result.path_analysis
    graph = pa.ideal_graph if which == "ideal" else pa.generated_graph
    before = len(ax.collections)
    plot_graph(ax, graph, color=color)
    return ax.collections[before]


def draw_run_overlay(ax: Axes, run: RunMaps) -> dict[str, LineCollection]:
    """Draws the run's path analysis on ``ax``: the generated map, the ideal Voronoi graph
    (blue), the generated one (green) with its colliding edges (false positives, orange), and
    each failed pair of endpoints (false negatives) as a red segment.

    Returns
    -------
    dict of str to LineCollection
        ``"ideal_graph"``, ``"generated_graph"``, ``"colliding_edges"`` and ``"failed_pairs"``
        (the last two are absent when there are none): one segment chain per edge, one
        segment per failed pair.
    """
    before = len(ax.collections)
    plot_path_analysis(ax, run.ideal, run.result)
    ax.set_title(f"{run.world}: {_label(run)}")
    added = ax.collections[before:]
    pa = run.result.path_analysis
    names = ["ideal_graph", "generated_graph"]
    if pa.colliding_edges:
        names.append("colliding_edges")
    if len(pa.failed_pairs):
        names.append("failed_pairs")
    return dict(zip(names, added, strict=True))


def _which(run: RunMaps, which: str) -> OccupancyGrid:
    if which == "generated":
        return run.generated
    if which == "ideal":
        return run.ideal
    raise ValueError(f"which must be 'generated' or 'ideal', got {which!r}")


def _label(run: RunMaps) -> str:
    return f"{run.paradigm}, {run.localisation} pose, seed {run.seed}"
