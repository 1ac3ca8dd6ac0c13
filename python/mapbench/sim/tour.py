"""Trajectories: the default tour over the ideal map's Voronoi graph, and waypoint paths."""

from __future__ import annotations

import numpy as np

from mapbench.errors import MapbenchError
from mapbench.grid import OccupancyGrid
from mapbench.kernels import (
    VoronoiGraph,
    clearance,
    line_of_sight,
    shortest_path,
    voronoi_graph,
)

__all__ = ["path_between", "simplify_path", "voronoi_tour"]


def simplify_path(cells: np.ndarray, traversable: np.ndarray) -> np.ndarray:
    """Shortens a cell path by string pulling: from each kept cell, jump to the farthest later
    cell that it sees in a straight line through traversable cells only."""
    if len(cells) <= 2:
        return cells
    blocked = ~traversable
    keep = [0]
    i = 0
    while i < len(cells) - 1:
        j = len(cells) - 1
        while j > i + 1 and not line_of_sight(blocked, cells[i], cells[j]):
            j -= 1
        keep.append(j)
        i = j
    return cells[keep]


def path_between(traversable: np.ndarray, a: tuple[int, int], b: tuple[int, int]) -> np.ndarray:
    """A shortest cell path from ``a`` to ``b`` through traversable cells, string-pulled."""
    cells = shortest_path(traversable, a, b)
    if not len(cells):
        raise MapbenchError(f"no collision-free path from cell {a} to cell {b}")
    return simplify_path(cells, traversable)


def voronoi_tour(
    ideal: OccupancyGrid,
    traversable: np.ndarray,
    start_cell: tuple[int, int],
    *,
    seed: int,
    graph: VoronoiGraph | None = None,
    robot_radius_m: float = 0.26,
    turn_clearance_m: float = 0.0,
) -> np.ndarray:
    """A tour that drives along every edge of the ideal map's Voronoi graph in the component of
    the start: a depth-first walk from the node nearest the start, children in a seeded random
    order, driving out along each edge and back when a branch is done (every corridor and every
    spur into a corner is traversed, each twice). Edges are followed along their cells, string
    pulled (:func:`simplify_path`) so the robot drives straight wherever it keeps its clearance
    instead of turning at every step of the cell chain.

    Into a dead end the robot drives until its clearance (distance to the nearest non-free cell)
    is ``turn_clearance_m`` more than at the dead end itself, or the spur's widest clearance if
    that is less, and turns there: a dead end's node lies where the clearance has shrunk to the
    robot's radius, so a robot driven onto it touches the walls, and its sensors are nearer them
    than they can measure (see :func:`mapbench.sim.simulate`).

    Returns
    -------
    (K, 2) ndarray of int64
        The cells to drive through, starting at ``start_cell``.
    """
    g = graph or voronoi_graph(ideal, robot_radius_m=robot_radius_m)
    rng = np.random.default_rng(seed)
    if g.n_nodes == 0:
        return np.array([start_cell], np.int64)
    # The node nearest the start that the robot can reach.
    dist = np.hypot(g.node_cells[:, 0] - start_cell[0], g.node_cells[:, 1] - start_cell[1])
    reachable = traversable[g.node_cells[:, 0], g.node_cells[:, 1]]
    if not reachable.any():
        raise MapbenchError("no node of the Voronoi graph is traversable")
    order = np.argsort(np.where(reachable, dist, np.inf), kind="stable")
    root = None
    for v in order[: min(len(order), 16)]:
        if shortest_path(traversable, start_cell, tuple(g.node_cells[v])).size:
            root = int(v)
            break
    if root is None:
        raise MapbenchError("the start cannot reach the Voronoi graph")
    adj: dict[int, list[tuple[int, int]]] = {}
    for i, (a, b) in enumerate(g.edges):
        adj.setdefault(int(a), []).append((i, int(b)))
        adj.setdefault(int(b), []).append((i, int(a)))
    pieces = [path_between(traversable, start_cell, tuple(g.node_cells[root]))]
    used_edges: set[int] = set()
    visited = {root}

    raw = g.edge_cells
    clearance_m = (
        clearance(ideal.free, resolution_m=ideal.resolution_m) if turn_clearance_m else None
    )
    pulled: dict[tuple[int, int], np.ndarray] = {}

    def edge_cells(i: int, frm: int) -> np.ndarray:
        """Edge ``i``'s cells from node ``frm`` on, string pulled, its tail cut short of a dead
        end."""
        if (i, frm) in pulled:
            return pulled[(i, frm)]
        a, b = (int(v) for v in g.edges[i])
        cells = raw[i] if a == frm else raw[i][::-1]
        to = b if a == frm else a
        if clearance_m is not None and g.node_kinds[to] == "dead_end" and len(cells) > 1:
            along = clearance_m[cells[:, 0], cells[:, 1]]
            target = min(float(along[-1]) + turn_clearance_m, float(along.max()))
            # The first cell from the dead end back whose clearance reaches the target.
            last = len(cells) - 1 - int(np.argmax(along[::-1] >= target))
            cells = cells[: max(last, 0) + 1]
        pulled[(i, frm)] = simplify_path(cells, traversable)
        return pulled[(i, frm)]

    # Depth-first, with an explicit stack (real maps have graphs deeper than Python's
    # recursion limit): each frame is a node, its neighbours in seeded order, the next index
    # and the edge cells to drive back along when the node is done.
    stack = [(root, [adj.get(root, [])[k] for k in rng.permutation(len(adj.get(root, [])))], 0,
              None)]  # fmt: skip
    while stack:
        v, nbrs, k, back = stack.pop()
        while k < len(nbrs) and nbrs[k][0] in used_edges:
            k += 1
        if k == len(nbrs):
            if back is not None:
                pieces.append(back)
            continue
        i, w = nbrs[k]
        stack.append((v, nbrs, k + 1, back))
        used_edges.add(i)
        out = edge_cells(i, v)
        pieces.append(out)
        if w in visited:
            pieces.append(out[::-1])
            continue
        visited.add(w)
        wn = adj.get(w, [])
        stack.append((w, [wn[j] for j in rng.permutation(len(wn))], 0, out[::-1]))
    return np.concatenate(pieces)
