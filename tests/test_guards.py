"""The loop's guards under injected faults: nothing stale or non-finite reaches the robot."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from mpcteleop.avoidance.base import AssistCommand, NoAssistance, Observation, Status
from mpcteleop.avoidance.registry import make_assist
from mpcteleop.config import preset
from mpcteleop.params import FaultParams, SystemParams
from mpcteleop.sim.faults import FaultInjector
from mpcteleop.sim.loop import run
from mpcteleop.sim.operators import CarelessOperator, PathOperator
from mpcteleop.sim.scenarios import get_scenario
from mpcteleop.sim.trace import Trace
from mpcteleop.sim.watchdog import Hold, RingMonitor, guard_hand, new_clock
from mpcteleop.sim.world import World
from mpcteleop.sonar import SonarRing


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
    # In the corridor the ring echoes until the stream stops (``empty`` has no echo at all).
    params = _with_faults(preset("default"), sonar_stop_s=1.0)
    trace = _careless_run(params, assist_name="force-field", duration_s=4.0, scenario="corridor")
    t, hold = trace["t"], trace["hold"]
    period = params.sim.sonar_period_ticks * params.sim.tick_s
    last = float(trace["sonar_t"][-1])
    assert last < 1.0
    timeout = params.watchdog.sonar_timeout_periods * period
    assert np.all(hold[t > last + timeout + 1e-9] == Hold.STALE_SONAR)
    # Before that a stopped stream is a silent ring too: translation held, turning free.
    silent_s = params.watchdog.silent_ring_s
    assert silent_s is not None and silent_s < timeout
    assert np.all(hold[t <= last + silent_s - 1e-9] == Hold.NONE)
    assert np.all(
        hold[(t > last + silent_s + 1e-9) & (t <= last + timeout - 1e-9)] == Hold.SILENT_RING
    )
    # Held: the robot's commanded speed is zero (and its turn rate, but for the silent-ring
    # hold) and it has come to a stop by the end.
    assert np.all(trace["qd_s_des"][hold != Hold.NONE, 0] == 0.0)
    assert np.all(trace["qd_s_des"][hold == Hold.STALE_SONAR] == 0.0)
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


def test_a_lost_echo_leaves_no_point() -> None:
    """A dropout removes the echo, not only its range: no point of a lost echo reaches the
    sweep's points (and so the obstacle models), and every kept echo keeps its point."""
    trace = _careless_run(_with_faults(SystemParams(), sonar_dropout_prob=0.5), duration_s=6.0)
    lost, echo = np.isnan(trace["sonar_range"]), np.isfinite(trace["sonar_range"])
    points = trace["sonar_points"]
    assert lost.any() and echo.any()
    assert np.all(np.isnan(points[~echo]))
    np.testing.assert_array_equal(np.isnan(points[echo]).any(axis=-1), False)


@pytest.mark.parametrize("axis", range(3))
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_the_hand_guard_bounds_every_axis_on_both_sides(axis: int, sign: float) -> None:
    """A sample beyond ``hand_force_max`` on any one axis (either sign; the torque too) is a
    sensor fault: rejected and counted, the last good sample held. One within it passes."""
    limit = np.asarray(SystemParams().watchdog.hand_force_max)
    hand, clock, counts = np.zeros(3), new_clock(0.0, 0.0, 0.0), np.zeros(2, dtype=np.int64)
    good = np.array([1.0, -1.0, 0.1])
    np.testing.assert_array_equal(
        guard_hand(good, False, 0.0, hand, clock, counts, limit, 0.1), good
    )
    within, beyond = good.copy(), good.copy()
    within[axis], beyond[axis] = sign * 0.999 * limit[axis], sign * 1.001 * limit[axis]
    held = guard_hand(beyond, False, 0.001, hand, clock, counts, limit, 0.1)
    np.testing.assert_array_equal(held, good)
    assert counts[0] == 1
    np.testing.assert_array_equal(
        guard_hand(within, False, 0.002, hand, clock, counts, limit, 0.1), within
    )
    assert counts[0] == 1


# --- A whole ring that goes silent ---------------------------------------------------------

DEAD_RING = FaultParams(sonar_dropout_prob=1.0)  # sweeps arrive, every reading lost (NaN)


