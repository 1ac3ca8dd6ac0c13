"""Figures of maps, Voronoi graphs and path analyses.

Plot functions draw into a given matplotlib ``Axes`` and never call ``plt.show()``; figure
builders return a ``matplotlib.figure.Figure`` made without pyplot, so nothing here needs a
display.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from mapbench.grid import OccupancyGrid
    from mapbench.kernels import VoronoiGraph
    from mapbench.metrics import ScoreResult

__all__ = [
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
