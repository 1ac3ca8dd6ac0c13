"""The built-in worlds.

Each function returns a :class:`~mapbench.worlds.geometry.World` with walls 0.2 m thick and a
start pose at least 0.4 m from every wall, so a robot of radius 0.26 m (the Pioneer 3-DX,
DESIGN section 6) starts clear. Every world is 10 to 21 m across: at 0.05 m its ideal map is at
most about 420 x 270 cells. Coordinates are metres with free space in the positive quadrant
(``star`` is centred on the origin); interior walls are the 0.2 m gaps between free polygons.
"""

from __future__ import annotations

import math

import numpy as np
from shapely.geometry import LineString, Point, Polygon

from mapbench.worlds.geometry import World

__all__ = ["BUILTIN", "cluttered", "corridor", "loop", "maze", "office", "star"]

#: Wall thickness of every built-in world [m].
WALL_M = 0.2

#: Seed of the built-in maze.
MAZE_SEED = 20070901


def _rect(x0: float, y0: float, x1: float, y1: float) -> list[tuple[float, float]]:
    return [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]


def _rect_dm(x0: int, y0: int, x1: int, y1: int) -> list[tuple[float, float]]:
    """A rectangle given in whole decimetres: each corner is the float nearest its value."""
    return _rect(x0 / 10, y0 / 10, x1 / 10, y1 / 10)


def star() -> World:
    """One star-shaped room with five points, after the star environment of Collins et al.

    The boundary alternates between five outer vertices (the points' tips) on a circle of
    radius 6.0 m and five inner vertices on a circle of 2.4 m, centred on the origin, one tip
    straight up. Each tip is an acute corner of 38.33 degrees and each inner vertex a reflex
    corner of 249.67 degrees (the ten angles sum to 8 x 180). A robot of radius 0.26 m fits
    into a point up to 0.79 m from its tip, 5.21 m from the centre, so it can drive 3.3 m
    into each point beyond the inner circle. The Voronoi graph has one hub at the centre
    (clearance 1.97 m, the start) and one branch into each point. About 12.6 x 12.0 m with
    walls.

    References
    ----------
    .. [1] T. Collins, J. J. Collins and C. Ryan, "Developing a Benchmarking Framework for Map
       Building Paradigms", Proc. 15th Mediterranean Conference on Control and Automation
       (2007).
    """
    outer_m, inner_m = 6.0, 2.4
    ring = []
    for k in range(10):
        radius = outer_m if k % 2 == 0 else inner_m
        angle = math.pi / 2 + k * math.pi / 5
        ring.append((radius * math.cos(angle), radius * math.sin(angle)))
    return World.from_polygons(
        "star",
        "a five-pointed star room: acute points, reflex inner corners, one Voronoi hub",
        free=[ring],
        wall_thickness_m=WALL_M,
        start=(0.0, 0.0, math.pi / 2),
    )


def corridor() -> World:
    """One long corridor 1.6 m wide: 14 m straight, a 45-degree bend, 7.4 m diagonally, a
    second 45-degree bend, then 5.4 m straight on; closed at both ends. Corners: 4 right
    (the ends), 2 obtuse (135 degrees, outside the bends), 2 reflex (225 degrees, inside).
    About 20.4 x 12.4 m with walls."""
    centreline = LineString([(0.0, 0.8), (14.0, 0.8), (19.2, 6.0), (19.2, 12.0)])
    free = centreline.buffer(0.8, cap_style="flat", join_style="mitre")
    return World.from_polygons(
        "corridor",
        "one long 1.6 m corridor with two 45-degree bends",
        free=[free],
        wall_thickness_m=WALL_M,
        start=(1.0, 0.8, 0.0),
    )


def office() -> World:
    """Eight rooms off a 2 m corridor, each with a 0.9 m door, and one 0.9 m door between two
    neighbouring rooms (so the Voronoi graph has a cycle). The corridor runs 19.8 m along x;
    four 4.8 x 4.0 m rooms lie below it and three rooms of 6.4 to 6.6 x 4.0 m above, behind
    0.2 m walls. Doors sit at the rooms' middles and near their corners. About 20.2 x 10.8 m
    with walls; the start is in the corridor, 1 m from its end."""
    # Every coordinate in decimetres, so edges that meet are the same float.
    free = [_rect_dm(0, 42, 198, 62)]
    door_dm = 9
    # (x0, x1, door offset from x0) of each room below and above the corridor [dm].
    below = [(0, 48, 3), (50, 98, 19), (100, 148, 36), (150, 198, 19)]
    above = [(0, 64, 27), (66, 132, 3), (134, 198, 52)]
    for x0, x1, offset in below:
        free.append(_rect_dm(x0, 0, x1, 40))
        free.append(_rect_dm(x0 + offset, 40, x0 + offset + door_dm, 42))
    for x0, x1, offset in above:
        free.append(_rect_dm(x0, 64, x1, 104))
        free.append(_rect_dm(x0 + offset, 62, x0 + offset + door_dm, 64))
    # Between the third and fourth rooms below.
    free.append(_rect_dm(148, 10, 150, 10 + door_dm))
    return World.from_polygons(
        "office",
        "eight rooms off a corridor through 0.9 m doors, two rooms joined",
        free=free,
        wall_thickness_m=WALL_M,
        start=(1.0, 5.2, 0.0),
    )


