"""The ``run``, ``suite show`` and ``results`` subcommands (wired into :mod:`mapbench.cli`
by :func:`add_parsers`)."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

from mapbench.errors import MapbenchError

__all__ = ["TABLE_METRICS", "add_parsers", "cmd_results", "cmd_run", "cmd_suite_show", "table"]

#: The metrics of the summary table, as named by :func:`mapbench.bench.store.flat_metrics`.
TABLE_METRICS = (
    "cross_correlation",
    "map_score_normalised",
    "map_score_skill",
    "false_negative_rate",
    "false_positive_rate",
    "breach_rate",
)


def add_parsers(sub: Any) -> None:
    """Add ``run``, ``suite`` (with ``show``) and ``results`` to the subparsers ``sub``."""
    run = sub.add_parser("run", help="run a benchmark suite (default: the paper's experiment)")
    run.add_argument("suite", nargs="?", type=Path, help="suite file (TOML); default built in")
    run.add_argument(
        "-j", "--jobs", type=int, default=None, help="worker processes (default: core count)"
    )
    run.add_argument(
        "-o", "--output", type=Path, default=None, help="output folder (default: the suite's)"
    )
    dask = run.add_mutually_exclusive_group()
    dask.add_argument(
        "--scheduler",
        metavar="tcp://HOST:8786",
        default=None,
        help="run on an existing Dask cluster (the output folder must be shared with it)",
    )
    dask.add_argument(
        "--dask-local",
        type=int,
        metavar="N",
        default=None,
        help="run on a Dask LocalCluster of N worker processes",
    )
    run.set_defaults(func=cmd_run)

    suite = sub.add_parser("suite", help="inspect suite files")
    ssub = suite.add_subparsers(dest="suite_command", required=True, metavar="COMMAND")
    show = ssub.add_parser("show", help="print the expanded list of runs of a suite")
    show.add_argument("suite", nargs="?", type=Path, help="suite file (default: built in)")
    show.set_defaults(func=cmd_suite_show)

    res = sub.add_parser("results", help="print the results table of a results database")
    res.add_argument("db", type=Path, metavar="RESULTS.sqlite")
    res.add_argument("--csv", type=Path, default=None, help="also write one row per run as CSV")
    res.set_defaults(func=cmd_results)


def _suite(path: Path | None) -> Any:
    from mapbench.bench.suite import default_suite, load

    return default_suite() if path is None else load(path)


def _count(n: int, noun: str) -> str:
    """``1 run``, ``2 runs``, ``0 runs``."""
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"


#: How ``suite show`` prints a setting left unset (None): what the simulator does instead.
_UNSET = {"duration_s": "one-tour", "waypoints": "voronoi-tour"}
#: The settings that are lists of points, shown by their count: ``transducers=16x[x,y,yaw]``.
_POINTS = {"transducers": "[x,y,yaw]", "waypoints": "[x,y]"}


def _value(key: str, value: Any) -> str:
    """A resolved setting as one word: numbers with ``%g``, lists comma-separated, the lists
    of points by their count."""
    if value is None:
        return _UNSET.get(key, "none")
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, (list, tuple)):
        if key in _POINTS:
            return f"{len(value)}x{_POINTS[key]}"
        return "[" + ",".join(_value("", v) for v in value) + "]"
    return str(value)


def settings_lines(suite: Any) -> list[str]:
    """One line per settings table of ``suite``: its resolved ``sim``, ``robot``, ``sonar``,
    ``metrics`` and ``run`` settings (defaults filled in), ``key=value`` in the suite's order."""
    return [
        f"[{name}] " + " ".join(f"{k}={_value(k, v)}" for k, v in getattr(suite, name).items())
        for name in ("sim", "robot", "sonar", "metrics", "run")
    ]


def cmd_suite_show(args: argparse.Namespace) -> int:
    from mapbench.bench.suite import expand

    suite = _suite(args.suite)
    runs = expand(suite)
    print(f"suite {suite.name!r}: {_count(len(runs), 'run')}, output {suite.output}")
    for line in settings_lines(suite):
        print(line)
    if suite.sweep:
        sizes = " x ".join(f"{k} ({len(v)})" for k, v in suite.sweep.items())
        print(f"[sweep] {sizes} = {_count(len(suite.variants), 'setting')}")
    width = max(len(r.world) for r in runs)
    pwidth = max(len(r.paradigm) for r in runs)
    for r in runs:
        print(
            f"{r.run_id}  {r.world:<{width}}  {r.paradigm:<{pwidth}}  {r.localisation:<8}  {r.seed}"
        )
    return 0


