"""The pursuit-evasion game (DESIGN section 13): settings, the game on a pair of maps, and
episodes played with built-in or user policies.

The game runs in Rust (:class:`mapbench._core.PursuitGame`; the rules, the coarse game grid
and the belief are documented in the Rust module ``mapbench_core::pursuit``). In short: the
game is played on a coarse grid whose cell is at most the robot's radius (``k x k`` map
cells); a coarse cell is traversable when the map cell at its centre is in the robot's
configuration space (:func:`mapbench.kernels.traversable`), so a step between two
traversable neighbours never crosses a wall. The pursuer plans on its map (the built map, or
the ideal for the reference), the evader on the ideal; moves are checked against the ideal
(a refused pursuer step is a bump), and so are sight and tags (line of sight on the ideal's
occupied cells). The pursuer keeps a grid belief over the evader's cell on its own map.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from mapbench.errors import InvalidInputError
from mapbench.grid import OccupancyGrid

if TYPE_CHECKING:
    from mapbench._core import PursuitGame
    from mapbench.pursuit.policies import Policy

__all__ = ["Episodes", "PursuitSettings", "Trace", "make_game", "play", "trace"]

#: The most episodes and time steps one call plays (their entropy traces are kept).
MAX_EPISODES = 1_000_000
MAX_STEPS = 10_000_000


@dataclass(frozen=True)
class PursuitSettings:
    """The game's settings, SI units.

    Attributes
    ----------
    duration_s, rate_hz : float
        Episode length and time steps per second (``round(duration_s * rate_hz)`` steps).
    pursuer_speed_mps, evader_speed_mps : float
        Top speeds; each at most one game cell per time step.
    robot_radius_m : float
        Radius of both discs: the clearance of the configuration space.
    sensor_range_m : float
        The pursuer sees the evader (and the evader the pursuer) within this distance, with
        line of sight.
    tag_distance_m : float
        A tag: within this distance, with line of sight.
    min_separation_m : float
        Least straight-line distance between the start cells.
    cell_m : float or None
        Side of a game cell; default the robot's radius. Rounded down to whole map cells (at
        least one).
    unknown_traversable : bool
        Whether the pursuer plans through its map's unknown cells.
    """

    duration_s: float = 120.0
    rate_hz: float = 10.0
    pursuer_speed_mps: float = 0.3
    evader_speed_mps: float = 0.2
    robot_radius_m: float = 0.26
    sensor_range_m: float = 5.0
    tag_distance_m: float = 1.0
    min_separation_m: float = 5.0
    cell_m: float | None = None
    unknown_traversable: bool = False

    def __post_init__(self) -> None:
        for name in (
            "duration_s",
            "rate_hz",
            "pursuer_speed_mps",
            "evader_speed_mps",
            "robot_radius_m",
            "sensor_range_m",
            "tag_distance_m",
            "min_separation_m",
        ):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise InvalidInputError(
                    f"pursuit setting {name} must be a finite number, got {v!r}"
                )
            if v < 0 or (v == 0 and name in ("rate_hz", "robot_radius_m")):
                raise InvalidInputError(f"pursuit setting {name} must be > 0, got {v!r}")
        if self.cell_m is not None and not (
            isinstance(self.cell_m, (int, float)) and math.isfinite(self.cell_m) and self.cell_m > 0
        ):
            raise InvalidInputError(f"pursuit setting cell_m must be > 0, got {self.cell_m!r}")
        if self.steps > MAX_STEPS:
            raise InvalidInputError(
                f"an episode of {self.duration_s} s at {self.rate_hz} Hz has {self.steps} time "
                f"steps, more than {MAX_STEPS}"
            )

    @property
    def steps(self) -> int:
        """Time steps per episode."""
        return round(self.duration_s * self.rate_hz)

    @property
    def dt_s(self) -> float:
        """The time step [s]."""
        return 1.0 / self.rate_hz

    def factor(self, resolution_m: float) -> int:
        """Map cells per game cell side: ``floor(cell_m / resolution_m)``, at least 1."""
        cell = self.robot_radius_m if self.cell_m is None else self.cell_m
        return max(1, math.floor(cell / resolution_m + 1e-9))

    def to_dict(self) -> dict[str, Any]:
        """Plain values."""
        return asdict(self)


def _masks(grid: OccupancyGrid, settings: PursuitSettings, *, unknown: bool) -> tuple[Any, Any]:
    from mapbench.kernels import traversable

    clear = traversable(grid, robot_radius_m=settings.robot_radius_m, unknown_traversable=unknown)
    return clear.view(np.uint8), np.ascontiguousarray(grid.occupied, dtype=np.uint8)


def make_game(
    grid: OccupancyGrid,
    ideal: OccupancyGrid,
    settings: PursuitSettings | None = None,
    *,
    pursuer: str = "greedy",
    evader: str = "flee",
) -> PursuitGame:
    """The Rust game on ``grid`` (the pursuer's map, put on the ideal's grid) and ``ideal``
    (the truth), with the
    built-in policy kernels ``pursuer`` and ``evader`` (see :mod:`mapbench.pursuit.policies`).

    Raises
    ------
    InvalidInputError
        When a speed exceeds one game cell per time step or the ideal map has no room for a
        game.
    MapbenchError
        When the map does not overlap the ideal map (see
        :func:`mapbench.metrics.common.on_ideal_grid`, which puts it on the ideal's grid).
    """
    from mapbench._core import PursuitGame
    from mapbench.metrics.common import on_ideal_grid

    s = settings or PursuitSettings()
    # A built map covers what its robot saw: it is put on the ideal's grid (nearest cell,
    # unknown where it says nothing), as the scores do.
    grid = on_ideal_grid(ideal, grid)
    res = ideal.resolution_m
    k = s.factor(res)
    cell = k * res
    ic, io = _masks(ideal, s, unknown=False)
    if grid.same_cells(ideal) and not s.unknown_traversable:
        mc, mo = ic, io  # the reference game: the pursuer's map is the ideal
    else:
        mc, mo = _masks(grid, s, unknown=s.unknown_traversable)
    for name, v in (
        ("pursuer_speed_mps", s.pursuer_speed_mps),
        ("evader_speed_mps", s.evader_speed_mps),
    ):
        if v * s.dt_s > cell + 1e-12:
            raise InvalidInputError(
                f"pursuit setting {name} = {v} m/s moves more than one game cell ({cell:g} m) "
                f"per time step of {s.dt_s:g} s; lower it or raise rate_hz"
            )
    values = {
        "steps": float(s.steps),
        "pursuer_rate": min(1.0, s.pursuer_speed_mps * s.dt_s / cell),
        "evader_rate": min(1.0, s.evader_speed_mps * s.dt_s / cell),
        "sensor_range": s.sensor_range_m / res,
        "tag_distance": s.tag_distance_m / res,
        "min_separation": s.min_separation_m / res,
    }
    return PursuitGame(ic, mc, io, mo, k, values, pursuer, evader)


@dataclass(frozen=True, eq=False)
class Episodes:
    """Episodes played on one map.

    Attributes
    ----------
    tag_steps : (N,) ndarray of int64
        Time step of each tag, -1 when the episode ran out (censored).
    bumps, seen_steps : (N,) ndarray of int64
        The pursuer's bumps into the ideal's walls; time steps it saw the evader.
    starts : (N, 4) ndarray of int64
        Game cells (row, col) of the pursuer's and the evader's starts.
    entropy_bits : (N, steps + 1) ndarray of float32
        Belief entropy after each time step's observation; 0 after a tag (found).
    settings : PursuitSettings
    pursuer, evader : str
        The policies' names.
    seed : int
    """

    tag_steps: NDArray[np.int64]
    bumps: NDArray[np.int64]
    seen_steps: NDArray[np.int64]
    starts: NDArray[np.int64]
    entropy_bits: NDArray[np.float32]
    settings: PursuitSettings
    pursuer: str
    evader: str
    seed: int

    @property
    def count(self) -> int:
        """Episodes played."""
        return len(self.tag_steps)

    @property
    def tagged(self) -> NDArray[np.bool_]:
        """Whether each episode ended in a tag."""
        return self.tag_steps >= 0

    @property
    def times_s(self) -> NDArray[np.float64]:
        """Time to tag [s], the episode's duration for a censored one (see :attr:`tagged`)."""
        steps = np.where(self.tagged, self.tag_steps, self.settings.steps)
        return steps * self.settings.dt_s


def _check_count(episodes: int, seed: int) -> None:
    if (
        isinstance(episodes, bool)
        or not isinstance(episodes, int)
        or not 1 <= episodes <= MAX_EPISODES
    ):
        raise InvalidInputError(
            f"episodes must be an integer in 1..{MAX_EPISODES}, got {episodes!r}"
        )
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**63:
        raise InvalidInputError(f"seed must be an integer in 0..2**63 - 1, got {seed!r}")


def play(
    grid: OccupancyGrid,
    ideal: OccupancyGrid,
    *,
    pursuer: str | Policy = "greedy",
    evader: str | Policy = "flee",
    episodes: int = 100,
    seed: int = 0,
    settings: PursuitSettings | None = None,
) -> Episodes:
    """Plays ``episodes`` seeded episodes with the pursuer on ``grid`` and the evader on
    ``ideal``.

    Episode ``i`` of seed ``s`` draws its start cells from ``(s, i)`` alone (uniformly in the
    ideal's largest connected game space, at least ``min_separation_m`` apart), so the runs on
    a built map and on the ideal with the same seed play the same starts, and an episode is
    the same whatever other episodes are played. Policies are names or instances (see
    :func:`mapbench.pursuit.policies.policy`); built-in ones run entirely in Rust, a user
    policy steps from Python.
    """
    from mapbench.pursuit.policies import policy

    _check_count(episodes, seed)
    s = settings or PursuitSettings()
    p, e = policy(pursuer, "pursuer"), policy(evader, "evader")
    game = make_game(grid, ideal, s, pursuer=_kernel(p) or "random", evader=_kernel(e) or "static")
    if _kernel(p) is not None and _kernel(e) is not None:
        tags, bumps, seen, starts, ent = game.play(seed, 0, episodes)
    else:
        n1 = s.steps + 1
        tags = np.full(episodes, -1, dtype=np.int64)
        bumps = np.zeros(episodes, dtype=np.int64)
        seen = np.zeros(episodes, dtype=np.int64)
        starts = np.zeros((episodes, 4), dtype=np.int64)
        ent = np.zeros((episodes, n1), dtype=np.float32)
        for i in range(episodes):
            starts[i] = _run_stepped(game, p, e, seed, i)
            trace_i = game.entropy_trace
            ent[i, : len(trace_i)] = trace_i
            tags[i] = game.t if game.tagged else -1
            bumps[i], seen[i] = game.bumps, game.seen_steps
    return Episodes(tags, bumps, seen, starts, ent, s, p.name, e.name, seed)


def _run_stepped(
    game: PursuitGame, p: Policy, e: Policy, seed: int, episode: int, on_step: Any = None
) -> tuple[int, int, int, int]:
    from mapbench.pursuit.policies import View

    game.reset(seed, episode)
    start = (*game.pursuer, *game.evader)
    p.reset(seed, episode)
    e.reset(seed, episode)
    pv, ev = View(game, "pursuer"), View(game, "evader")
    if on_step is not None:
        on_step(game)
    while not game.done:
        pm, em = game.moves_now()
        pd = _direction(p.act(pv), "pursuer") if pm and _kernel(p) is None else None
        ed = _direction(e.act(ev), "evader") if em and _kernel(e) is None else None
        game.step(pd, ed)
        if on_step is not None:
            on_step(game)
    return start


def _direction(d: Any, who: str) -> int:
    if isinstance(d, bool) or not isinstance(d, (int, np.integer)) or not 0 <= int(d) <= 4:
        raise InvalidInputError(f"the {who} policy's act() must return a direction 0..4, got {d!r}")
    return int(d)


@dataclass(frozen=True, eq=False)
class Trace:
    """One episode step by step, for figures.

    Attributes
    ----------
    pursuer_xy, evader_xy : (T, 2) ndarray of float64
        World positions [m] of the game cells' centres at each time step.
    seen : (T,) ndarray of bool
    entropy_bits : (T,) ndarray of float64
    snapshots : list of (int, ndarray)
        ``(time step, belief)`` with the belief on the game grid (rows, cols).
    game_spec : GridSpec
        The game grid (coarse cells) in the world.
    tagged : bool
    bumps : int
    dt_s : float
        The time step.
    """

    pursuer_xy: NDArray[np.float64]
    evader_xy: NDArray[np.float64]
    seen: NDArray[np.bool_]
    entropy_bits: NDArray[np.float64]
    snapshots: list[tuple[int, NDArray[np.float32]]] = field(repr=False)
    game_spec: Any
    tagged: bool
    bumps: int
    dt_s: float


def trace(
    grid: OccupancyGrid,
    ideal: OccupancyGrid,
    *,
    pursuer: str | Policy = "greedy",
    evader: str | Policy = "flee",
    seed: int = 0,
    episode: int = 0,
    settings: PursuitSettings | None = None,
    snapshots: int = 4,
) -> Trace:
    """Plays episode ``episode`` of ``seed`` (the same as in :func:`play`) step by step and
    records both paths, sight, entropy and ``snapshots`` beliefs evenly over the episode."""
    from mapbench.grid import GridSpec
    from mapbench.pursuit.policies import policy

    _check_count(1, seed)
    s = settings or PursuitSettings()
    p, e = policy(pursuer, "pursuer"), policy(evader, "evader")
    game = make_game(grid, ideal, s, pursuer=_kernel(p) or "random", evader=_kernel(e) or "static")
    at = set(np.linspace(0, s.steps, max(1, snapshots)).round().astype(int).tolist())
    cells: list[tuple[tuple[int, int], tuple[int, int], bool]] = []
    snaps: list[tuple[int, NDArray[np.float32]]] = []

    def record(g: PursuitGame) -> None:
        cells.append((g.pursuer, g.evader, g.seen))
        if g.t in at or g.done:
            snaps.append((g.t, g.belief()))

    _run_stepped(game, p, e, seed, episode, record)
    k = game.k
    sp = ideal.spec
    rows, cols = game.shape
    gspec = GridSpec(
        sp.resolution_m * k, sp.origin_x_m, sp.origin_y_m, sp.origin_yaw_rad, rows, cols
    )
    arr = np.array([[*a, *b] for a, b, _ in cells], dtype=np.int64)
    # A game cell's centre is the map cell at (i k + k // 2, j k + k // 2), clamped.
    fr = np.minimum(arr * k + k // 2, [sp.rows - 1, sp.cols - 1, sp.rows - 1, sp.cols - 1])
    pxy = np.column_stack(sp.cell_to_world(fr[:, 0], fr[:, 1]))
    exy = np.column_stack(sp.cell_to_world(fr[:, 2], fr[:, 3]))
    return Trace(
        pxy,
        exy,
        np.array([c[2] for c in cells]),
        np.asarray(game.entropy_trace, dtype=np.float64),
        snaps,
        gspec,
        bool(game.tagged),
        int(game.bumps),
        s.dt_s,
    )


def _kernel(p: Any) -> str | None:
    return getattr(p, "kernel", None)
