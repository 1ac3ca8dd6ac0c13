"""Figures of a localisation run: the map, the true path, the estimate and particle clouds.

Plot functions draw into a given ``Axes`` and never call ``plt.show()``; the figure builder
makes its figure without pyplot, so nothing here needs a display.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from mapbench.report.figures import plot_map

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from mapbench.grid import OccupancyGrid
    from mapbench.localise.mcl import Localisation

__all__ = [
    "localisation_figure",
    "plot_error_over_time",
    "plot_localisation",
    "plot_world_errors",
    "world_error_figure",
]

#: Errors below this are drawn at it on the figures' log scale [m].
ERROR_FLOOR_M = 0.01

#: Titles of the panels of :func:`world_error_figure`, by localisation of the maps.
_PANEL_TITLES = {"true": "maps built from true poses", "odometry": "maps built from odometry"}


def plot_localisation(
    ax: Axes, grid: OccupancyGrid, run: Localisation, *, title: str | None = None
) -> None:
    """Draws the map, the particle snapshots (coloured by time), the true path and the
    estimate."""
    plot_map(ax, grid, title=title)
    colours = ["tab:purple", "tab:cyan", "tab:olive", "tab:pink", "tab:brown", "tab:gray"]
    for k, snap in enumerate(run.snapshots):
        p = snap.particles
        ax.scatter(p[:, 0], p[:, 1], s=1.0, color=colours[k % len(colours)], alpha=0.4,
                   label=f"particles at {snap.time_s:.0f} s", rasterized=True)  # fmt: skip
    if run.true_poses is not None:
        ax.plot(run.true_poses[:, 0], run.true_poses[:, 1], color="tab:green", lw=1.0,
                label="true path")  # fmt: skip
    ax.plot(run.estimates[:, 0], run.estimates[:, 1], color="tab:red", lw=0.8, ls="--",
            label="estimate")  # fmt: skip
    ax.legend(loc="upper right", fontsize="x-small", markerscale=6)


def plot_error_over_time(ax: Axes, runs: dict[str, Localisation]) -> None:
    """Draws the position error of each named run against time."""
    for name, run in runs.items():
        if run.true_poses is None:
            continue
        err = np.hypot(*(run.estimates[:, :2] - run.true_poses[:, :2]).T)
        ax.plot(run.times_s - run.times_s[0], err, lw=0.8, label=name)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("position error [m]")
    ax.set_yscale("log")
    ax.legend(fontsize="small")


def localisation_figure(
    grid: OccupancyGrid,
    run: Localisation,
    path: str | os.PathLike[str] | None = None,
    *,
    ideal_run: Localisation | None = None,
) -> Figure:
    """The run on its map beside the position error over time (with the run on the ideal
    map, when given); written to ``path`` when given."""
    fig = Figure(figsize=(13, 5.5), layout="constrained")
    FigureCanvasAgg(fig)
    a, b = fig.subplots(1, 2, width_ratios=[1.6, 1])
    plot_localisation(a, grid, run, title=f"{run.mode} localisation on the map")
    plot_error_over_time(b, {"map": run, **({"ideal map": ideal_run} if ideal_run else {})})
    if path is not None:
        fig.savefig(path, dpi=120)
    return fig


def plot_world_errors(
    ax: Axes, series: dict[str, dict[str, np.ndarray]], *, title: str | None = None
) -> None:
    """Draws, against time, the position error of each paradigm's map (one line each, from
    :func:`mapbench.localise.bench.error_series`) and the ideal map's (dashed black, from the
    first series: runs that share the log and the filter seed share it), on a log scale with
    errors below :data:`ERROR_FLOOR_M` drawn at it."""
    for k, (name, s) in enumerate(series.items()):
        if k == 0:
            ax.plot(s["times_s"], np.maximum(s["ideal_error_m"], ERROR_FLOOR_M), color="black",
                    ls="--", lw=1.0, label="ideal map", zorder=3)  # fmt: skip
        ax.plot(s["times_s"], np.maximum(s["map_error_m"], ERROR_FLOOR_M), lw=0.8, label=name)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("position error [m]")
    ax.set_yscale("log")
    if title:
        ax.set_title(title, fontsize="medium")
    ax.legend(fontsize="x-small", loc="upper left")


def world_error_figure(
    series: dict[str, dict[str, dict[str, np.ndarray]]],
    path: str | os.PathLike[str] | None = None,
    *,
    title: str | None = None,
) -> Figure:
    """One world's localisation error over time: a panel per localisation of the maps
    (``"true"``, ``"odometry"``, in that order), each with a line per paradigm and the ideal
    map's (see :func:`plot_world_errors`); written to ``path`` when given.

    Parameters
    ----------
    series : dict
        ``{localisation: {paradigm: error series}}``, the series as
        :func:`mapbench.localise.bench.read_series` returns them.
    path : path-like, optional
    title : str, optional
        The figure's title.
    """
    order = sorted(series, key=lambda k: (list(_PANEL_TITLES).index(k) if k in _PANEL_TITLES
                                          else len(_PANEL_TITLES), k))  # fmt: skip
    fig = Figure(figsize=(6.5 * max(len(order), 1), 4.2), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, max(len(order), 1), squeeze=False)[0]
    for ax, loc in zip(axes, order, strict=False):
        plot_world_errors(ax, series[loc], title=_PANEL_TITLES.get(loc, loc))
    if title:
        fig.suptitle(title)
    if path is not None:
        fig.savefig(path, dpi=90)
    return fig