def _at_a_wall(
    params: SystemParams,
    assist_name: str,
    gap_m: float = 0.4,
    target: tuple[float, float] | None = None,
    duration_s: float = 4.0,
) -> Trace:
    """A careless 5 N push from rest at a wall ``gap_m`` ahead of the footprint (or toward
    ``target``, turning there)."""
    wall_x = params.robot.radius_m + gap_m
    world = World("wall", walls=np.array([[wall_x, -3.0, wall_x, 3.0]]), start=np.zeros(3))
    aim = None if target is None else np.array(target)
    op = CarelessOperator(replace(params.operator, push=(5.0, 0.0, 0.0)), 0.0, target=aim)
    return run(world, params, make_assist(assist_name, params), op, duration_s, seed=1)


@pytest.mark.parametrize("assist", ["mpc-points", "mpc-lines"])
def test_a_ring_whose_readings_stop_arriving_is_stale_and_held_before_the_wall(
    assist: str,
) -> None:
    """Sweeps that keep coming with every reading lost (NaN, REP 117) carry no sensing: no
    sweep refreshes the stale-sonar clock (counted as empty sweeps), the silent-ring hold
    stops the translation after 0.3 s and the stale hold everything after 3 periods."""
    params = replace(preset("default"), faults=DEAD_RING)
    trace = _at_a_wall(params, assist)
    t, hold = trace["t"], trace["hold"]
    assert np.all(np.isnan(trace["sonar_range"]))
    silent_s, period = params.watchdog.silent_ring_s, params.sim.sonar_period_ticks * 1e-3
    assert silent_s is not None
    stale_s = params.watchdog.sonar_timeout_periods * period
    assert np.all(hold[t <= silent_s - 1e-9] == Hold.NONE)
    assert np.all(hold[(t > silent_s + 1e-9) & (t <= stale_s - 1e-9)] == Hold.SILENT_RING)
    assert np.all(hold[t > stale_s + 1e-9] == Hold.STALE_SONAR)
    assert np.all(trace["qd_s_des"][hold != Hold.NONE, 0] == 0.0)
    assert not trace["collision"].any()
    # From rest at 3 m/s^2 it stops within 3 silent_s^2 = 0.27 m: short of the wall.
    accel = params.robot.accel_m_s2
    assert trace["clearance"].min() > 0.4 - accel * silent_s**2 - 1e-3
    assert abs(trace["xd_s"][-1, 0]) < 1e-9
    guards = trace.manifest["guards"]
    assert guards["empty_sweeps"] == trace["sonar_t"].shape[0] > 10
    assert guards["silent_ring_ticks"] == int(np.count_nonzero(hold == Hold.SILENT_RING))
    assert guards["silent_ring_holds"] == 1


def test_a_ring_whose_readings_stop_arriving_is_stale_in_the_thesis_preset_too() -> None:
    trace = _at_a_wall(replace(SystemParams(), faults=DEAD_RING), "mpc-points", gap_m=1.5)
    t, hold = trace["t"], trace["hold"]
    stale_s = SystemParams().watchdog.sonar_timeout_periods * 0.2
    assert np.all(hold[t > stale_s + 1e-9] == Hold.STALE_SONAR)
    assert not (hold == Hold.SILENT_RING).any() and not trace["collision"].any()


def _deaf_after(monkeypatch: pytest.MonkeyPatch, sweeps: int) -> None:
    """From sweep ``sweeps`` on, every transducer fires and reports no echo (+inf)."""
    calls = []

    def deaf(self: FaultInjector, ranges: np.ndarray, points: np.ndarray) -> tuple:
        calls.append(1)
        if len(calls) > sweeps:
            return np.full_like(ranges, np.inf), np.full_like(points, np.nan)
        return ranges, points

    monkeypatch.setattr(FaultInjector, "drop_echoes", deaf)


@pytest.mark.parametrize("assist", ["mpc-points", "mpc-lines"])
def test_a_ring_that_goes_deaf_before_a_wall_it_heard_holds(
    monkeypatch: pytest.MonkeyPatch, assist: str
) -> None:
    """The ring echoes the wall 1.2 m ahead, then reports nothing from 1 s on: the wall's
    echoes stay due of the beams facing it, so the silence is a fault, not free space."""
    _deaf_after(monkeypatch, 5)
    trace = _at_a_wall(preset("default"), assist, gap_m=1.2, duration_s=10.0)
    t, hold = trace["t"], trace["hold"]
    assert np.isfinite(trace["sonar_range"][:5]).any() and np.isinf(trace["sonar_range"][5:]).all()
    assert np.all(hold[t < 1.0] == Hold.NONE)
    assert np.all(hold[t > 0.8 + 0.3 + 1e-9] == Hold.SILENT_RING)  # the last echo: 0.8 s
    assert trace.manifest["guards"]["empty_sweeps"] == 0  # readings kept arriving
    assert not trace["collision"].any()


