"""The ideal map's localisation in a suite, cached: every run of one world, seed and log
settings localises on the same ideal map with the same fresh log, settings and filter seed,
so the ideal's errors and error series are the same for every paradigm (and localisation
source) and are computed once.

The result is kept in memory in each child process (the most recently used few) and on disk
in the output folder, ``worlds/ideal-localise-<key>.npz``, ``key`` a hash of what determines
the result (:func:`ideal_key`: the fresh log's cache name, which hashes the world, its
digest, materials, seed, resolution and the ``sim``, ``robot`` and ``sonar`` settings; the
resolved ``[localise]`` table; the filter seed; :data:`CACHE_VERSION` and mapbench's
version). The file is written under a temporary name and renamed, so it is whole or absent;
on reading it is checked (:func:`read_ideal`: its arrays, its key, the errors' fields and
types, the series' length against the log, and the SHA-256 of its content), and a file that
fails any check is recomputed and replaced, never trusted. While one process computes it, the
others wait on a lock file beside it (``flock``) and then read it.
"""

from __future__ import annotations

import hashlib
import json
import os
import zipfile
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from mapbench.errors import FileFormatError
from mapbench.filecache import read_or_compute
from mapbench.localise.metrics import TrajectoryErrors

__all__ = [
    "CACHE_VERSION",
    "IdealRun",
    "cached_ideal",
    "clear_memory",
    "ideal_key",
    "read_ideal",
    "write_ideal",
]

#: Changes when what the file holds, or how the ideal's localisation is computed, changes.
CACHE_VERSION = 1

#: Results a process keeps in memory (the most recently used).
_KEEP = 8
_memory: OrderedDict[str, IdealRun] = OrderedDict()

_ARRAYS = ("key", "errors", "ideal_error_m", "sha256")


@dataclass(frozen=True, eq=False)
class IdealRun:
    """The ideal map's part of a localisation stage: its errors and its position error after
    each step [m] (float32, as :func:`mapbench.localise.bench.error_series` keeps it)."""

    errors: TrajectoryErrors
    error_m: np.ndarray


def ideal_key(fresh_log_id: str, table: dict[str, Any], seed: int) -> str:
    """The cache key of the ideal's localisation with the fresh log whose cache file is
    called ``fresh_log_id``, the resolved ``[localise]`` table and the filter seed."""
    from mapbench import __version__

    text = json.dumps(
        {
            "log": fresh_log_id,
            "localise": table,
            "seed": seed,
            "version": CACHE_VERSION,
            "mapbench": __version__,
        },
        sort_keys=True,
        separators=(",", ":"),
    )
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def _digest(key: str, errors_json: str, error_m: np.ndarray) -> str:
    h = hashlib.sha256()
    for part in (key.encode(), errors_json.encode(), np.ascontiguousarray(error_m).tobytes()):
        h.update(len(part).to_bytes(8, "little"))
        h.update(part)
    return h.hexdigest()


def write_ideal(path: str | os.PathLike[str], key: str, run: IdealRun) -> None:
    """Writes ``run`` under ``key`` to ``path`` (an uncompressed ``.npz``)."""
    errors_json = json.dumps(run.errors.to_dict(), sort_keys=True, allow_nan=True)
    error_m = np.ascontiguousarray(run.error_m, np.float32)
    with open(path, "wb") as f:
        np.savez(
            f,
            key=np.array(key),
            errors=np.array(errors_json),
            ideal_error_m=error_m,
            sha256=np.array(_digest(key, errors_json, error_m)),
        )


def _text(z: Any, name: str, where: str) -> str:
    a = z[name]
    if a.shape != () or a.dtype.kind != "U":
        raise FileFormatError(where, "expected a string", field=name)
    return str(a)


def read_ideal(path: str | os.PathLike[str], key: str, steps: int) -> IdealRun:
    """The result :func:`write_ideal` wrote under ``key``, checked: the four arrays, the key,
    the SHA-256 of the content, the errors' fields and types, and ``steps`` finite errors
    >= 0 in the series.

    Raises
    ------
    FileFormatError
        Naming the file (and the array), for a missing file or anything else.
    """
    where = os.fspath(path)
    try:
        # The file opened here, so that it is closed when np.load fails on a broken zip too.
        with open(path, "rb") as f, np.load(f, allow_pickle=False) as z:
            if sorted(z.files) != sorted(_ARRAYS):
                raise FileFormatError(where, f"expected the arrays {', '.join(_ARRAYS)}")
            if _text(z, "key", where) != key:
                raise FileFormatError(where, "written for other settings", field="key")
            errors_json = _text(z, "errors", where)
            error_m = z["ideal_error_m"]
            sha = _text(z, "sha256", where)
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as e:
        raise FileFormatError(where, f"not a cached ideal localisation: {e}") from None
    if error_m.dtype != np.float32 or error_m.shape != (steps,):
        raise FileFormatError(
            where,
            f"expected {steps} float32 values, got {error_m.dtype} of shape {error_m.shape}",
            field="ideal_error_m",
        )
    if sha != _digest(key, errors_json, error_m):
        raise FileFormatError(where, "the content does not match its SHA-256", field="sha256")
    if not (np.isfinite(error_m).all() and (error_m >= 0).all()):
        raise FileFormatError(where, "values must be finite and >= 0", field="ideal_error_m")
    try:
        values = json.loads(errors_json)
        names = {f.name for f in fields(TrajectoryErrors)}
        if not isinstance(values, dict) or set(values) != names:
            raise ValueError("not the fields of TrajectoryErrors")
        errors = TrajectoryErrors(**values)
        if not _typed(errors):
            raise ValueError("a field of the wrong type")
    except ValueError as e:
        raise FileFormatError(where, f"bad errors: {e}", field="errors") from None
    return IdealRun(errors, error_m)


def _typed(e: TrajectoryErrors) -> bool:
    floats = (e.ate_position_m, e.ate_heading_rad, e.rpe_position_m, e.rpe_heading_rad,
              e.within_share, e.duration_s)  # fmt: skip
    return (
        all(isinstance(v, float) for v in floats)
        and isinstance(e.rpe_pairs, int)
        and not isinstance(e.rpe_pairs, bool)
        and isinstance(e.converged, bool)
        and (e.converge_time_s is None or isinstance(e.converge_time_s, float))
    )


def cached_ideal(
    folder: Path, key: str, steps: int, compute: Callable[[], IdealRun]
) -> tuple[IdealRun, str]:
    """The ideal's localisation under ``key`` (for a fresh log of ``steps`` steps), and where
    it came from: ``"memory"``, ``"file"`` (``folder/ideal-localise-KEY.npz``) or
    ``"computed"`` by ``compute()`` (then written there; a file that fails its checks is
    replaced). The memory is looked up by the file's path: another output folder reads its
    own file."""
    path = folder / f"ideal-localise-{key}.npz"
    held = _memory.get(str(path))
    if held is not None:
        _memory.move_to_end(str(path))
        return held, "memory"
    # One process computes, the others wait for its file (the runs of one world and seed
    # start together in every child).
    run, source = read_or_compute(
        path,
        lambda p: read_ideal(p, key, steps),
        compute,
        lambda value, tmp: write_ideal(tmp, key, value),
    )
    _memory[str(path)] = run
    while len(_memory) > _KEEP:
        _memory.popitem(last=False)
    return run, source


def clear_memory() -> None:
    """Forgets the results held in this process's memory (the files stay)."""
    _memory.clear()
