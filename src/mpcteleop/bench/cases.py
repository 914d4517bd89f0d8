"""Benchmark cases: a generated world, a randomly drawn operator and a simulation seed.

A case is made from one explicit integer, its case seed, and nothing else: the world kind
(and map file) and the operator from ``default_rng([case_seed, 0])`` and
``default_rng([case_seed, 1])``, the world itself from ``case_seed``
(:func:`~mpcteleop.sim.generator.generate_world`), the sonar noise of the run from
``case_seed``. A sweep runs every case with every method (a paired design: all methods meet
the same worlds, operators and noise). The held-out split is another seed range
(:data:`~mpcteleop.sim.generator.SPLIT_OFFSETS`).

Operators
---------
Drawn from the simulated operator models of :mod:`mpcteleop.sim.operators`, with parameters
scaled about the preset's :class:`~mpcteleop.params.OperatorParams` (so that they follow
its calibration):

- ``path`` (probability 1 - ``careless_share``): follows the intended path; look-ahead
  x U(0.6, 1.6), reaction delay x U(0.67, 2), hand stiffness x U(0.6, 1.4), damping
  x U(0.7, 1.3), planar force limit x U(0.7, 1.2) (0.3-0.8 m, 0.1-0.3 s with the defaults).
- ``careless``: pushes a constant force, the preset's push x U(0.6, 1.6) (2.4-6.4 N: up to
  beyond the device's 5 N rating, Table 6.1, as a heavy hand does), toward the goal
  (turning toward it with the hand's rotational stiffness), never looking at the walls.
  A sweep's ``push_n`` (LO, HI) draws the push uniformly in [LO, HI] N instead, from the
  same draw (the rest of every case is unchanged): hands that push far beyond what the
  device renders, up to the guard's ``watchdog.hand_force_max``.

Faults
------
With probability ``fault_share`` (a sweep setting, 0 by default) a case also carries one
fault of the ``[faults]`` group (:class:`~mpcteleop.params.FaultParams`), drawn from
``default_rng([case_seed, 2])`` uniformly among: the sonar stream stopping, 10 % echo
dropouts, 20 % solver failures, a 0.1 s NaN burst of the hand force, a silent hand-force
stream; the times are U(2, 12) s. Every method of the case meets the same fault.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Literal

import numpy as np

from ..errors import InputWarning, ScenarioError
from ..params import FaultParams, OperatorParams, SystemParams
from ..sim.generator import GeneratedWorld, GeneratorParams, generate_world
from ..sim.operators import CarelessOperator, Operator, PathOperator
from ..sim.world import load_world

__all__ = [
    "CARELESS_SHARE",
    "FAULT_KINDS",
    "Case",
    "OperatorSpec",
    "build_operator",
    "check_maps",
    "draw_case",
    "draw_faults",
    "draw_operator",
]

FAULT_KINDS = ("sonar_stop", "sonar_dropout", "solver_fail", "operator_nan", "operator_silent")

CARELESS_SHARE = 0.25


@dataclass(frozen=True, slots=True)
class OperatorSpec:
    """A simulated operator: its model and its parameters."""

    kind: Literal["path", "careless"]
    params: OperatorParams

    def describe(self) -> dict[str, Any]:
        """The drawn parameters, for the results file."""
        p = self.params
        if self.kind == "careless":
            return {"kind": self.kind, "push_n": p.push[0]}
        return {
            "kind": self.kind,
            "lookahead_m": p.lookahead_m,
            "reaction_delay_s": p.reaction_delay_s,
            "stiffness_n_m": p.stiffness[0],
            "force_limit_n": p.force_limit[0],
        }


def draw_operator(
    rng: np.random.Generator,
    base: OperatorParams,
    careless_share: float = CARELESS_SHARE,
    push_n: tuple[float, float] | None = None,
) -> OperatorSpec:
    """A random operator (module notes), its parameters drawn about ``base``; a careless
    one's push in ``push_n`` (LO, HI) [N] when given."""
    if rng.random() < careless_share:
        k = float(rng.uniform(0.6, 1.6))
        push = base.push[0] * k
        if push_n is not None:  # the same draw, mapped onto [LO, HI]
            push = push_n[0] + (k - 0.6) * (push_n[1] - push_n[0])
        return OperatorSpec("careless", replace(base, push=(push, 0.0, 0.0)))
    ks, kd = float(rng.uniform(0.6, 1.4)), float(rng.uniform(0.7, 1.3))
    kl = float(rng.uniform(0.7, 1.2))
    params = replace(
        base,
        lookahead_m=base.lookahead_m * float(rng.uniform(0.6, 1.6)),
        reaction_delay_s=base.reaction_delay_s * float(rng.uniform(2.0 / 3.0, 2.0)),
        stiffness=(base.stiffness[0] * ks, base.stiffness[1] * ks, base.stiffness[2] * ks),
        damping=(base.damping[0] * kd, base.damping[1] * kd, base.damping[2] * kd),
        force_limit=(base.force_limit[0] * kl, base.force_limit[1] * kl, base.force_limit[2]),
    )
    return OperatorSpec("path", params)


