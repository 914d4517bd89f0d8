"""Build and run one simulation from names and files: what ``mpcteleop simulate`` does."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..avoidance.base import Assistance
from ..avoidance.registry import make_assist
from ..errors import ConfigError, ScenarioError
from ..params import MAX_RUN_DURATION_S, OperatorParams, SystemParams
from .loop import RunInfo, run
from .operators import CarelessOperator, Operator, PathOperator, ReplayOperator, read_hand_csv
from .scenarios import get_scenario
from .snapshot import Snapshot
from .trace import Trace
from .world import World, check_start, load_world

__all__ = [
    "RunSpec",
    "check_duration",
    "check_seed",
    "make_operator",
    "resolve_world",
    "simulate",
    "world_manifest",
]


@dataclass(frozen=True)
class RunSpec:
    """What to run: a scenario name or a world file, the assistance, the operator, the seed."""

    scenario: str | None = None
    world_file: str | None = None
    start: tuple[float, float, float] | None = None  # x [m], y [m], theta [rad]
    assist: str = "none"
    operator: str = "path"  # path | careless | replay:FILE
    duration_s: float | None = None
    seed: int = 0


def check_duration(
    duration_s: float, params: SystemParams, name: str = "duration_s", assisted: bool = True
) -> None:
    """Reject a run duration that cannot be simulated or would mean nothing.

    A run lasts at least one tick and at most :data:`~mpcteleop.params.MAX_RUN_DURATION_S`;
    an assisted run must outlast the solver latency, or no command ever applies.

    Raises
    ------
    ConfigError
        Naming ``name`` (``--duration`` at the command line) and the value.
    """
    tick = params.sim.tick_s
    if not (math.isfinite(duration_s) and tick <= duration_s <= MAX_RUN_DURATION_S):
        raise ConfigError(
            f"{name} {duration_s:g}: a run lasts from one tick (sim.tick_s = {tick:g} s) "
            f"to a day ({MAX_RUN_DURATION_S:g} s)"
        )
    latency = params.mpc.latency_s
    if assisted and latency >= duration_s:
        raise ConfigError(
            f"{name} {duration_s:g}: an assisted run must outlast the solver latency "
            f"(mpc.latency_s = {latency:g} s), or the assistance never acts"
        )


def check_seed(seed: int, name: str = "seed") -> None:
    """Reject a seed numpy cannot use: seeds are non-negative integers."""
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"{name} {seed!r}: must be a non-negative integer")


def resolve_world(spec: RunSpec, params: SystemParams) -> tuple[World, float, str]:
    """The world, the default duration and the label of a run.

    Raises
    ------
    ScenarioError
        For an unknown scenario, a world without a start pose, or a start pose that is
        implausible or puts the footprint (``params.robot.radius_m``) into a wall
        (:func:`~mpcteleop.sim.world.check_start`).
    FormatError
        For a world file that cannot be read.
    """
    world, duration, label, _ = _resolve(spec, params)
    return world, duration, label


def _resolve(
    spec: RunSpec, params: SystemParams
) -> tuple[World, float, str, OperatorParams | None]:
    if (spec.scenario is None) == (spec.world_file is None):
        raise ScenarioError("give exactly one of a scenario name or a world file")
    if spec.scenario is not None:
        sc = get_scenario(spec.scenario)
        world, duration, label, operator = sc.world, sc.duration_s, sc.name, sc.operator
    else:
        world = load_world(str(spec.world_file))
        duration, label, operator = 30.0, world.name, None
    if spec.start is not None:
        world = world.with_start(np.asarray(spec.start, dtype=float), origin="--start")
    if world.start is None:
        raise ScenarioError(
            f"world {spec.world_file} has no start pose (no Cairn: RobotHome); "
            "pass --start X,Y,THETA_DEG"
        )
    check_start(world, params.robot.radius_m)
    return world, duration, label, operator


def world_manifest(world: World) -> dict[str, Any]:
    """The manifest's record of what a run started from.

    ``world_file``: ``{path, sha256}`` of the world file (None for a built-in scenario);
    ``start``: the start pose ``{x_m, y_m, theta_rad}`` and its ``source``
    (``--start``, ``Cairn: RobotHome``, ``start`` for a world file's key, ``scenario``).
    """
    file = world.file
    start = world.start
    return {
        "world_file": None if file is None else {"path": file.path, "sha256": file.sha256},
        "start": None
        if start is None
        else {
            "x_m": float(start[0]),
            "y_m": float(start[1]),
            "theta_rad": float(start[2]),
            "source": world.start_origin or "scenario",
        },
    }


def make_operator(spec: str, world: World, params: SystemParams) -> Operator:
    """Build the operator ``path``, ``careless`` or ``replay:FILE``."""
    start = world.start
    if start is None:
        raise ScenarioError("an operator needs a start pose")
    if spec == "path":
        if world.path is None:
            raise ScenarioError(
                f"world {world.name!r} has no intended path; use --operator careless or replay:FILE"
            )
        return PathOperator(
            params.operator, world.path, params.sim.tick_s, params.sim.operator_period_ticks
        )
    if spec == "careless":
        return CarelessOperator(params.operator, float(start[2]))
    if spec.startswith("replay:"):
        times, forces, clutch = read_hand_csv(spec.removeprefix("replay:"))
        return ReplayOperator(times, forces, clutch)
    raise ScenarioError(f"unknown operator {spec!r}; use path, careless or replay:FILE")


def simulate(
    spec: RunSpec,
    params: SystemParams,
    progress: Callable[[float], None] | None = None,
    assist_override: Assistance | None = None,
    observer: Callable[[Snapshot], None] | None = None,
) -> Trace:
    """Run ``spec`` and return its trace.

    A scenario's own operator model replaces ``params.operator``; ``assist_override`` runs
    a ready-made assistance instead of building ``spec.assist`` (to wrap or instrument one);
    ``observer`` is shown the run as it goes (see :func:`~mpcteleop.sim.loop.run`).
    """
    check_seed(spec.seed)
    world, default_duration, label, operator_params = _resolve(spec, params)
    duration = spec.duration_s if spec.duration_s is not None else default_duration
    check_duration(duration, params, assisted=spec.assist != "none")
    if operator_params is not None:
        params = dataclasses.replace(params, operator=operator_params)
    operator = make_operator(spec.operator, world, params)
    assist = assist_override if assist_override is not None else make_assist(spec.assist, params)
    info = RunInfo(scenario=label, assist=spec.assist, operator=spec.operator, seed=spec.seed)
    trace = run(
        world,
        params,
        assist,
        operator,
        duration,
        spec.seed,
        info=info,
        progress=progress,
        observer=observer,
    )
    trace.manifest.update(world_manifest(world))
    return trace
