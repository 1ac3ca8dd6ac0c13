"""Policies of the pursuit-evasion game, pluggable like map builders (``"module:Class"``).

Built-in policies run in Rust (their ``kernel`` names the Rust policy; the rules are in
``mapbench_core::pursuit``):

========================  =======  ==================================================
name                      role     what it does
========================  =======  ==================================================
``random``                pursuer  a uniformly random step its map allows
``greedy``                pursuer  to the evader when seen, else to its last seen cell,
                                   else to the belief's mode
``information``           pursuer  to the evader when seen, else to the nearby cell whose
                                   view cuts the belief's expected entropy most per step
``static``                evader   never moves
``random``                evader   a uniformly random direction (the statistical baseline
                                   of Mansfield, Collins, Eaton and Haskett, 2004)
``flee``                  evader   when it sees the pursuer, the step that maximises its
                                   shortest-path distance from it; else random
========================  =======  ==================================================

A user policy is a class with ``act(view) -> int`` (a direction: 0 stay, 1 north = row + 1,
2 south, 3 east = col + 1, 4 west, on the game grid) and optionally ``reset(seed, episode)``
and a ``name``; it is made with no arguments. ``view`` is a :class:`View`. Episodes with a
user policy step from Python, so they are slower than the built-in ones.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, ClassVar

import numpy as np
from numpy.typing import NDArray

from mapbench.checks import import_class
from mapbench.errors import InvalidInputError, MapbenchError

if TYPE_CHECKING:
    from mapbench._core import PursuitGame

__all__ = [
    "EVADERS",
    "PURSUERS",
    "FleeingEvader",
    "GreedyPursuer",
    "InformationPursuer",
    "Policy",
    "RandomWalkEvader",
    "RandomWalkPursuer",
    "StaticEvader",
    "View",
    "policy",
]


class Policy:
    """Base of the policies: ``kernel`` names a built-in Rust policy; a policy that acts from
    Python (``kernel`` None) defines ``act(view) -> int``, the direction to step in (0..4) at
    the time steps where it moves (checked when the policy is given)."""

    name: ClassVar[str] = "policy"
    role: ClassVar[str] = "pursuer"
    kernel: ClassVar[str | None] = None

    def reset(self, seed: int, episode: int) -> None:
        """Called before each episode."""


class RandomWalkPursuer(Policy):
    """A uniformly random step among those its map allows (the random-walk baseline)."""

    name, role, kernel = "random", "pursuer", "random"


class GreedyPursuer(Policy):
    """To the evader when seen, else to where it was last seen, else to the belief's mode,
    by the shortest path on its map."""

    name, role, kernel = "greedy", "pursuer", "greedy"


class InformationPursuer(Policy):
    """To the evader when seen, else to the cell within twice the sensor range whose view
    cuts the belief's expected entropy most per step of path (the expected information of
    seeing or not, ``-sum_V p log2 p - (1 - P) log2 (1 - P)``)."""

    name, role, kernel = "information", "pursuer", "information"


class StaticEvader(Policy):
    """Never moves."""

    name, role, kernel = "static", "evader", "static"


class RandomWalkEvader(Policy):
    """A uniformly random direction each step, staying when a wall blocks it: the statistical
    baseline of L. Mansfield, T. Collins, E. Eaton and B. Haskett, "Developing a Statistical
    Baseline for Robot Pursuit and Evasion" (2004)."""

    name, role, kernel = "random", "evader", "random"


class FleeingEvader(Policy):
    """When it sees the pursuer, the step (or staying) that maximises its shortest-path
    distance from the pursuer on the ideal map; a random walk otherwise."""

    name, role, kernel = "flee", "evader", "flee"


#: The built-in policies by role and name.
PURSUERS: dict[str, type[Policy]] = {
    c.name: c for c in (RandomWalkPursuer, GreedyPursuer, InformationPursuer)
}
EVADERS: dict[str, type[Policy]] = {
    c.name: c for c in (StaticEvader, RandomWalkEvader, FleeingEvader)
}


class View:
    """What a policy sees of the game at a time step: its own cell, the other agent's cell
    when in sight (else None), its map's traversable game cells, and (for the pursuer) the
    belief."""

    def __init__(self, game: PursuitGame, role: str) -> None:
        self._game = game
        self.role = role
        self._trav = game.traversable(ideal=(role == "evader"))

    @property
    def t(self) -> int:
        """The time step."""
        return int(self._game.t)

    @property
    def cell(self) -> tuple[int, int]:
        """Its own game cell (row, col)."""
        g = self._game
        return tuple(g.pursuer if self.role == "pursuer" else g.evader)  # type: ignore[return-value]

    @property
    def other(self) -> tuple[int, int] | None:
        """The other agent's cell when in sight, else None."""
        g = self._game
        if not g.seen:
            return None
        return tuple(g.evader if self.role == "pursuer" else g.pursuer)  # type: ignore[return-value]

    @property
    def traversable(self) -> NDArray[np.uint8]:
        """The game cells its map lets it stand on (rows, cols)."""
        return self._trav

    def belief(self) -> NDArray[np.float32]:
        """The pursuer's belief over the evader's cell (rows, cols), summing to 1."""
        if self.role != "pursuer":
            raise MapbenchError("only the pursuer keeps a belief")
        return self._game.belief()


def _load(spec: str) -> type:
    obj = import_class(spec, "policy")
    if getattr(obj, "kernel", None) is None and not callable(getattr(obj, "act", None)):
        raise MapbenchError(f"{spec!r} is not a policy: it has no act(view) method")
    return obj


def policy(spec: str | Policy, role: str) -> Policy:
    """A policy for ``role`` ("pursuer" or "evader"): a built-in name, ``"module:Class"``,
    or an instance (returned as is).

    Examples
    --------
    >>> policy("greedy", "pursuer").kernel
    'greedy'
    >>> policy("mapbench.pursuit.policies:FleeingEvader", "evader").name
    'flee'
    """
    if role not in ("pursuer", "evader"):
        raise InvalidInputError(f"role must be 'pursuer' or 'evader', got {role!r}")
    if not isinstance(spec, str):
        if getattr(spec, "kernel", None) is None and not callable(getattr(spec, "act", None)):
            raise InvalidInputError(f"the {role} policy {spec!r} has no act(view) method")
        return spec
    known = PURSUERS if role == "pursuer" else EVADERS
    if spec in known:
        return known[spec]()
    if ":" not in spec:
        raise InvalidInputError(
            f"unknown {role} policy {spec!r}; known: {', '.join(known)} (or 'module:Class')"
        )
    cls = _load(spec)
    made = cls()
    kernel = getattr(made, "kernel", None)
    if kernel is not None and kernel not in known:
        raise MapbenchError(f"{spec!r} names the {kernel!r} kernel, not one of the {role}'s")
    if not hasattr(made, "reset"):
        made.reset = lambda seed, episode: None
    if not hasattr(made, "name"):
        made.name = spec
    return made
