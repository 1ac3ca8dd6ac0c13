"""Controlled distortions of an ideal map, for validating metrics.

Each distortion takes a severity in [0, 1] and a seed. Severity 0 returns the map unchanged;
for the same seed, the changes at a higher severity include those at a lower one (the random
choices are drawn once, in a fixed order, and the severity says how many of them to apply), so
a metric that is monotone in the damage must be monotone in the severity.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from mapbench.errors import InvalidInputError, MapbenchError
from mapbench.grid import UNKNOWN, OccupancyGrid
from mapbench.kernels import distance_transform, voronoi_graph

__all__ = ["KINDS", "distort"]


def _disc(shape: tuple[int, int], r: float, c: float, radius: float) -> np.ndarray:
    rr, cc = np.ogrid[: shape[0], : shape[1]]
    return (rr - r) ** 2 + (cc - c) ** 2 <= radius**2


def _segment_cells(
    shape: tuple[int, int], r0: float, c0: float, r1: float, c1: float
) -> np.ndarray:
    n = math.ceil(max(abs(r1 - r0), abs(c1 - c0)) * 2) + 1
    t = np.linspace(0.0, 1.0, n)
    rr = np.clip(np.round(r0 + t * (r1 - r0)).astype(int), 0, shape[0] - 1)
    cc = np.clip(np.round(c0 + t * (c1 - c0)).astype(int), 0, shape[1] - 1)
    return np.stack([rr, cc], axis=1)


def _count(severity: float, total: int) -> int:
    return math.ceil(severity * total - 1e-9) if total else 0


def _graph_passages(ideal: OccupancyGrid, cycles_only: bool) -> list[tuple[int, int, float]]:
    """(row, col, clearance [cells]) at the bottleneck of each Voronoi edge between two
    junctions (the passages a robot of radius 0.26 m uses between places, doors among them),
    narrowest first; with ``cycles_only`` only edges on a cycle (blocking one keeps the graph
    connected)."""
    g = voronoi_graph(ideal, min_branch_m=0.5)
    clear = g.clearance_m / ideal.resolution_m
    kinds = g.node_kinds
    out = []
    for i, cells in enumerate(g.edge_cells):
        a, b = (int(v) for v in g.edges[i])
        if kinds[a] == "dead_end" or kinds[b] == "dead_end":
            continue
        if cycles_only and (a == b or not _connected_without(g.edges, i, a, b)):
            continue
        inner = cells[1:-1] if len(cells) > 2 else cells
        k = int(np.argmin(clear[inner[:, 0], inner[:, 1]]))
        r, c = inner[k]
        out.append((int(r), int(c), float(clear[r, c])))
    out.sort(key=lambda t: (t[2], t[0], t[1]))
    return out


def _connected_without(edges: np.ndarray, skip: int, a: int, b: int) -> bool:
    adj: dict[int, list[int]] = {}
    for i, (u, v) in enumerate(edges):
        if i != skip:
            adj.setdefault(int(u), []).append(int(v))
            adj.setdefault(int(v), []).append(int(u))
    seen, stack = {a}, [a]
    while stack:
        u = stack.pop()
        if u == b:
            return True
        for v in adj.get(u, ()):
            if v not in seen:
                seen.add(v)
                stack.append(v)
    return False


def _block_passages(ideal: OccupancyGrid, severity: float, cycles_only: bool) -> np.ndarray:
    d = ideal.data.copy()
    passages = _graph_passages(ideal, cycles_only)
    for r, c, clear in passages[: _count(severity, len(passages))]:
        d[_disc(d.shape, r, c, clear + 1.5) & ideal.free] = 1.0
    return d


def _blocked_door(ideal: OccupancyGrid, severity: float, rng: np.random.Generator) -> np.ndarray:
    return _block_passages(ideal, severity, cycles_only=False)


def _broken_loop(ideal: OccupancyGrid, severity: float, rng: np.random.Generator) -> np.ndarray:
    return _block_passages(ideal, severity, cycles_only=True)


def _ghost_wall(ideal: OccupancyGrid, severity: float, rng: np.random.Generator) -> np.ndarray:
    d = ideal.data.copy()
    free = np.argwhere(ideal.free)
    n_walls = 20
    picks = free[rng.integers(0, len(free), n_walls)]
    angles = rng.uniform(0, math.pi, n_walls)
    length = 1.0 / ideal.resolution_m  # 1 m walls
    for (r, c), a in list(zip(picks, angles, strict=True))[: _count(severity, n_walls)]:
        seg = _segment_cells(d.shape, r, c, r + length * math.sin(a), c + length * math.cos(a))
        keep = ideal.free[seg[:, 0], seg[:, 1]]
        d[seg[keep, 0], seg[keep, 1]] = 1.0
    return d


def _missing_wall(ideal: OccupancyGrid, severity: float, rng: np.random.Generator) -> np.ndarray:
    """Wall cells that face free space turn free, in 1 m stretches along the wall."""
    d = ideal.data.copy()
    face = ideal.occupied & (distance_transform(ideal.free) <= 1.5)
    cells = np.argwhere(face)
    n_gaps = 20
    centres = cells[rng.permutation(len(cells))[:n_gaps]]
    radius = 0.5 / ideal.resolution_m
    for r, c in centres[: _count(severity, len(centres))]:
        # The whole thickness of the wall goes, so that the gap opens.
        d[_disc(d.shape, r, c, radius) & ideal.occupied] = 0.0
    return d


def _salt_and_pepper(ideal: OccupancyGrid, severity: float, rng: np.random.Generator) -> np.ndarray:
    d = ideal.data.copy().ravel()
    order = rng.permutation(d.size)
    values = rng.integers(0, 2, d.size).astype(np.float32)
    n = _count(severity * 0.2, d.size)  # severity 1 flips a fifth of the cells
    idx = order[:n]
    d[idx] = 1.0 - np.where(d[idx] == UNKNOWN, values[idx], d[idx])
    return d.reshape(ideal.shape)


def _blur(ideal: OccupancyGrid, severity: float, rng: np.random.Generator) -> np.ndarray:
    sigma = 3.0 * severity  # cells
    if sigma == 0:
        return ideal.data.copy()
    radius = math.ceil(3 * sigma)
    x = np.arange(-radius, radius + 1)
    k = np.exp(-(x**2) / (2 * sigma**2))
    k /= k.sum()
    d = np.pad(ideal.data.astype(np.float64), radius, mode="edge")
    d = np.apply_along_axis(lambda v: np.convolve(v, k, mode="valid"), 0, d)
    d = np.apply_along_axis(lambda v: np.convolve(v, k, mode="valid"), 1, d)
    return np.clip(d, 0, 1).astype(np.float32)


def _shift(ideal: OccupancyGrid, severity: float, rng: np.random.Generator) -> np.ndarray:
    k = round(5 * severity)  # whole cells along +x
    d = np.full(ideal.shape, UNKNOWN, np.float32)
    d[:, k:] = ideal.data[:, : ideal.shape[1] - k]
    return d


def _rotation(ideal: OccupancyGrid, severity: float, rng: np.random.Generator) -> np.ndarray:
    theta = math.radians(10.0 * severity)
    rows, cols = ideal.shape
    rr, cc = np.indices(ideal.shape, dtype=np.float64)
    cr, ccen = (rows - 1) / 2, (cols - 1) / 2
    # Each output cell takes the input cell rotated back onto it (nearest cell).
    sr = np.round(cr + math.cos(theta) * (rr - cr) - math.sin(theta) * (cc - ccen)).astype(int)
    sc = np.round(ccen + math.sin(theta) * (rr - cr) + math.cos(theta) * (cc - ccen)).astype(int)
    inside = (sr >= 0) & (sr < rows) & (sc >= 0) & (sc < cols)
    d = np.full(ideal.shape, UNKNOWN, np.float32)
    d[inside] = ideal.data[sr[inside], sc[inside]]
    return d


def _unexplored(ideal: OccupancyGrid, severity: float, rng: np.random.Generator) -> np.ndarray:
    """A growing disc of free space, centred on a seeded free cell, turns unknown."""
    d = ideal.data.copy()
    free = np.argwhere(ideal.free)
    r, c = free[rng.integers(0, len(free))]
    rr, cc = np.indices(ideal.shape)
    dist = np.hypot(rr - r, cc - c)
    order = np.sort(dist[ideal.free])
    n = _count(severity, len(order))
    if n:
        d[(dist <= order[n - 1]) & ideal.free] = UNKNOWN
    return d


#: The distortions by name.
KINDS: dict[str, Callable[[OccupancyGrid, float, np.random.Generator], np.ndarray]] = {
    "blocked_door": _blocked_door,
    "broken_loop": _broken_loop,
    "ghost_wall": _ghost_wall,
    "missing_wall": _missing_wall,
    "salt_and_pepper": _salt_and_pepper,
    "blur": _blur,
    "shift": _shift,
    "rotation": _rotation,
    "unexplored": _unexplored,
}


def distort(ideal: OccupancyGrid, kind: str, severity: float, *, seed: int = 0) -> OccupancyGrid:
    """A distorted copy of an ideal map.

    Parameters
    ----------
    ideal : OccupancyGrid
    kind : str
        ``blocked_door`` (the bottlenecks of the Voronoi graph's edges between junctions are
        walled up, narrowest first; severity 1 blocks every such edge), ``broken_loop`` (the
        same for edges on cycles of the graph, one loop broken after another; blocking several
        can still split the graph; a loop edge of a single node is not counted), ``ghost_wall``
        (up to 20 one-metre walls across free space), ``missing_wall``
        (up to 20 one-metre gaps opened in walls that face free space), ``salt_and_pepper``
        (up to a fifth of the cells flipped), ``blur`` (Gaussian, sigma up to 3 cells),
        ``shift`` (up to 5 cells along +x), ``rotation`` (up to 10 degrees about the centre)
        or ``unexplored`` (a growing disc of free space, up to all of it, becomes unknown).
    severity : float
        In [0, 1].
    seed : int
        Seeds the random choices.

    Examples
    --------
    >>> from mapbench import worlds
    >>> ideal = worlds.ideal_map("corridor", resolution_m=0.2)
    >>> distort(ideal, "salt_and_pepper", 0.0).same_cells(ideal)
    True
    """
    if kind not in KINDS:
        raise InvalidInputError(f"unknown distortion {kind!r}; known: {', '.join(KINDS)}")
    if not (isinstance(severity, (int, float)) and 0.0 <= severity <= 1.0):
        raise InvalidInputError(f"severity must lie in [0, 1], got {severity!r}")
    if not ideal.free.any():
        raise MapbenchError("cannot distort a map with no free cell")
    rng = np.random.default_rng(seed)
    return ideal.with_data(KINDS[kind](ideal, float(severity), rng))
