"""Hand-drawn grids for tests: one character a cell, the first text line is the top row."""

from __future__ import annotations

import numpy as np

from mapbench import GridSpec, OccupancyGrid

_VALUES = {".": 0.0, "#": 1.0, "?": 0.5}


def grid(drawing: str, resolution_m: float = 1.0, **overrides: str) -> OccupancyGrid:
    """``.`` free, ``#`` occupied, ``?`` unknown; other characters map through ``overrides``
    (e.g. ``X="#"`` to draw a changed wall cell that counts as occupied)."""
    table = {**_VALUES, **{k: _VALUES[v] for k, v in overrides.items()}}
    lines = [ln.strip() for ln in drawing.strip().splitlines()]
    data = np.array([[table[ch] for ch in ln] for ln in lines], np.float32)[::-1]
    return OccupancyGrid(data, GridSpec(resolution_m, rows=data.shape[0], cols=data.shape[1]))


def cells(drawing: str, char: str) -> set[tuple[int, int]]:
    """The ``(row, col)`` of every ``char`` in a drawing (row 0 = last text line)."""
    lines = [ln.strip() for ln in drawing.strip().splitlines()]
    n = len(lines)
    return {(n - 1 - i, j) for i, ln in enumerate(lines) for j, ch in enumerate(ln) if ch == char}