def test_a_ring_that_goes_deaf_without_the_lever_drives_into_the_wall(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Without the hold the point memory (4.17) forgets the wall's echoes over its 6 s, and
    the deaf ring's silence reads as free space: the robot creeps into the wall."""
    _deaf_after(monkeypatch, 5)
    trace = _at_a_wall(preset("default~silent-ring"), "mpc-points", gap_m=1.2, duration_s=10.0)
    assert trace["collision"].any() and trace["t"][trace["collision"]][0] > 4.0
    assert np.all(trace["hold"] == Hold.NONE)
    assert trace.manifest["guards"]["silent_ring_ticks"] == 0


def test_a_silent_ring_leaves_turning_in_place_free(monkeypatch: pytest.MonkeyPatch) -> None:
    # The operator pushes toward a point on the left: held, the robot turns on the spot.
    _deaf_after(monkeypatch, 5)
    trace = _at_a_wall(preset("default"), "mpc-points", gap_m=1.2, target=(0.0, 3.0))
    held = trace["hold"] == Hold.SILENT_RING
    assert held.any() and np.any(trace["qd_s_des"][held, 1] != 0.0)
    assert not trace["collision"].any()


def test_a_ring_that_never_heard_anything_reads_as_free_space() -> None:
    """A live ring more than its range from every wall reports no echo, and none is due:
    the robot drives (the wall scenario starts 3 m from its wall)."""
    trace = _careless_run(preset("default"), "mpc-points", duration_s=3.0, scenario="wall")
    assert np.isinf(trace["sonar_range"][:3]).all()
    assert np.all(trace["hold"] == Hold.NONE) and trace["x_s"][-1, 0] > 0.3


def test_a_live_ring_in_the_corridor_is_never_held_nor_suspect() -> None:
    params = preset("default")
    sc = get_scenario("corridor")
    assert sc.world.path is not None
    op = PathOperator(
        params.operator, sc.world.path, params.sim.tick_s, params.sim.operator_period_ticks
    )
    trace = run(sc.world, params, make_assist("mpc-points", params), op, 8.0, seed=2)
    assert trace["x_s"][-1, 0] > 2.0  # it drove down the corridor
    assert np.all(trace["hold"] == Hold.NONE)
    guards = trace.manifest["guards"]
    assert guards["silent_ring_ticks"] == 0 and guards["suspect_beams"] == []


# --- Suspect beams --------------------------------------------------------------------------


def _turning_at_a_wall(dead: int | None) -> RingMonitor:
    """Sweeps of a robot 0.8 m from a long wall, turning from -40 to 40 deg and back by 4 deg
    a sweep, with transducer ``dead`` silent; the monitor that took them."""
    params = preset("default")
    ring = SonarRing(params.sonar)
    monitor = RingMonitor(params.watchdog, params.sonar)
    walls = np.array([[0.8, -5.0, 0.8, 5.0]])
    rng = np.random.default_rng(3)
    state, clock = ring.initial_state(), new_clock(0.0, 0.0, 0.0)
    headings = np.radians(np.r_[np.arange(-40, 40, 4), np.arange(40, -40, -4)])
    for k, heading in enumerate(headings):
        pose = np.array([0.0, 0.0, heading])
        state, sweep = ring.sweep(state, pose, walls, rng)
        ranges = np.array(sweep.ranges)
        if dead is not None:
            ranges[dead] = np.inf  # fires, hears nothing
        monitor.sweep(0.2 * k, pose, ranges, sweep.fired, clock)
    return monitor


def test_a_dead_beam_among_live_ones_is_suspect() -> None:
    hold = np.zeros(10, dtype=np.int8)
    assert _turning_at_a_wall(None).guards(hold)["suspect_beams"] == []
    suspect = _turning_at_a_wall(3).guards(hold)["suspect_beams"]
    assert [b["beam"] for b in suspect] == [3] and suspect[0]["heading_deg"] == pytest.approx(10)
    assert suspect[0]["onsets"] == 1 and suspect[0]["suspect_s"] > 1.0


def test_a_sweep_with_some_readings_lost_is_still_a_sweep() -> None:
    """20 % of the readings lost (NaN) leave each sweep most of its readings: sensing stays
    fresh, no sweep counts as empty, and the robot is never held for it."""
    params = _with_faults(preset("default"), sonar_dropout_prob=0.2)
    trace = _careless_run(params, assist_name="mpc-points", duration_s=6.0, scenario="corridor")
    assert np.isnan(trace["sonar_range"]).any()  # readings were lost
    assert trace.manifest["guards"]["empty_sweeps"] == 0
    assert not np.isin(trace["hold"], [Hold.STALE_SONAR]).any()
