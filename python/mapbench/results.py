"""Results databases as data frames.

>>> import mapbench.results  # doctest: +SKIP
>>> df = mapbench.results.load("mapbench-out/results.sqlite")  # doctest: +SKIP
>>> df.groupby(["world", "paradigm"])["false_negative_rate"].mean()  # doctest: +SKIP
"""

from __future__ import annotations

import os
from typing import Any

from mapbench.errors import MapbenchError

__all__ = ["compare", "load"]


def load(path: str | os.PathLike[str]) -> Any:
    """The runs of a results database (``results.sqlite``, or the folder holding it) as a
    :class:`pandas.DataFrame`: one row per run, sorted by run id, with the run's columns
    (``run_id``, ``world``, ``paradigm``, ``seed``, ``localisation``, ``status``, ``error``,
    ``version``, ``git_rev``, ``host``, ``finished_at``), every scalar metric as a column
    (the path analysis' under their own names, e.g. ``false_negative_rate``; NaN for failed
    runs), the stage timings as ``simulate_s``, ``build_s``, ``prepare_s`` (the ideal map's
    analysis: read from its cache, or computed once per world), ``score_s`` and the resolved
    configuration as ``config`` (a dict).

    Raises
    ------
    MapbenchError
        When pandas is not installed, or the file is not a results database.
    """
    try:
        import pandas as pd
    except ImportError:
        raise MapbenchError(
            "mapbench.results.load needs pandas (pip install pandas); "
            "`mapbench results FILE --csv out.csv` works without it"
        ) from None
    import json

    from mapbench.bench.store import Store, flat_row, rows

    conn = Store.open_existing(path)
    try:
        runs = rows(conn)
    finally:
        conn.close()
    recs = []
    for r in runs:
        rec = flat_row(r)
        rec["config"] = json.loads(r["config_json"])
        recs.append(rec)
    return pd.DataFrame.from_records(recs)


def compare(
    df: Any,
    metric: str,
    *,
    higher_is_better: bool | None = None,
    alpha: float = 0.05,
    n_boot: int = 2000,
    seed: int = 0,
) -> Any:
    """Paired significance tests between the paradigms of a results frame, on one metric.

    For each world and localisation, every pair of paradigms is compared over the seeds they
    share (two runs with the same world, seed and localisation read the same simulated log):
    the Wilcoxon signed-rank test on the per-seed differences, Holm-corrected over the pairs of
    that world and localisation, and a bootstrap 95 % interval of the mean difference (see
    :mod:`mapbench.stats`).

    Parameters
    ----------
    df : pandas.DataFrame
        As :func:`load` returns it (columns ``world``, ``localisation``, ``paradigm``,
        ``seed``, ``status`` and the metric); failed runs are left out.
    metric : str
        A metric column, e.g. ``"false_negative_rate"``.
    higher_is_better : bool, optional
        The metric's direction; known metrics need not say (rates are lower-is-better,
        correlations, normalised scores and skills higher-is-better).
    alpha, n_boot, seed
        As :func:`mapbench.stats.compare_groups`.

    Returns
    -------
    pandas.DataFrame
        One row per world, localisation and pair ``a``, ``b``: ``n``, ``mean_a``, ``mean_b``,
        ``mean_diff`` (a - b), ``ci_low``, ``ci_high``, ``p``, ``p_holm``, ``winner`` (None
        when tied), ``best`` (the paradigm significantly better than every other there, if
        any) and ``underpowered``.

    Raises
    ------
    MapbenchError
        An unknown metric column, or a direction that cannot be told.
    """
    import pandas as pd

    from mapbench.stats import compare_groups

    if metric not in df.columns:
        raise MapbenchError(f"no metric column {metric!r} in the results")
    if higher_is_better is None:
        if metric.endswith("_rate") or metric.endswith("_rates"):
            higher_is_better = False
        elif metric in ("cross_correlation",) or metric.endswith(("_normalised", "_skill")):
            higher_is_better = True
        else:
            raise MapbenchError(f"say whether a higher {metric} is better (higher_is_better=)")
    ok = df[df["status"] == "ok"]
    records = []
    for (world, loc), part in ok.groupby(["world", "localisation"], sort=True):
        values = {
            str(p): {
                int(s): (None if pd.isna(v) else float(v))
                for s, v in zip(g["seed"], g[metric], strict=True)
            }
            for p, g in part.groupby("paradigm", sort=True)
        }
        comp = compare_groups(
            values, higher_is_better=higher_is_better, alpha=alpha, n_boot=n_boot, seed=seed
        )
        for t in comp.tests:
            records.append(
                {
                    "world": world,
                    "localisation": loc,
                    **t.to_dict(),
                    "best": comp.best,
                    "underpowered": comp.underpowered,
                }
            )
    return pd.DataFrame.from_records(records)
