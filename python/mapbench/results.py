"""Results databases as data frames.

>>> import mapbench.results  # doctest: +SKIP
>>> df = mapbench.results.load("mapbench-out/results.sqlite")  # doctest: +SKIP
>>> df.groupby(["world", "paradigm"])["false_negative_rate"].mean()  # doctest: +SKIP
"""

from __future__ import annotations

import os
from typing import Any

from mapbench.errors import MapbenchError

__all__ = ["load"]


def load(path: str | os.PathLike[str]) -> Any:
    """The runs of a results database (``results.sqlite``, or the folder holding it) as a
    :class:`pandas.DataFrame`: one row per run, sorted by run id, with the run's columns
    (``run_id``, ``world``, ``paradigm``, ``seed``, ``localisation``, ``status``, ``error``,
    ``version``, ``git_rev``, ``host``, ``finished_at``), every scalar metric as a column
    (the path analysis' under their own names, e.g. ``false_negative_rate``; NaN for failed
    runs), the stage timings as ``simulate_s``, ``build_s``, ``score_s`` and the resolved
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
