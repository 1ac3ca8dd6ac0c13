"""Figures of the pursuit stage: an episode's paths on the map with belief snapshots, and
the tag rate per paradigm of a world.

Plot functions draw into a given ``Axes`` and never call ``plt.show()``; the figure builders
make their figures without pyplot, so nothing here needs a display.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from mapbench.errors import MapbenchError
from mapbench.report.figures import plot_map

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from mapbench.grid import OccupancyGrid
    from mapbench.pursuit.game import Trace

__all__ = ["animate_trace", "plot_belief", "plot_tag_rates", "plot_trace", "trace_figure"]


def _extent(trace: Trace) -> tuple[float, float, float, float]:
    g = trace.game_spec
    return (g.origin_x_m, g.origin_x_m + g.width_m, g.origin_y_m, g.origin_y_m + g.height_m)


def plot_trace(ax: Axes, grid: OccupancyGrid, trace: Trace, *, title: str | None = None) -> None:
    """Draws the map and both paths (the pursuer's, the evader's), with the starts, the
    points where the pursuer saw the evader and the end."""
    plot_map(ax, grid, title=title)
    p, e = trace.pursuer_xy, trace.evader_xy
    ax.plot(p[:, 0], p[:, 1], color="tab:red", lw=1.0, label="pursuer")
    ax.plot(e[:, 0], e[:, 1], color="tab:blue", lw=1.0, label="evader")
    ax.scatter(p[trace.seen, 0], p[trace.seen, 1], s=4, color="tab:orange", label="in sight")
    ax.scatter(*p[0], marker="o", color="tab:red", zorder=3)
    ax.scatter(*e[0], marker="o", color="tab:blue", zorder=3)
    end = "x" if trace.tagged else "s"
    ax.scatter(
        *p[-1], marker=end, s=50, color="black", zorder=3, label="tag" if trace.tagged else "end"
    )
    ax.legend(loc="upper right", fontsize="x-small")


def plot_belief(ax: Axes, trace: Trace, index: int) -> None:
    """Draws belief snapshot ``index`` of ``trace`` over the game grid and the agents then."""
    t, b = trace.snapshots[index]
    ax.imshow(b, origin="lower", extent=_extent(trace), cmap="magma", interpolation="nearest")
    k = min(t, len(trace.pursuer_xy) - 1)
    ax.scatter(*trace.pursuer_xy[k], color="tab:red", s=15)
    ax.scatter(*trace.evader_xy[k], color="tab:cyan", s=15)
    ax.set_title(f"belief at {t} steps", fontsize="small")
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])


def trace_figure(
    grid: OccupancyGrid, trace: Trace, path: str | os.PathLike[str] | None = None
) -> Figure:
    """The episode on its map beside its belief snapshots and the entropy over time; written
    to ``path`` when given."""
    fig = Figure(figsize=(14, 6), layout="constrained")
    FigureCanvasAgg(fig)
    sub = fig.subfigures(1, 2, width_ratios=[1.3, 1])
    plot_trace(sub[0].subplots(), grid, trace, title="pursuit episode on the map")
    n = len(trace.snapshots)
    cols = max(1, min(n, 2))
    axes = sub[1].subplots(((n + cols - 1) // cols) + 1, cols, squeeze=False)
    for i in range(n):
        plot_belief(axes[i // cols][i % cols], trace, i)
    for ax in axes[-1][1:]:
        ax.set_visible(False)
    ax = axes[-1][0]
    ax.plot(np.arange(len(trace.entropy_bits)) * trace.dt_s, trace.entropy_bits)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("entropy [bits]")
    for r in range(len(axes) - 1):
        for c in range(cols):
            if r * cols + c >= n:
                axes[r][c].set_visible(False)
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig


def animate_trace(
    grid: OccupancyGrid, trace: Trace, path: str | os.PathLike[str], *, frames: int = 60
) -> None:
    """Writes an animated GIF of the episode (Pillow): the map, both paths so far and the
    agents, ``frames`` frames evenly over the episode."""
    from PIL import Image

    fig = Figure(figsize=(6, 5), layout="constrained")
    canvas = FigureCanvasAgg(fig)
    ax = fig.subplots()
    plot_map(ax, grid, title="pursuit episode")
    p, e = trace.pursuer_xy, trace.evader_xy
    (lp,) = ax.plot([], [], color="tab:red", lw=1.0)
    (le,) = ax.plot([], [], color="tab:blue", lw=1.0)
    images = []
    for k in np.linspace(0, len(p) - 1, max(2, frames)).round().astype(int):
        lp.set_data(p[: k + 1, 0], p[: k + 1, 1])
        le.set_data(e[: k + 1, 0], e[: k + 1, 1])
        canvas.draw()
        images.append(Image.fromarray(np.asarray(canvas.buffer_rgba())).convert("P"))
    images[0].save(Path(path), save_all=True, append_images=images[1:], duration=100, loop=0)


def plot_tag_rates(
    ax: Axes,
    paradigms: Sequence[str],
    built: Sequence[tuple[float, float, float]],
    ideal: tuple[float, float, float] | None = None,
) -> None:
    """Draws one bar per paradigm: its tag rate with its interval (``(rate, low, high)``),
    and the ideal map's as a dashed line with its band."""
    if len(paradigms) != len(built):
        raise MapbenchError("one (rate, low, high) per paradigm")
    y = np.arange(len(paradigms))
    r = np.array([b[0] for b in built], dtype=float)
    err = np.abs(np.array([[b[0] - b[1], b[2] - b[0]] for b in built], dtype=float).T)
    ax.barh(y, r, xerr=err, color="tab:green", alpha=0.8, capsize=3)
    if ideal is not None:
        ax.axvline(ideal[0], color="black", ls="--", lw=1.0, label="ideal map")
        ax.axvspan(ideal[1], ideal[2], color="black", alpha=0.08)
        ax.legend(fontsize="small", loc="lower right")
    ax.set_yticks(y, list(paradigms))
    ax.set_xlim(0, 1)
    ax.set_xlabel("tag rate")