def draw_faults(rng: np.random.Generator) -> tuple[str, FaultParams]:
    """One fault of :data:`FAULT_KINDS` (module notes): its name and its parameters."""
    kind = str(FAULT_KINDS[int(rng.integers(len(FAULT_KINDS)))])
    t = float(rng.uniform(2.0, 12.0))
    faults = {
        "sonar_stop": FaultParams(sonar_stop_s=t),
        "sonar_dropout": FaultParams(sonar_dropout_prob=0.1),
        "solver_fail": FaultParams(solver_fail_prob=0.2),
        "operator_nan": FaultParams(operator_nan_s=t),
        "operator_silent": FaultParams(operator_silent_s=t),
    }[kind]
    return kind, faults


@dataclass(frozen=True, slots=True)
class Case:
    """One benchmark case (module notes).

    Attributes
    ----------
    seed : the case seed; also the world's seed and the run's seed
    kind : world kind
    map_file : the ``.map`` of a ``map`` world, else None
    operator : the drawn operator
    fault : name of the injected fault (``none``) and its parameters
    """

    seed: int
    kind: str
    map_file: str | None
    operator: OperatorSpec
    fault: str = "none"
    faults: FaultParams = field(default_factory=FaultParams)

    def world(self, params: GeneratorParams | None = None) -> GeneratedWorld:
        """The case's world (deterministic in the seed)."""
        return generate_world(self.kind, self.seed, params, self.map_file)


def draw_case(
    seed: int,
    kinds: tuple[str, ...],
    maps: tuple[str, ...],
    base: OperatorParams,
    fault_share: float = 0.0,
    push_n: tuple[float, float] | None = None,
    careless_share: float = CARELESS_SHARE,
) -> Case:
    """The case of ``seed``: kind uniform over ``kinds`` (``map``: a map uniform over ``maps``);
    the operator careless with probability ``careless_share``, its push in ``push_n`` (LO, HI)
    [N] when given.

    Raises
    ------
    ScenarioError
        If ``kinds`` is empty, or holds ``map`` while ``maps`` is empty.
    """
    if not kinds:
        raise ScenarioError("no world kinds to draw from")
    if "map" in kinds and not maps:
        raise ScenarioError("world kind 'map' needs at least one .map file")
    rng = np.random.default_rng([seed, 0])
    kind = str(kinds[int(rng.integers(len(kinds)))])
    map_file = str(maps[int(rng.integers(len(maps)))]) if kind == "map" else None
    operator = draw_operator(np.random.default_rng([seed, 1]), base, careless_share, push_n)
    case = Case(seed=seed, kind=kind, map_file=map_file, operator=operator)
    rng = np.random.default_rng([seed, 2])
    if fault_share > 0.0 and rng.random() < fault_share:
        fault, faults = draw_faults(rng)
        case = replace(case, fault=fault, faults=faults)
    return case


def check_maps(maps: Sequence[str]) -> None:
    """Read every map a sweep may draw, before any run: a bad one is refused up front.

    A map that fails in a worker would fail every case that draws it, one run at a time;
    read here it stops the sweep with one message naming the file and the line.

    Raises
    ------
    FormatError
        For a map that cannot be read or parsed (naming the file and the line).
    ScenarioError
        For a map without walls: there is nothing to generate a case in.
    """
    for path in maps:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", InputWarning)
            world = load_world(path)
        if world.walls.shape[0] == 0:
            raise ScenarioError(
                f"{path}: the map has no walls (no LINES rows); drop it from --maps"
            )
        for w in caught:  # the warnings of a map that is kept
            warnings.warn(w.message, w.category, stacklevel=2)


def build_operator(spec: OperatorSpec, world: GeneratedWorld, params: SystemParams) -> Operator:
    """The operator block of ``spec`` for ``world``."""
    w = world.world
    if w.start is None or w.path is None or w.goal is None:
        raise ScenarioError(f"world {w.name!r} lacks a start, path or goal")
    if spec.kind == "path":
        return PathOperator(
            spec.params, w.path, params.sim.tick_s, params.sim.operator_period_ticks
        )
    return CarelessOperator(spec.params, float(w.start[2]), target=w.goal)
