"""The loop's guards under injected faults: nothing stale or non-finite reaches the robot."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from mpcteleop.avoidance.base import AssistCommand, NoAssistance, Observation, Status
from mpcteleop.avoidance.registry import make_assist
from mpcteleop.config import preset
from mpcteleop.params import FaultParams, SystemParams
from mpcteleop.sim.loop import run
from mpcteleop.sim.operators import CarelessOperator
from mpcteleop.sim.scenarios import get_scenario
from mpcteleop.sim.trace import Trace
from mpcteleop.sim.watchdog import Hold, guard_hand


def _careless_run(
    params: SystemParams, assist_name: str = "none", duration_s: float = 4.0, scenario: str = "wall"
) -> Trace:
    sc = get_scenario(scenario)
    assist = make_assist(assist_name, params)
    op = CarelessOperator(params.operator, 0.0)
    return run(sc.world, params, assist, op, duration_s, seed=1)


def _with_faults(params: SystemParams, **kwargs: object) -> SystemParams:
    return replace(params, faults=FaultParams(**kwargs))  # type: ignore[arg-type]


def test_nan_hand_force_never_reaches_the_robot() -> None:
    params = _with_faults(SystemParams(), operator_nan_s=1.0)
    trace = _careless_run(params, duration_s=3.0)
    assert np.all(np.isfinite(trace["f_m"])) and np.all(np.isfinite(trace["qd_s_des"]))
    assert np.all(np.isfinite(trace["x_s"]))
    t = trace["t"]
    burst = (t >= 1.0) & (t < 1.1)
    # Rejected samples: the last good one is held up to the timeout, then zero.
    assert trace.manifest["guards"]["rejected_hand_samples"] == int(burst.sum())
    timeout = params.watchdog.operator_timeout_s
    late = burst & (t > 1.0 + timeout + 1e-9)
    assert np.all(trace["f_m"][late] == 0.0)
    # The robot keeps within its limits: no saturated command from a NaN (the E16 failure).
    assert np.abs(trace["qd_s_des"][:, 0]).max() <= params.robot.max_speed_m_s + 1e-9


def test_silent_operator_is_zeroed_after_the_timeout() -> None:
    params = _with_faults(SystemParams(), operator_silent_s=1.5)
    trace = _careless_run(params, duration_s=3.0)
    t, f = trace["t"], trace["f_m"]
    timeout = params.watchdog.operator_timeout_s
    assert np.any(f[t < 1.5] != 0.0)
    held = (t >= 1.5) & (t <= 1.5 + timeout - 1e-9)
    np.testing.assert_array_equal(f[held], np.tile(f[t < 1.5][-1], (int(held.sum()), 1)))
    assert np.all(f[t > 1.5 + timeout + 1e-9] == 0.0)


def test_stale_sonar_stops_and_holds_the_robot() -> None:
    params = _with_faults(preset("default"), sonar_stop_s=1.0)
    trace = _careless_run(params, assist_name="force-field", duration_s=4.0, scenario="empty")
    t, hold = trace["t"], trace["hold"]
    period = params.sim.sonar_period_ticks * params.sim.tick_s
    last = float(trace["sonar_t"][-1])
    assert last < 1.0
    timeout = params.watchdog.sonar_timeout_periods * period
    assert np.all(hold[t > last + timeout + 1e-9] == Hold.STALE_SONAR)
    assert np.all(hold[t <= last + timeout - 1e-9] == Hold.NONE)
    # Held: the robot's commanded speed is zero and it has come to a stop by the end.
    assert np.all(trace["qd_s_des"][hold != Hold.NONE] == 0.0)
    assert abs(trace["xd_s"][-1, 0]) < 1e-6 and abs(trace["xd_s"][-1, 1]) < 1e-6


def test_unassisted_run_ignores_the_sonar_stop() -> None:
    params = _with_faults(SystemParams(), sonar_stop_s=0.5)
    trace = _careless_run(params, duration_s=2.0, scenario="empty")
    assert np.all(trace["hold"] == Hold.NONE)


class _Raises(NoAssistance):
    name = "raises"
    obstacles = "points"  # type: ignore[assignment]

    def __init__(self) -> None:
        self.calls = 0

    def step(self, obs: Observation) -> AssistCommand:
        self.calls += 1
        if self.calls % 2 == 0:
            raise RuntimeError("solver exploded")
        return AssistCommand(c_d=np.array([np.nan, 0.0, 0.0]), status=Status.OK)


def test_assistance_exception_holds_and_the_run_goes_on() -> None:
    params = SystemParams()
    sc = get_scenario("empty")
    assist = _Raises()
    trace = run(sc.world, params, assist, CarelessOperator(params.operator, 0.0), 2.0, seed=1)
    status = trace["mpc_status"]
    assert status.shape[0] == 10 and np.all(status[1::2] == Status.ERROR)
    guards = trace.manifest["guards"]
    assert guards["assist_errors"] == 5 and "solver exploded" in guards["first_assist_errors"][0]
    assert guards["rejected_commands"] == 5  # the NaN command of every other step
    assert np.all(np.isfinite(trace["c_d"])) and np.all(trace["c_d"] == 0.0)
    held = trace["hold"] == Hold.ASSIST_ERROR
    solve_every = params.sim.solve_period_ticks
    assert held.sum() == 5 * solve_every  # held exactly over the failed steps' periods
    assert np.all(trace["qd_s_des"][held] == 0.0)


@pytest.mark.parametrize("fallback", ["brake", "plan"])
def test_injected_solver_failures_take_the_mpc_fallback(fallback: str) -> None:
    base = preset("default")
    params = replace(
        base,
        mpc=replace(base.mpc, fallback=fallback),  # type: ignore[arg-type]
        faults=FaultParams(solver_fail_prob=0.5),
    )
    trace = _careless_run(params, assist_name="mpc-lines", duration_s=6.0)
    status = trace["mpc_status"]
    failed = np.count_nonzero(status == Status.FAILED)
    assert 0.3 * status.size < failed < 0.7 * status.size
    assert not np.any(status == Status.ERROR)  # the MPC has a fallback: no hold
    assert not trace["collision"].any()


def test_faults_off_change_nothing() -> None:
    params = SystemParams()
    a = _careless_run(params, duration_s=1.0)
    b = _careless_run(
        _with_faults(params, sonar_dropout_prob=0.0, solver_fail_prob=0.0), duration_s=1.0
    )
    for name in a.arrays:
        np.testing.assert_array_equal(a[name], b[name])


def test_dropouts_remove_about_their_share_of_echoes() -> None:
    params = SystemParams()
    base = _careless_run(params, duration_s=6.0)
    lossy = _careless_run(_with_faults(params, sonar_dropout_prob=0.5), duration_s=6.0)
    n0 = np.isfinite(base["sonar_range"]).sum()
    n1 = np.isfinite(lossy["sonar_range"]).sum()
    assert n0 > 50 and 0.3 * n0 < n1 < 0.7 * n0


@pytest.mark.parametrize("axis", [0, 1])
def test_the_hand_guard_bound_is_the_same_for_a_push_and_a_pull(axis: int) -> None:
    """|f| beyond hand_force_max is implausible whatever its sign: a mirrored sample gets the
    same verdict, and the rejected one leaves the held force (the last good sample)."""
    limit = np.asarray(SystemParams().watchdog.hand_force_max, dtype=float)
    good = np.array([1.0, -2.0, 0.1])
    for sign in (1.0, -1.0):
        hand, clock, counts = np.zeros(3), np.zeros(2), np.zeros(2, dtype=np.int64)
        guard_hand(good, False, 0.0, hand, clock, counts, limit, 0.1)
        sample = good.copy()
        sample[axis] = sign * 1.5 * limit[axis]
        used = guard_hand(sample, False, 0.001, hand, clock, counts, limit, 0.1)
        np.testing.assert_array_equal(used, good)
        assert counts[0] == 1 and clock[0] == 0.0
