"""Contact in the loop: a footprint that overlaps a wall is in contact on every such tick."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from mpcteleop.avoidance.registry import make_assist
from mpcteleop.params import SystemParams
from mpcteleop.report.metrics import run_metrics
from mpcteleop.robot import OVERLAP_TOL_M
from mpcteleop.sim.loop import Simulation
from mpcteleop.sim.operators import CarelessOperator
from mpcteleop.sim.trace import Trace
from mpcteleop.sim.world import World

PARAMS = SystemParams()


def _along_x(wall: list[float], start: list[float], ticks: int) -> Trace:
    """A careless 4 N push along +x from ``start``, unassisted, ``ticks`` ticks."""
    world = World("wall", walls=np.array([wall]), start=np.array(start))
    op = CarelessOperator(replace(PARAMS.operator, push=(4.0, 0.0, 0.0)), 0.0)
    sim = Simulation(world, PARAMS, make_assist("none", PARAMS), op, seed=1, capacity_ticks=ticks)
    while sim.n < ticks:
        sim.advance(ticks - sim.n)
    return sim.trace()


def test_a_start_inside_a_wall_is_contact_on_every_overlapping_tick() -> None:
    # The centre 0.1 m from a 1 m wall, 0.15 m inside the footprint, driven along it and
    # out past its end: no move takes it deeper, so none is blocked; overlap is contact.
    trace = _along_x([0.0, 0.0, 1.0, 0.0], [0.2, 0.1, 0.0], 5000)
    clearance = trace["clearance"]
    overlapping = clearance < -OVERLAP_TOL_M
    assert overlapping[0] and clearance.min() == pytest.approx(-0.15)
    assert trace["x_s"][-1, 0] > 1.0 + 0.25 and clearance[-1] > 0.0  # it drove out
    np.testing.assert_array_equal(trace["collision"], overlapping)
    metrics = run_metrics(trace)
    assert metrics["collisions"] == 1
    assert metrics["contact_time_s"] == pytest.approx(overlapping.sum() * trace.dt_s)


def test_driving_along_a_wall_one_millimetre_clear_is_no_contact() -> None:
    trace = _along_x([0.0, 0.0, 5.0, 0.0], [0.2, PARAMS.robot.radius_m + 0.001, 0.0], 3000)
    assert trace["x_s"][-1, 0] > 1.0  # it did drive along the wall
    assert trace["clearance"].min() == pytest.approx(0.001, abs=1e-9)
    assert not trace["collision"].any()
