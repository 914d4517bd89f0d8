"""Built-in scenarios: a world, an intended path and the defaults of a run.

The thesis does not publish the geometry of its experiments (chapter 6); these worlds are
designed so that the same kind of events arise: an intended path that, driven without
assistance by an operator who does not look at the walls, ends in contact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ScenarioError
from ..params import OperatorParams
from .world import World

__all__ = ["SCENARIOS", "Scenario", "get_scenario"]


@dataclass(frozen=True)
class Scenario:
    """A named world with the defaults of a run."""

    name: str
    world: World
    duration_s: float
    assist: str  # the assistance the thesis used for this experiment
    description: str
    operator: OperatorParams | None = None  # the scenario's operator, if not the default


def _box(x0: float, y0: float, x1: float, y1: float) -> list[list[float]]:
    return [[x0, y0, x1, y0], [x1, y0, x1, y1], [x1, y1, x0, y1], [x0, y1, x0, y0]]


def _world(
    name: str,
    walls: list[list[float]],
    start: tuple[float, float, float],
    path: list[list[float]],
    description: str,
) -> World:
    return World(
        name=name,
        walls=np.asarray(walls, dtype=float).reshape(-1, 4),
        start=np.array([start[0], start[1], math.radians(start[2])]),
        goal=np.asarray(path[-1], dtype=float),
        path=np.asarray(path, dtype=float),
        description=description,
    )


def _empty() -> Scenario:
    world = _world(
        "empty",
        [],
        (0.0, 0.0, 0.0),
        [[0.0, 0.0], [8.0, 0.0]],
        "No walls: the assisted run must equal the unassisted one up to E14.",
    )
    return Scenario("empty", world, 12.0, "mpc-lines", world.description)


def _wall() -> Scenario:
    world = _world(
        "wall",
        [[3.0, -2.0, 3.0, 2.0]],
        (0.0, 0.0, 0.0),
        [[0.0, 0.0], [5.0, 0.0]],
        "Head-on approach to a wall 3 m ahead; the intended path goes through it.",
    )
    return Scenario("wall", world, 10.0, "mpc-lines", world.description)


def _corridor() -> Scenario:
    # A 1.4 m wide corridor; a box narrows it on the left. The operator swerves right around
    # the box too late and too tight: the path passes 0.15 m from it, inside the footprint.
    walls = [[0.0, -0.7, 9.0, -0.7], [0.0, 0.7, 9.0, 0.7], *_box(4.2, 0.1, 4.8, 0.7)]
    path = [[0.5, 0.0], [2.0, 0.3], [3.7, 0.3], [4.15, -0.05], [4.9, -0.05], [5.4, 0.0], [8.5, 0.0]]
    world = _world(
        "corridor",
        walls,
        (0.5, 0.0, 0.0),
        path,
        "Narrow corridor with a box on the left; the path swerves round it too tight.",
    )
    return Scenario("corridor", world, 20.0, "mpc-points", world.description)


def _corner() -> Scenario:
    # A room corner ahead-left: a wall across the way and one on the left meet at (4.0, 1.1);
    # the operator heads into the corner; the free side is to the right.
    walls = [[4.0, -2.5, 4.0, 1.1], [-0.5, 1.1, 4.0, 1.1], [-0.5, -2.5, 4.0, -2.5]]
    path = [[0.3, 0.0], [2.0, 0.3], [4.1, 1.0]]
    world = _world(
        "corner",
        walls,
        (0.3, 0.0, 10.0),
        path,
        "Toward a corner: walls ahead and on the left meet where the path ends.",
    )
    return Scenario("corner", world, 22.0, "mpc-lines", world.description)


def _arena() -> Scenario:
    # A 6 m x 4 m board arena. Boards across the route make the operator, who turns late
    # and never looks, drive at them head-on and brush along them.
    walls = [
        *_box(0.0, 0.0, 6.0, 4.0),
        [3.5, 0.0, 3.5, 1.6],  # board across the first leg
        [1.6, 2.4, 1.6, 4.0],  # board hanging from the top wall
        [4.2, 2.6, 5.2, 2.6],  # a free-standing board on the right
    ]
    path = [
        [0.5, 0.5],
        [3.55, 0.5],
        [2.9, 1.0],
        [2.9, 2.1],
        [5.55, 2.1],
        [5.6, 3.65],
        [1.95, 3.6],
        [1.72, 2.0],
        [0.5, 2.0],
        [0.5, 3.65],
    ]
    world = _world(
        "arena",
        walls,
        (0.5, 0.5, 0.0),
        path,
        "A board arena with several walls; the route turns late at boards and brushes along them.",
    )
    return Scenario("arena", world, 45.0, "mpc-lines", world.description)


SCENARIOS = {s.name: s for s in (_empty(), _wall(), _corridor(), _corner(), _arena())}


def get_scenario(name: str) -> Scenario:
    """The built-in scenario ``name``; :class:`ScenarioError` lists the known ones."""
    try:
        return SCENARIOS[name]
    except KeyError:
        raise ScenarioError(f"unknown scenario {name!r}; known: {', '.join(SCENARIOS)}") from None
