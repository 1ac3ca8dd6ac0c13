"""The error types of mapbench.

Every error a user can cause (a bad file, a bad argument, an impossible request) is a
:class:`MapbenchError`; the CLI prints it as one line and exits 1. Anything else is a bug.
"""

from __future__ import annotations

import os

__all__ = ["FileFormatError", "InvalidInputError", "MapbenchError", "ResourceLimitError"]


class MapbenchError(Exception):
    """Base class of every error mapbench raises for bad input."""


class InvalidInputError(MapbenchError, ValueError):
    """An argument (an array, a setting) is outside what the function accepts."""


class ResourceLimitError(MapbenchError, MemoryError):
    """A request needs more memory than allowed or than this process can have (checked before
    the memory is spent: a grid too large to allocate, a file that would decode too large)."""


class FileFormatError(MapbenchError):
    """A file cannot be read or written; the message names the file and, where known, the
    field or line and what was expected.

    Examples
    --------
    >>> str(FileFormatError("maps/a.yaml", "must be > 0, got -1", field="resolution"))
    "maps/a.yaml: field 'resolution': must be > 0, got -1"
    >>> str(FileFormatError("run.log", "expected 3 numbers", line=12))
    'run.log: line 12: expected 3 numbers'
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        message: str,
        *,
        field: str | None = None,
        line: int | None = None,
    ) -> None:
        self.path = os.fspath(path)
        self.field = field
        self.line = line
        self.reason = message
        where = self.path
        if line is not None:
            where += f": line {line}"
        if field is not None:
            where += f": field {field!r}"
        super().__init__(f"{where}: {message}")
