"""The results store: one SQLite database (WAL mode) with a row per run, artefacts beside it.

Layout of an output folder ``DIR``::

    DIR/results.sqlite                       the runs table below
    DIR/runs/<run_id>/map.npz                each run's built map
    DIR/worlds/<world>-<resolution>.npz      the ideal maps
    DIR/logs/<world>-<seed>-<hash>.log.gz    the simulation cache, shared between paradigms

Each finished run is written in its own transaction, so a killed sweep loses no finished run;
an ``ok`` row is final (a later failed attempt of the same run never replaces it). One runner at
a time holds a folder (:func:`folder_lock`, the file ``DIR/.mapbench-lock``); readers need no
lock, and read a database in a folder they cannot write (:func:`connect_read_only`). A database
that cannot be written (disk full, read-only folder) is one :class:`MapbenchError`.
"""

from __future__ import annotations

import json
import os
import shutil
import socket
import sqlite3
import subprocess
import tempfile
import weakref
from collections.abc import Iterator
from contextlib import contextmanager
from datetime import datetime, timezone
from functools import cache
from pathlib import Path
from typing import Any

from mapbench.errors import MapbenchError

__all__ = [
    "DB_NAME",
    "LOCK_NAME",
    "SCHEMA",
    "Store",
    "connect_read_only",
    "flat_metrics",
    "flat_row",
    "folder_lock",
    "git_rev",
    "scalar_metrics",
]

DB_NAME = "results.sqlite"
LOCK_NAME = ".mapbench-lock"

SCHEMA = """\
CREATE TABLE IF NOT EXISTS runs (
    run_id TEXT PRIMARY KEY,
    world TEXT,
    paradigm TEXT,
    seed INTEGER,
    localisation TEXT,
    config_json TEXT,
    status TEXT,        -- 'ok' or 'failed'
    error TEXT,
    metrics_json TEXT,  -- ScoreResult.to_dict() without the long lists
    timings_json TEXT,  -- seconds per stage: simulate, build, score
    version TEXT,
    git_rev TEXT,
    host TEXT,
    finished_at TEXT
)"""

_COLUMNS = (
    "run_id",
    "world",
    "paradigm",
    "seed",
    "localisation",
    "config_json",
    "status",
    "error",
    "metrics_json",
    "timings_json",
    "version",
    "git_rev",
    "host",
    "finished_at",
)


