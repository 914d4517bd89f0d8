"""The floor of an infeasible problem (E33): each step held from each obstacle at what the
slack plan or the brake keeps, so the problem is feasible and the cost picks the plan."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from mpcteleop.avoidance.base import Observation, Status
from mpcteleop.avoidance.mpc import problem as mp
from mpcteleop.avoidance.mpc.floor import floored, step_distances
from mpcteleop.avoidance.mpc.model import build_model
from mpcteleop.avoidance.mpc.sqp import solve_sqp
from mpcteleop.presets import default_params

PARAMS = default_params()
MODEL = build_model(PARAMS.teleop, PARAMS.mpc.step_s)
R = PARAMS.mpc.radius_m


def _pinned(kind: str = "segments", inside_m: float = 0.004) -> Observation:
    """A robot facing -y, side-on to a wall at x = -(r - inside_m) and with a wall behind it
    at y = r - inside_m, pushed at 4 N into the first (no turn asked): within r of both."""
    t = np.linspace(-0.2, 0.0, 21)
    gap = R - inside_m
    walls = np.array([[-gap, -2.0, -gap, 2.0], [-2.0, gap, 2.0, gap]])
    points = np.array([[-gap, y] for y in np.linspace(-1.0, 1.0, 41)])
    points = np.vstack([points, [[x, gap] for x in np.linspace(-1.0, 1.0, 41)]])
    return Observation(
        t_s=0.0, x_s=np.array([0.0, 0.0, -np.pi / 2]), xd_s=np.array([0.0, 0.004, 0.0]),
        force_t_s=t, force=np.tile([-4.0, 0.0, 0.0], (t.size, 1)),
        points=points if kind == "points" else np.zeros((0, 2)),
        segments=walls if kind == "segments" else np.zeros((0, 4)),
    )  # fmt: skip


def _problem(kind: str = "segments") -> mp.MpcProblem:
    return mp.build_problem(_pinned(kind), MODEL, PARAMS.mpc, kind)  # type: ignore[arg-type]


def test_the_floor_lowers_r_to_what_the_plans_keep_and_both_plans_meet_it() -> None:
    pr = _problem()
    free, brake = mp.start_plans(pr)
    assert mp.violations(pr, brake)[0] > 1e-3  # pinned: braking cannot keep r
    fl = floored(pr, np.vstack([free, brake]))
    d = np.minimum(step_distances(pr, free), step_distances(pr, brake))
    np.testing.assert_array_equal(fl.radius, np.minimum(R, d))
    assert np.all(fl.radius <= R) and np.any(fl.radius < R)
    for z in (free, brake):  # both plans meet the floored problem exactly
        assert mp.violations(fl, z)[0] <= 1e-12
    far = fl.radius[:, np.min(d, axis=0) >= R]
    assert np.all(far == R)  # an obstacle both plans keep r from keeps r


def test_a_lowered_clearance_lowers_the_violation_of_its_step_by_as_much() -> None:
    pr = _problem()
    _, brake = mp.start_plans(pr)
    base = mp.evaluate(pr, brake).clearance_viol
    d = step_distances(pr, brake)
    i, j = 2, int(np.argmin(d[2]))  # the obstacle nearest step 3
    others = np.delete(d[2], j)
    drop = min(0.003, float(np.min(others) - d[2, j]) if others.size else 0.003)
    radius = pr.radius.copy()
    radius[i, j] -= drop
    got = mp.evaluate(replace(pr, radius=radius), brake).clearance_viol
    np.testing.assert_allclose(got[i], base[i] - drop, atol=1e-12)
    np.testing.assert_array_equal(np.delete(got, i), np.delete(base, i))


@pytest.mark.parametrize("infeasible", ["slack", "floor"])
def test_pinned_at_a_wall_of_a_building_mpc_lines_holds_its_heading(
    shared_data: Path, infeasible: str
) -> None:
    """office.map, 0.66 m from a wall, the careless operator pushing straight at it (no
    turn asked), 20 s: with the slack plan (E16) mpc-lines swings its heading while held
    (measured: yaw rate p95 0.50 rad/s, 2.6 reversals per s); floored (E33) it holds still
    (0.06 rad/s, 0.14 per s). The targets: p95 at most 0.2 rad/s, a reversal per 2 s."""
    from mpcteleop.report.held import held_metrics
    from mpcteleop.sim.session import RunSpec, simulate

    params = replace(PARAMS, mpc=replace(PARAMS.mpc, infeasible=infeasible))
    spec = RunSpec(
        world_file=str(shared_data / "maps" / "office.map"), start=(0.91, 5.0, math.pi),
        assist="mpc-lines", operator="careless", duration_s=20.0, seed=3,
    )  # fmt: skip
    held = held_metrics(simulate(spec, params))
    assert held["held_s"] > 8.0  # held at the wall most of the run, either way
    calm = held["held_yaw_rate_p95_rad_s"] <= 0.2 and held["held_yaw_sign_changes_per_s"] <= 0.5
    assert calm == (infeasible == "floor"), held


def test_the_floored_problem_is_solved_by_the_sqp_from_the_brake() -> None:
    pr = _problem("points")
    free, brake = mp.start_plans(pr)
    res = solve_sqp(pr, np.vstack([free, brake]), PARAMS.solver)
    assert res.status == Status.SOFT
    fl = floored(pr, np.vstack([res.z, brake]))
    again = solve_sqp(fl, np.vstack([res.z, free, brake]), PARAMS.solver)
    assert (
        again.status == Status.OK
        and again.cost <= min(mp.evaluate(fl, res.z).cost, mp.evaluate(fl, brake).cost) + 1e-9
    )
