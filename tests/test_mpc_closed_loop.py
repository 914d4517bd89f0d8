"""The MPC in the 1 kHz loop: Fig. 6.11's prediction check, head-on and corner approaches."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mpcteleop.avoidance.registry import make_assist
from mpcteleop.params import SystemParams
from mpcteleop.report.figures import prediction_pairs
from mpcteleop.sim.loop import run
from mpcteleop.sim.operators import PathOperator, ReplayOperator
from mpcteleop.sim.session import RunSpec, simulate
from mpcteleop.sim.trace import Trace
from mpcteleop.sim.world import World

PARAMS = SystemParams()
# E14: with no obstacle in reach the optimum is |f_c| = (lambda eps / 2)^(1/3).
FREE_SPACE_N = (PARAMS.mpc.angle_weight * PARAMS.mpc.eps / 2) ** (1 / 3)


def test_five_step_prediction_matches_the_simulation() -> None:
    # Fig. 6.11: under a constant hand force the model's 5-step-ahead position is where the
    # 1 kHz simulation is 5 samples (1 s) later. The model ignores the master's own dynamics
    # and the position loop (4.1); once the force history is full, that costs under 1 mm.
    f = np.array([3.0, 0.5, 0.0])
    world = World(name="empty", walls=np.zeros((0, 4)), start=np.array([0.0, 0.0, 0.2]))
    op = ReplayOperator(np.array([0.0, 100.0]), np.stack([f, f]))
    trace = run(world, PARAMS, make_assist("mpc-lines", PARAMS), op, 6.0, 0)
    t, predicted, actual = prediction_pairs(trace)
    later = t > 1.0 + 0.5  # the first solve has no force history yet
    err = np.hypot(*(predicted[later, :2] - actual[later, :2]).T)
    assert later.sum() >= 15
    assert err.max() < 1e-3


def _head_on(assist: str) -> Trace:
    # Toward a wall 3 m ahead (the path runs into it), then back and away from it.
    path = np.array([[0.0, 0.0], [3.1, 0.0], [1.5, 1.0], [0.0, 1.5]])
    world = World(
        name="head-on", walls=np.array([[3.0, -2.0, 3.0, 3.0]]), start=np.zeros(3), path=path
    )
    op = PathOperator(PARAMS.operator, path, PARAMS.sim.tick_s, PARAMS.sim.operator_period_ticks)
    return run(world, PARAMS, make_assist(assist, PARAMS), op, 40.0, 1)


@pytest.fixture(scope="module")
def head_on_none() -> Trace:
    return _head_on("none")


@pytest.mark.parametrize("assist", ["mpc-lines", "mpc-points"])
def test_head_on_wall_collides_without_and_not_with_mpc(head_on_none: Trace, assist: str) -> None:
    assert head_on_none["collision"].any()
    trace = _head_on(assist)
    assert not trace["collision"].any()
    assert trace["clearance"].min() > 0.0
    f_c = np.linalg.norm(trace["f_c"], axis=1)
    peak = int(np.argmax(f_c))
    assert f_c[peak] > 0.5  # it did intervene
    # Once clear of the wall, while the operator pushes, the felt force is back to its
    # free-space size (E14).
    pushing = np.linalg.norm(trace["f_m"][:, :2], axis=1) > 1.0
    clear = (np.arange(f_c.size) > peak) & (trace["clearance"] > 1.0) & pushing
    assert clear.sum() > 5000
    assert np.median(f_c[clear]) == pytest.approx(FREE_SPACE_N, rel=0.05)
    assert np.percentile(f_c[clear], 90) < 2 * FREE_SPACE_N


@pytest.mark.parametrize("assist", ["mpc-lines", "mpc-points"])
def test_corner_collides_without_and_not_with_mpc(assist: str) -> None:
    spec = RunSpec(scenario="corner", operator="path", duration_s=18.0, seed=1)
    none = simulate(spec, PARAMS)
    assert none["collision"].any()
    trace = simulate(RunSpec(**{**spec.__dict__, "assist": assist}), PARAMS)
    assert not trace["collision"].any()


def test_empty_world_assisted_equals_unassisted_up_to_e14() -> None:
    spec = RunSpec(scenario="empty", operator="path", duration_s=10.0, seed=2)
    plain = simulate(spec, PARAMS)
    assisted = simulate(RunSpec(**{**spec.__dict__, "assist": "mpc-lines"}), PARAMS)
    f_c = np.linalg.norm(assisted["f_c"], axis=1)
    # From the first solve on (at t = 0, applied after mpc.latency_s): only the E14 force.
    first = round((assisted["mpc_t"][0] + PARAMS.mpc.latency_s) / assisted.dt_s)
    assert np.all(f_c[first:] < 2 * FREE_SPACE_N)
    # A felt force of ~0.03 N along the operator's moves the robot by millimetres.
    gap = np.hypot(*(assisted["x_s"][:, :2] - plain["x_s"][:, :2]).T)
    assert gap.max() < 0.05
    assert math.isfinite(gap.max())


@pytest.mark.parametrize("assist", ["none", "mpc-lines", "mpc-points"])
def test_careless_six_newtons_at_a_wall_stops_short(assist: str) -> None:
    # Issue: a careless hand pushing 6 N, beyond the device's 5 N (Table 6.1), straight at a
    # wall 1.2 m ahead was driven into it. Under the default preset the robot must stop
    # short of the wall.
    from dataclasses import replace

    from mpcteleop.config import preset
    from mpcteleop.sim.operators import CarelessOperator

    params = preset("default")
    world = World(name="wall-1.2", walls=np.array([[1.45, -3.0, 1.45, 3.0]]), start=np.zeros(3))
    op = CarelessOperator(replace(params.operator, push=(6.0, 0.0, 0.0)), 0.0)
    trace = run(world, params, make_assist(assist, params), op, 12.0, 4)
    if assist == "none":
        assert trace["collision"].any()  # the case is a real threat
        return
    assert not trace["collision"].any()
    assert trace["clearance"].min() > 0.0
    # It got near (the assistance does not stop it far away), and at the end it no longer
    # moves toward the wall (it may slide along it: the MPC steers aside, E20).
    assert trace["x_s"][:, 0].max() > 0.6
    assert np.abs(trace["xd_s"][-500:, 0]).max() < 0.02