def loop() -> World:
    """A cycle of corridors around a solid 12 x 8.5 m block: the outer walls enclose 16 x 12 m;
    the corridors are 2 m wide at the sides and top and 1.5 m at the bottom. The block's
    interior is unknown in the ideal map. About 16.4 x 12.4 m with walls."""
    return World.from_polygons(
        "loop",
        "a ring of corridors around a solid block",
        free=[_rect(0.0, 0.0, 16.0, 12.0)],
        obstacles=[_rect(2.0, 1.5, 14.0, 10.0)],
        wall_thickness_m=WALL_M,
        start=(1.0, 6.0, math.pi / 2),
    )


def _box(cx: float, cy: float, w: float, h: float, yaw_rad: float = 0.0) -> Polygon:
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    pts = [(dx, dy) for dx, dy in ((-w, -h), (w, -h), (w, h), (-w, h))]
    return Polygon([(cx + c * dx / 2 - s * dy / 2, cy + s * dx / 2 + c * dy / 2) for dx, dy in pts])


def cluttered() -> World:
    """A 14 x 10 m room with scattered clutter at fixed places: four boxes (one turned by 30
    degrees), a cabinet in a corner, and five round pillars of radius 0.3 m (16-sided). Gaps
    between obstacles and walls are at least 1 m. About 14.4 x 10.4 m with walls."""
    boxes = [
        _box(3.25, 2.5, 1.5, 1.0),
        _box(7.25, 7.0, 2.5, 1.0),
        _box(10.75, 2.75, 1.5, 1.5),
        _box(6.5, 3.5, 1.2, 1.2, math.radians(30)),
        Polygon(_rect(12.8, 0.0, 14.0, 1.2)),  # a cabinet in the corner, part of the walls
    ]
    pillars = [
        Point(x, y).buffer(0.3, quad_segs=4)
        for x, y in ((2.5, 6.5), (4.5, 8.5), (9.0, 5.0), (11.5, 7.5), (12.5, 4.5))
    ]
    return World.from_polygons(
        "cluttered",
        "a room with scattered boxes and round pillars",
        free=[_rect(0.0, 0.0, 14.0, 10.0)],
        obstacles=[*boxes, *pillars],
        wall_thickness_m=WALL_M,
        start=(1.0, 1.0, 0.0),
    )


def maze_passages(cols: int, rows: int, seed: int) -> list[tuple[tuple[int, int], tuple[int, int]]]:
    """The passages of a perfect maze on ``cols`` x ``rows`` cells: a spanning tree of the grid
    graph, carved by a depth-first search (recursive backtracker) from cell ``(0, 0)``.

    Each step picks among the unvisited neighbours, listed east, north, west, south, by the raw
    64-bit output of numpy's ``default_rng(seed)`` (PCG64) modulo their number. The raw stream
    is fixed for a given seed on every platform and numpy version, which
    ``Generator.integers`` does not promise, so every install carves the same maze.

    Returns
    -------
    list of ((col, row), (col, row))
        Pairs of neighbouring cells joined by a passage, in carving order.
    """
    raw = np.random.default_rng(seed).bit_generator
    visited = {(0, 0)}
    stack = [(0, 0)]
    passages = []
    while stack:
        c, r = stack[-1]
        options = [
            (c + dc, r + dr)
            for dc, dr in ((1, 0), (0, 1), (-1, 0), (0, -1))
            if 0 <= c + dc < cols and 0 <= r + dr < rows and (c + dc, r + dr) not in visited
        ]
        if not options:
            stack.pop()
            continue
        nxt = options[int(raw.random_raw()) % len(options)]
        visited.add(nxt)
        passages.append(((c, r), nxt))
        stack.append(nxt)
    return passages


def maze(*, cols: int = 8, rows: int = 8, seed: int = MAZE_SEED) -> World:
    """A perfect maze (exactly one path between any two cells) on 1.2 m cells, 8 x 8 by
    default, carved by :func:`maze_passages` from a fixed seed.

    Cell ``(c, r)`` is the free square ``[1.2 c + 0.1, 1.2 c + 1.1] x [1.2 r + 0.1, 1.2 r + 1.1]``:
    corridors 1.0 m wide between walls 0.2 m thick centred on multiples of 1.2 m. The start is
    the centre of cell (0, 0), 0.5 m from its walls. 8 x 8 cells make 9.8 x 9.8 m with walls
    (6 x 6 would be only 7.4 m across).
    """
    # In decimetres, so the edges where squares and openings meet are the same float.
    pitch_dm, half_dm = 12, 5
    free = []
    for c in range(cols):
        for r in range(rows):
            x, y = pitch_dm * c + pitch_dm // 2, pitch_dm * r + pitch_dm // 2
            free.append(_rect_dm(x - half_dm, y - half_dm, x + half_dm, y + half_dm))
    for (c0, r0), (c1, r1) in maze_passages(cols, rows, seed):
        # The 0.2 m x 1.0 m opening between the two cells' squares.
        x = pitch_dm * min(c0, c1) + pitch_dm // 2
        y = pitch_dm * min(r0, r1) + pitch_dm // 2
        if r0 == r1:
            free.append(_rect_dm(x + half_dm, y - half_dm, x + pitch_dm - half_dm, y + half_dm))
        else:
            free.append(_rect_dm(x - half_dm, y + half_dm, x + half_dm, y + pitch_dm - half_dm))
    return World.from_polygons(
        "maze",
        f"a perfect {cols} x {rows} maze of 1.2 m cells (seed {seed})",
        free=free,
        wall_thickness_m=WALL_M,
        start=(0.6, 0.6, 0.0),
    )


#: Every built-in world's constructor, by name.
BUILTIN = {
    "cluttered": cluttered,
    "corridor": corridor,
    "loop": loop,
    "maze": maze,
    "office": office,
    "star": star,
}
