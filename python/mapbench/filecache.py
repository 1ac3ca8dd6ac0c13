"""Results cached in checked files shared by processes: the ideal map's metric analysis
(:mod:`mapbench.bench.prepared`) and its localisation (:mod:`mapbench.localise.ideal_cache`)
are computed once per suite and read by every run that needs them.

:func:`read_or_compute` reads the file, and when it is absent or fails the reader's checks
(a :class:`~mapbench.errors.FileFormatError`), computes the value under an exclusive lock
beside the file (so processes that miss it together compute it once: the others wait, then
read what the first wrote) and writes it atomically (:func:`write_atomically`: under a
temporary name, then renamed, so a file is whole or absent). A file is never trusted: what
the reader refuses is recomputed and replaced.
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TypeVar

from mapbench.errors import FileFormatError

__all__ = ["locked", "read_or_compute", "write_atomically"]

T = TypeVar("T")


def read_or_compute(
    path: Path,
    read: Callable[[Path], T],
    compute: Callable[[], T],
    write: Callable[[T, Path], None],
) -> tuple[T, str]:
    """The value cached in ``path`` and where it came from: ``("file")`` when ``read(path)``
    accepts the file, else ``"computed"`` by ``compute()`` and then written to ``path`` by
    ``write(value, tmp)`` through :func:`write_atomically`, under :func:`locked` (``read``
    must raise :class:`~mapbench.errors.FileFormatError` for a missing or bad file)."""
    try:
        return read(path), "file"
    except FileFormatError:
        with locked(path):
            try:
                return read(path), "file"
            except FileFormatError:
                value = compute()
                write_atomically(path, lambda tmp: write(value, tmp))
                return value, "computed"


@contextmanager
def locked(path: Path) -> Iterator[None]:
    """An exclusive ``flock`` on ``path`` + ``.lock`` while the block runs (released when the
    process ends, however it ends); no lock where ``fcntl`` is missing or the file system
    refuses it: then two processes may both compute, and the last rename wins."""
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        import fcntl
    except ImportError:  # not POSIX
        yield
        return
    with open(path.with_name(path.name + ".lock"), "a") as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX)
        except OSError:
            yield
            return
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def write_atomically(path: Path, write: Callable[[Path], None]) -> None:
    """``write(tmp)`` to a temporary file beside ``path``, then renamed to ``path``: readers
    see the whole file or none; the temporary file is removed if ``write`` fails."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}-{path.name}")
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
