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
    # A 1.4 m wide corridor; a box narrows it on the left; the path hugs the left wall.
    walls = [[0.0, -0.7, 9.0, -0.7], [0.0, 0.7, 9.0, 0.7], *_box(4.2, 0.1, 4.8, 0.7)]
    path = [[0.5, 0.0], [2.0, 0.3], [8.5, 0.3]]
    world = _world(
        "corridor",
        walls,
        (0.5, 0.0, 0.0),
        path,
        "Narrow corridor with a box on the left; the path runs into the box.",
    )
    return Scenario("corridor", world, 20.0, "mpc-points", world.description)


def _corner() -> Scenario:
    # An L-shaped hallway turning left; the operator cuts the inner corner.
    walls = [
        [0.0, -0.8, 4.0, -0.8],
        [4.0, -0.8, 4.0, 4.0],  # outer wall
        [0.0, 0.8, 2.4, 0.8],
        [2.4, 0.8, 2.4, 4.0],  # inner wall and corner at (2.4, 0.8)
    ]
    path = [[0.5, 0.0], [2.5, 0.1], [3.2, 1.0], [3.2, 3.5]]
    world = _world(
        "corner",
        walls,
        (0.5, 0.0, 0.0),
        path,
        "Toward a corner; the path cuts the inner corner of an L-turn.",
    )
    return Scenario("corner", world, 20.0, "mpc-lines", world.description)


def _arena() -> Scenario:
    walls = [
        *_box(0.0, 0.0, 5.0, 4.0),
        [2.0, 0.0, 2.0, 1.8],
        [3.2, 4.0, 3.2, 2.2],
        [0.0, 2.6, 1.0, 2.6],
    ]
    path = [
        [0.6, 0.6],
        [1.7, 1.6],
        [2.6, 2.2],
        [3.4, 1.6],
        [4.6, 0.6],
        [4.6, 3.5],
        [2.2, 3.0],
        [0.6, 3.5],
    ]
    world = _world(
        "arena",
        walls,
        (0.6, 0.6, 45.0),
        path,
        "A board arena with several walls; the path grazes boards and corners.",
    )
    return Scenario("arena", world, 45.0, "mpc-lines", world.description)


SCENARIOS = {s.name: s for s in (_empty(), _wall(), _corridor(), _corner(), _arena())}


def get_scenario(name: str) -> Scenario:
    """The built-in scenario ``name``; :class:`ScenarioError` lists the known ones."""
    try:
        return SCENARIOS[name]
    except KeyError:
        raise ScenarioError(f"unknown scenario {name!r}; known: {', '.join(SCENARIOS)}") from None