class _Bar:
    """A rich progress bar on stderr: runs done of total, failed, rate, ETA.

    When the runs finish, the bar's final state stays on stderr (in a terminal as its last
    frame, in a file or pipe as one line) as a record of the count, rate and time taken. When
    they end in an exception the bar is erased (transient), so that a user error is the one
    ``mapbench: error:`` line on stderr.
    """

    def __init__(self) -> None:
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self.progress = Progress(
            TextColumn("runs"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("{task.fields[failed]} failed"),
            TextColumn("{task.fields[rate]}"),
            TimeElapsedColumn(),
            TextColumn("ETA"),
            TimeRemainingColumn(),
            console=Console(stderr=True),
            transient=False,
        )
        self.task: Any = None

    def __enter__(self) -> _Bar:
        self.progress.start()
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        if exc_type is None:
            self.progress.stop()
        else:
            # Erase the bar. Live.stop, not Progress.stop: that adds an empty line when stderr
            # is not a terminal.
            self.progress.live.transient = True
            self.progress.live.stop()

    def __call__(self, done: int, failed: int, total: int) -> None:
        if self.task is None:
            self.task = self.progress.add_task("runs", total=total, failed=0, rate="")
        task = self.progress.tasks[0]
        elapsed = task.elapsed or 0.0
        rate = f"{done / elapsed * 60:.1f} runs/min" if done and elapsed > 0 else ""
        self.progress.update(self.task, completed=done, failed=failed, rate=rate)


def cmd_run(args: argparse.Namespace) -> int:
    from mapbench.bench.runner import run_suite
    from mapbench.bench.store import Store, folder_lock
    from mapbench.bench.suite import expand

    suite = _suite(args.suite)
    output = suite.output if args.output is None else args.output
    ids = {r.run_id for r in expand(suite)}
    # Held from the count of runs done to the last run recorded (run_suite takes it again).
    with folder_lock(output):
        with Store(output) as store:
            done = len(store.done_ids() & ids)
        if done:
            print(
                f"resuming in {output}: {done} of {_count(len(ids), 'run')} already done",
                file=sys.stderr,
            )
        with _Bar() as bar:
            db = run_suite(
                suite,
                jobs=args.jobs,
                output=output,
                progress=bar,
                scheduler=args.scheduler,
                dask_local=args.dask_local,
            )
    with Store(output) as store:
        rows = [r for r in store.rows() if r["run_id"] in ids]
    print(table(rows))
    failed = [r for r in rows if r["status"] == "failed"]
    for r in failed:
        print(f"failed: {r['run_id']} {r['world']} {r['paradigm']} seed {r['seed']}: {r['error']}")
    print(f"results: {db}")
    try:
        from mapbench.report.page import write_report
    except ImportError:
        print("report: skipped (mapbench.report.page is not available)")
    else:
        print(f"report: {write_report(db, Path(output) / 'report')}")
    return 0


def cmd_results(args: argparse.Namespace) -> int:
    from mapbench.bench.store import Store, rows

    conn = Store.open_existing(args.db)
    try:
        all_rows = rows(conn)
    finally:
        conn.close()
    print(table(all_rows))
    if args.csv is not None:
        write_csv(all_rows, args.csv)
        print(f"wrote {args.csv}: {_count(len(all_rows), 'run')}")
    return 0


def _mean_std(values: list[float]) -> tuple[float, float]:
    n = len(values)
    mean = sum(values) / n
    std = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1)) if n > 1 else 0.0
    return mean, std


def table(rows: list[dict[str, Any]]) -> str:
    """Mean +- std (sample, over seeds) of :data:`TABLE_METRICS` per world x paradigm x
    localisation over the ``ok`` runs, sorted by world, paradigm and localisation. A figure
    that is undefined for some runs (NaN, stored as null: a constant map's cross correlation,
    the false-positive rate of a map with no Voronoi graph) is averaged over the runs that have
    it, and the others are counted beside it (``0.512 +- 0.020 (2 n/a)``); "n/a" alone when
    no run has it."""
    from mapbench.bench.store import flat_metrics

    groups: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    for r in sorted(rows, key=lambda r: (r["world"], r["paradigm"], r["localisation"])):
        if r["status"] == "ok":
            m = flat_metrics(json.loads(r["metrics_json"]))
            groups.setdefault((r["world"], r["paradigm"], r["localisation"]), []).append(m)
    head = ["world", "paradigm", "pose", "n", *TABLE_METRICS]
    lines = []
    for (world, paradigm, loc), ms in groups.items():
        cells = [world, paradigm, loc, str(len(ms))]
        for k in TABLE_METRICS:
            vals = [m[k] for m in ms if m.get(k) is not None]
            missing = f" ({len(ms) - len(vals)} n/a)" if len(vals) < len(ms) else ""
            if vals:
                mean, std = _mean_std(vals)
                cells.append(f"{mean:.3f} +- {std:.3f}{missing}")
            else:
                cells.append("n/a")
        lines.append(cells)
    if not lines:
        return "no finished runs"
    widths = [max(len(x) for x in col) for col in zip(head, *lines, strict=True)]
    out = ["  ".join(h.ljust(w) for h, w in zip(head, widths, strict=True))]
    out.append("  ".join("-" * w for w in widths))
    out += ["  ".join(c.ljust(w) for c, w in zip(cells, widths, strict=True)) for cells in lines]
    return "\n".join(line.rstrip() for line in out)


def write_csv(rows: list[dict[str, Any]], path: Path) -> None:
    """One line per run: the run's columns (without the JSON blobs) and its flat metrics."""
    import csv

    from mapbench.bench.store import flat_row

    recs = [flat_row(r) for r in rows]
    fields: list[str] = []
    for rec in recs:
        fields += [k for k in rec if k not in fields]
    try:
        with open(path, "w", newline="", encoding="utf-8") as f:
            w = csv.DictWriter(f, fieldnames=fields)
            w.writeheader()
            w.writerows(recs)
    except OSError as e:
        raise MapbenchError(f"{path}: cannot write: {e.strerror or e}") from e
