"""The loop's compiled stretches (:mod:`mpcteleop.sim.plant`) are the ticks they replace.

A run advanced a stretch at a time must be bit for bit the run stepped one tick at a time,
where every tick asks the operator's own ``step`` for the force: the hand law, the
operator's bookkeeping over a stretch, the stop before indexing and the fault boundaries
are then all checked against the per-tick semantics.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from mpcteleop.avoidance.registry import make_assist
from mpcteleop.params import FaultParams, SystemParams
from mpcteleop.presets import default_params
from mpcteleop.sim.loop import Simulation
from mpcteleop.sim.operators import CarelessOperator, Operator, PathOperator
from mpcteleop.sim.scenarios import get_scenario
from mpcteleop.sim.world import World

TICKS = 6000  # 6 s at 1 kHz: solves, sweeps, re-plans, indexing and the faults below


def _operator(kind: str, world: World, params: SystemParams) -> Operator:
    assert world.start is not None and world.path is not None
    if kind == "path":
        return PathOperator(
            params.operator, world.path, params.sim.tick_s, params.sim.operator_period_ticks
        )
    if kind == "careless":
        return CarelessOperator(params.operator, float(world.start[2]), target=world.path[-1])
    return CarelessOperator(replace(params.operator, push=(20.0, 0.0, 0.0)), 0.0)


def _simulation(kind: str, assist: str, params: SystemParams) -> Simulation:
    world = get_scenario("corner").world
    if kind == "push":  # straight at a wall 1.2 m ahead
        world = replace(get_scenario("wall").world, start=np.array([1.0, 0.0, 0.0]))
    return Simulation(
        world, params, make_assist(assist, params), _operator(kind, world, params), seed=5,
        capacity_ticks=TICKS,
    )  # fmt: skip


@pytest.mark.parametrize(
    ("kind", "assist", "faults", "indexes"),
    [
        ("path", "mpc-lines", FaultParams(operator_nan_s=1.5037), True),
        ("careless", "mpc-points", FaultParams(operator_silent_s=4.0213, sonar_stop_s=3.0), False),
        ("path", "none", FaultParams(), True),
        ("push", "none", FaultParams(), False),
    ],
)
def test_stretches_are_the_ticks_they_replace(
    kind: str, assist: str, faults: FaultParams, indexes: bool
) -> None:
    # A latency off the tick grid of the other events: commands take over mid-stretch.
    p = default_params()
    params = replace(p, faults=faults, mpc=replace(p.mpc, latency_s=0.0137))
    stepped, stretched = _simulation(kind, assist, params), _simulation(kind, assist, params)
    for _ in range(TICKS):
        stepped.step()
    spans = []
    while stretched.n < TICKS:
        n = stretched.n
        spans.append((n, stretched.advance(TICKS - n)))
    a, b = stepped.trace(), stretched.trace()
    assert max(done for _, done in spans) > 5  # the stretches did run
    # No stretch runs through a tick with an event: the walls near the robot are refreshed
    # every 50 ticks, sweeps and solves come every 200 (default rates).
    every = [50, params.sim.sonar_period_ticks, params.sim.solve_period_ticks]
    assert all(m % e for n, done in spans for m in range(n + 1, n + done) for e in every)
    if indexes:
        assert a["clutch"].any() and not a["clutch"].all()  # indexing began and ended
    for name in ("t", "x_s", "xd_s", "x_m", "x_h", "f_m", "f_c", "c_d", "qd_s_des", "hold"):
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    np.testing.assert_array_equal(a["mpc_predicted"], b["mpc_predicted"])
    assert a.manifest["guards"] == b.manifest["guards"]
    if faults.operator_nan_s is not None:
        assert a.manifest["guards"]["rejected_hand_samples"] > 0
    if faults.operator_silent_s is not None:
        assert a.manifest["guards"]["silent_hand_ticks"] > 0
    if kind == "push":
        assert a["collision"].any()


def test_contacts_count_the_onsets_of_the_recorded_collisions() -> None:
    """A push into a wall touches it and keeps touching: the contacts a viewer is shown are
    the onsets (rising edges) of the per-tick collision flag, not the ticks in contact."""
    sim = _simulation("push", "none", default_params())
    sim.advance(TICKS)
    while sim.n < TICKS:
        sim.advance(TICKS - sim.n)
    hit = sim.trace()["collision"].astype(bool)
    onsets = int(hit[0]) + int(np.count_nonzero(hit[1:] & ~hit[:-1]))
    assert hit.sum() > 10 * onsets > 0  # in contact over many ticks
    assert sim.snapshot().contacts == onsets
