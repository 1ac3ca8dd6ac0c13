"""The report's figure of each world's localisation stage: the position error over time of the
robot localising on each paradigm's map, beside the same robot on the ideal map (issue 14;
DESIGN section 12). Drawn only for runs whose stage saved its error series
(``runs/RUN_ID/localise.npz``, :func:`mapbench.localise.bench.write_series`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from mapbench.errors import MapbenchError

__all__ = ["world_localisation"]


def world_localisation(root: Path, runs: list[Any], path: Path) -> dict[str, Any] | None:
    """Draws the error-over-time figure of one world's runs to ``path``, or returns ``None``
    when none of them has the localisation stage.

    The figure has a panel per localisation of the maps and a line per paradigm, each from the
    run of the world's first seed that has a series (the same seed for every line, so every
    line shares the fresh log and the filter seed, and the ideal map's line is theirs).

    Parameters
    ----------
    root : Path
        The results folder (``runs/RUN_ID/localise.npz`` inside).
    runs : list of mapbench.report.page.Run
        The world's successful runs.
    path : Path
        Where the PNG goes.

    Returns
    -------
    dict or None
        ``{"img": file name, "seed": the seed drawn, "missing": runs of that seed whose
        series could not be read, as "paradigm (localisation): reason"}``.
    """
    from mapbench.localise.bench import read_series
    from mapbench.localise.figures import world_error_figure

    staged = [r for r in runs if isinstance(r.metrics.get("localise"), dict)]
    if not staged:
        return None
    seed = min(r.seed for r in staged)
    series: dict[str, dict[str, Any]] = {}
    missing = []
    for r in sorted(staged, key=lambda r: (r.localisation, r.paradigm, r.run_id)):
        if r.seed != seed or r.paradigm in series.get(r.localisation, {}):
            continue
        try:
            s = read_series(root / "runs" / r.run_id / "localise.npz")
        except MapbenchError as e:
            missing.append(f"{r.paradigm} ({r.localisation}): {e}")
            continue
        series.setdefault(r.localisation, {})[r.paradigm] = s
    if not series:
        return {"img": None, "seed": seed, "missing": missing}
    fig = world_error_figure(series, path)
    fig.clear()
    return {"img": path.name, "seed": seed, "missing": missing}