def _git(args: list[str], cwd: Path) -> str | None:
    try:
        out = subprocess.run(
            ["git", *args], cwd=cwd, capture_output=True, text=True, timeout=10, check=True
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip()


@cache
def git_rev() -> str:
    """The revision of the code that runs, looked up once per process: when the package is
    imported from a git checkout of mapbench (an editable install), that checkout's ``HEAD``,
    with ``-dirty`` when tracked files differ from it; otherwise the revision the installed
    extension was built from (``mapbench._core.build_git_rev``, with the same suffix);
    ``"unknown"`` when neither is known."""
    here = Path(__file__).resolve().parent  # .../mapbench/bench
    top = _git(["rev-parse", "--show-toplevel"], here)
    if top and (Path(top) / "python" / "mapbench" / "bench").resolve() == here:
        rev = _git(["rev-parse", "HEAD"], here)
        if rev:
            dirty = _git(["status", "--porcelain", "--untracked-files=no"], here)
            return rev + ("-dirty" if dirty else "")
    from mapbench import _core

    built = getattr(_core, "build_git_rev", lambda: "")()
    return built or "unknown"


def scalar_metrics(d: dict[str, Any]) -> dict[str, Any]:
    """``ScoreResult.to_dict()`` without its lists (failed pair cells, colliding edges)."""
    return {
        k: scalar_metrics(v) if isinstance(v, dict) else v
        for k, v in d.items()
        if not isinstance(v, list)
    }


def flat_metrics(d: dict[str, Any]) -> dict[str, Any]:
    """One level of metric names: the path analysis' entries under their own names
    (``false_negative_rate``, ...), the alignment's as ``alignment_<key>``; settings dropped
    (they are in the run's config)."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        if k == "settings":
            continue
        if k == "path_analysis" and isinstance(v, dict):
            out.update({pk: pv for pk, pv in v.items() if not isinstance(pv, (dict, list))})
        elif isinstance(v, dict):
            out.update({f"{k}_{sk}": sv for sk, sv in v.items() if not isinstance(sv, dict)})
        elif not isinstance(v, list):
            out[k] = v
    return out


def flat_row(row: dict[str, Any]) -> dict[str, Any]:
    """A run as one level of plain values: its columns without the JSON blobs, its
    :func:`flat_metrics` and its timings as ``<stage>_s``."""
    rec = {k: v for k, v in row.items() if not k.endswith("_json")}
    if row.get("metrics_json"):
        rec.update(flat_metrics(json.loads(row["metrics_json"])))
    rec.update({f"{k}_s": v for k, v in json.loads(row.get("timings_json") or "{}").items()})
    return rec


class Store:
    """The results database of one output folder (created when absent)."""

    def __init__(self, folder: str | os.PathLike[str]) -> None:
        self.folder = Path(folder)
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise MapbenchError(f"{self.folder}: cannot create: {e.strerror or e}") from e
        self.path = self.folder / DB_NAME
        self.conn = open_db(self.path)

    @classmethod
    def open_existing(cls, path: str | os.PathLike[str]) -> sqlite3.Connection:
        """A read-only connection to an existing results file (a folder means its
        results.sqlite), also in a folder this process cannot write."""
        p = Path(path)
        if p.is_dir():
            p = p / DB_NAME
        if not p.is_file():
            raise MapbenchError(f"{p}: no such results file")
        try:
            conn = connect_read_only(p)
            conn.execute("SELECT run_id, metrics_json FROM runs LIMIT 1").fetchall()
        except sqlite3.Error as e:
            raise MapbenchError(f"{p}: not a mapbench results database ({e})") from e
        return conn

    def close(self) -> None:
        self.conn.close()

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def done_ids(self) -> set[str]:
        """Ids of the runs recorded as ``ok`` (failed runs are retried on resume)."""
        return {r[0] for r in self.conn.execute("SELECT run_id FROM runs WHERE status = 'ok'")}

    def record(self, row: dict[str, Any]) -> None:
        """Insert one finished run, in one transaction: it replaces an earlier failed attempt
        of the run, never an ``ok`` one (the first ``ok`` row of a run is final).

        Raises
        ------
        MapbenchError
            The database cannot be written (disk full, read-only, locked for longer than the
            30 s timeout); the rows recorded before are kept.
        """
        values = [row.get(c) for c in _COLUMNS]
        try:
            with self.conn:
                self.conn.execute(_UPSERT, values)
        except sqlite3.Error as e:
            raise MapbenchError(
                f"{self.path}: cannot record run {row.get('run_id')} ({_why(self.path, e)}); "
                f"the runs recorded before are kept, and a new run of the suite resumes after them"
            ) from e

    def rows(self) -> list[dict[str, Any]]:
        return rows(self.conn)

    def run_dir(self, run_id: str) -> Path:
        return self.folder / "runs" / run_id


_UPSERT = (
    f"INSERT INTO runs ({', '.join(_COLUMNS)}) VALUES ({', '.join('?' * len(_COLUMNS))}) "
    f"ON CONFLICT(run_id) DO UPDATE SET "
    f"{', '.join(f'{c} = excluded.{c}' for c in _COLUMNS[1:])} "
    f"WHERE runs.status IS NOT 'ok'"
)


def open_db(path: Path) -> sqlite3.Connection:
    """A connection to write the results database ``path`` (created when absent)."""
    try:
        conn = sqlite3.connect(path, timeout=30.0)
        conn.execute("PRAGMA journal_mode=WAL")
        conn.execute("PRAGMA synchronous=NORMAL")
        with conn:
            conn.execute(SCHEMA)
        conn.execute("SELECT run_id, metrics_json FROM runs LIMIT 1").fetchall()
    except sqlite3.OperationalError as e:
        # Not a question of the file's contents: it cannot be opened, created or written
        # (a read-only folder or file, a full disk, a lock held past the timeout).
        raise MapbenchError(
            f"{path}: cannot open the results database to write ({_why(path, e)})"
        ) from e
    except sqlite3.Error as e:
        raise MapbenchError(f"{path}: not a mapbench results database ({e})") from e
    return conn


def _why(path: Path, error: sqlite3.Error) -> str:
    """SQLite's message, and the free space when the disk is (nearly) full: SQLite says "disk
    I/O error" when it cannot create its ``-wal`` and ``-shm`` files on a full disk."""
    try:
        free = shutil.disk_usage(path.parent).free
    except OSError:
        return str(error)
    return f"{error}; {free} bytes free on its disk" if free < 1 << 20 else str(error)


def connect_read_only(path: str | os.PathLike[str]) -> sqlite3.Connection:
    """A read-only connection to the SQLite file ``path``, also where this process cannot write.

    SQLite reads a database in WAL mode through its ``-shm`` index, which it creates beside the
    file. In a folder this process cannot write, that fails when the index is absent; then a
    database with no ``-wal`` file is read as immutable (everything is in the main file), and
    one with a ``-wal`` file (its last writer was killed) is read from a private copy of both,
    so the runs in the log are not missed.

    Raises
    ------
    sqlite3.Error
        The file cannot be read as a database.
    """
    p = Path(path).resolve()
    try:
        conn = sqlite3.connect(f"{p.as_uri()}?mode=ro", uri=True, timeout=30.0)
        conn.execute("SELECT count(*) FROM sqlite_master").fetchall()
        return conn
    except sqlite3.OperationalError:
        if os.access(p.parent, os.W_OK):
            raise
    wal = p.with_name(p.name + "-wal")
    if not wal.exists():
        return sqlite3.connect(f"{p.as_uri()}?immutable=1", uri=True)
    tmp = tempfile.mkdtemp(prefix="mapbench-read-")
    try:
        copy = Path(tmp) / p.name
        shutil.copyfile(p, copy)
        shutil.copyfile(wal, copy.with_name(wal.name))
        conn = sqlite3.connect(copy, timeout=30.0, factory=_CopyConnection)
        conn.execute("SELECT count(*) FROM sqlite_master").fetchall()
    except (OSError, sqlite3.Error):
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    weakref.finalize(conn, shutil.rmtree, tmp, True)
    return conn


class _CopyConnection(sqlite3.Connection):
    """A connection to a private copy (a subclass: ``sqlite3.Connection`` itself cannot be
    weakly referenced, and the copy is removed when the connection is collected)."""


#: The folders this process holds the lock of: folder -> [open lock file, depth].
_HELD: dict[Path, list[Any]] = {}


@contextmanager
def folder_lock(folder: str | os.PathLike[str]) -> Iterator[None]:
    """Hold the output folder ``folder`` for one runner: an exclusive ``flock`` of
    ``folder/.mapbench-lock``, which records the holder's pid, host and start time.

    A second runner does not wait: it fails at once, naming the holder. The lock goes with the
    process (a killed runner holds nothing), and this process may take it again while it
    holds it (``mapbench run`` holds it around :func:`~mapbench.bench.run_suite`, which takes
    it too).

    Raises
    ------
    MapbenchError
        Another process holds the folder, or the lock file cannot be created (a read-only
        folder, a full disk).
    """
    import fcntl

    path = Path(folder).resolve()
    held = _HELD.get(path)
    if held is not None:
        held[1] += 1
        try:
            yield
        finally:
            held[1] -= 1
        return
    lock_file = path / LOCK_NAME
    try:
        path.mkdir(parents=True, exist_ok=True)
        f = open(lock_file, "a+", encoding="utf-8")  # noqa: SIM115 (held until released)
    except OSError as e:
        raise MapbenchError(f"{path}: cannot lock the output folder: {e.strerror or e}") from e
    try:
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            f.seek(0)
            holder = f.read(200).strip() or "a process that has not written its name yet"
            raise MapbenchError(
                f"{path} is in use by another mapbench run ({holder}); wait for it to finish "
                f"or give another output folder"
            ) from None
        except OSError as e:
            raise MapbenchError(f"{path}: cannot lock the output folder: {e.strerror or e}") from e
        started = datetime.now(timezone.utc).isoformat(timespec="seconds")
        try:
            f.truncate(0)
            f.write(f"pid {os.getpid()} on {socket.gethostname()} since {started}\n")
            f.flush()
        except OSError as e:
            raise MapbenchError(f"{path}: cannot lock the output folder: {e.strerror or e}") from e
        _HELD[path] = [f, 1]
        try:
            yield
        finally:
            del _HELD[path]
    finally:
        f.close()  # releases the flock


def rows(conn: sqlite3.Connection) -> list[dict[str, Any]]:
    """Every run as a dict of the table's columns, sorted by run id."""
    cur = conn.execute(f"SELECT {', '.join(_COLUMNS)} FROM runs ORDER BY run_id")
    return [dict(zip(_COLUMNS, r, strict=True)) for r in cur.fetchall()]


def make_row(
    *,
    run_id: str,
    world: str,
    paradigm: str,
    seed: int,
    localisation: str,
    config_json: str,
    status: str,
    error: str | None,
    metrics: dict[str, Any] | None,
    timings: dict[str, float],
) -> dict[str, Any]:
    from mapbench import __version__

    return {
        "run_id": run_id,
        "world": world,
        "paradigm": paradigm,
        "seed": seed,
        "localisation": localisation,
        "config_json": config_json,
        "status": status,
        "error": error,
        "metrics_json": None if metrics is None else json.dumps(metrics, sort_keys=True),
        "timings_json": json.dumps(timings, sort_keys=True),
        "version": __version__,
        "git_rev": git_rev(),
        "host": socket.gethostname(),
        "finished_at": datetime.now(timezone.utc).isoformat(timespec="seconds"),
    }
