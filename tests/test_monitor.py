"""The collision monitor (:mod:`mpcteleop.avoidance.monitor`): its free arc length against a
brute-force walk along the arc, its braking law against the onboard loop, and the loop's
robot pushed at a wall far harder than the device's 5 N can hold."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from mpcteleop.avoidance.monitor import (
    MonitorLimits,
    free_arc_length,
    limit_speed,
    monitor_state,
    stopping_speed,
)
from mpcteleop.avoidance.registry import make_assist
from mpcteleop.config import params_from_mapping
from mpcteleop.errors import ConfigError
from mpcteleop.geometry import point_segment_distance
from mpcteleop.params import MonitorParams, SystemParams
from mpcteleop.presets import default_params
from mpcteleop.report.metrics import run_metrics
from mpcteleop.robot import RobotLimits, drive_tick, new_motion
from mpcteleop.sim.loop import Simulation, run
from mpcteleop.sim.operators import ReplayOperator
from mpcteleop.sim.scenarios import get_scenario
from mpcteleop.sim.trace import Trace
from mpcteleop.sim.world import World

R = 0.27  # an inflated footprint [m]
A, DT = 3.0, 0.001  # braking deceleration [m/s^2], tick [s]
WALL = np.array([[1.0, -2.0, 1.0, 2.0]])  # across the way, 1 m ahead of the origin


def _walk(pose: np.ndarray, v: float, w: float, obstacles: np.ndarray, horizon: float) -> float:
    """Free arc length by walking the arc in 0.1 mm steps (the reference)."""
    s = np.arange(0.0, horizon, 1e-4)
    k = w / v
    sign = 1.0 if v > 0 else -1.0
    th = pose[2] + k * sign * s
    if abs(k) < 1e-12:
        x = pose[0] + sign * s * math.cos(pose[2])
        y = pose[1] + sign * s * math.sin(pose[2])
    else:
        x = pose[0] + (np.sin(th) - math.sin(pose[2])) / k
        y = pose[1] - (np.cos(th) - math.cos(pose[2])) / k
    d = point_segment_distance(np.column_stack([x, y]), obstacles).min(axis=1)
    hit = np.flatnonzero(d <= R)
    return float(s[hit[0]]) if hit.size else horizon


def test_free_arc_length_is_the_first_touch_along_the_arc() -> None:
    # Random segments and points about the robot, random arcs forward and backward, left
    # and right, straight and tight: the exact entry matches the brute-force walk.
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(300):
        pose = np.array([0.0, 0.0, rng.uniform(-np.pi, np.pi)])
        a = rng.uniform(-1.2, 1.2, 2)
        b = a if rng.random() < 0.3 else a + rng.uniform(-0.6, 0.6, 2)
        seg = np.array([[*a, *b]])
        if point_segment_distance(pose[None, :2], seg)[0, 0] <= R + 1e-3:
            continue
        v = rng.choice([-1.0, 1.0]) * rng.uniform(0.1, 1.0)
        w = rng.choice([0.0, 1e-7, rng.uniform(-3.0, 3.0), rng.uniform(-30.0, 30.0)])
        got = free_arc_length(pose, v, w, R, seg, 1.5)
        assert got == pytest.approx(_walk(pose, v, w, seg, 1.5), abs=2e-4)
        checked += got < 1.5
    assert checked > 20  # enough of them touch within the horizon


def test_motion_parallel_to_or_away_from_a_wall_is_not_limited() -> None:
    m = MonitorLimits(True, R, A, 1.0, DT)
    side = np.array([[-5.0, 0.3, 5.0, 0.3]])  # a wall 3 cm beyond R to the left
    st = monitor_state()
    assert limit_speed(np.zeros(3), 1.0, 0.0, side, m, st) == 1.0  # along it, full speed
    assert limit_speed(np.zeros(3), -1.0, 0.0, side, m, st) == -1.0
    assert limit_speed(np.zeros(3), 1.0, -2.0, side, m, st) == 1.0  # turning away from it
    close = np.array([[0.2, -2.0, 0.2, 2.0]])  # a wall 0.2 m ahead: within R
    assert limit_speed(np.zeros(3), -1.0, 0.5, close, m, st) == -1.0  # reversing away
    assert limit_speed(np.zeros(3), 0.0, 3.0, close, m, st) == 0.0  # turning in place
    assert st.counts[1] == 0  # none of these was limited
    inside = side - [0.0, 0.05, 0.0, 0.05]  # 2 cm within R, to the left
    assert limit_speed(np.zeros(3), 1.0, 0.0, inside, m, st) == 1.0  # sliding along it
    assert limit_speed(np.zeros(3), 1.0, 0.0, close, m, st) == 0.0  # into it: stopped
    assert limit_speed(np.zeros(3), 1.0, 0.0, close, m, st) == 0.0
    assert list(st.counts) == [1, 2, 1]  # limiting, two ticks, one onset


def test_braking_law_stops_within_the_free_distance() -> None:
    # The robot at the speed the law allows for the free length s, the monitor limiting a
    # full-speed command every tick: it stops within s, and the law wastes under 1 mm.
    m = MonitorLimits(True, R, A, 1.0, DT)
    limits = RobotLimits(
        max_speed_m_s=1.0, max_turn_rate_rad_s=5.0, accel_m_s2=A, turn_accel_rad_s2=30.0
    )
    for gap in (0.01, 0.05, 0.1, 0.167):
        start = np.array([1.0 - R - gap, 0.0, 0.0])
        free = free_arc_length(start, 1.0, 0.0, R, WALL, 1.0)
        assert free == pytest.approx(gap, abs=1e-12)
        pose, v, st, out = start.copy(), stopping_speed(free, A, DT), monitor_state(), new_motion()
        for _ in range(2000):
            v_des = limit_speed(pose, 1.0, 0.0, WALL, m, st)
            v, _, contact = drive_tick(pose, v, 0.0, v_des, 0.0, limits, R, WALL, DT, out)
            assert not contact
            pose = out.pose.copy()
        travelled = pose[0] - start[0]
        assert v == 0.0 and travelled <= free and free - travelled < 1e-3


def _push(assist: str, force_n: float, params: SystemParams) -> Trace:
    """A hand pushing ``force_n`` along the heading at a wall 0.65 m beyond the footprint."""
    world = replace(get_scenario("wall").world, start=np.array([2.1, 0.0, 0.0]))
    hand = ReplayOperator(np.array([0.0, 10.0]), np.array([[force_n, 0.0, 0.0]] * 2))
    return run(world, params, make_assist(assist, params), hand, 3.0, seed=5)


@pytest.mark.parametrize("assist", ["mpc-points", "mpc-lines"])
@pytest.mark.parametrize("force_n", [20.0, 50.0, 100.0])
def test_a_hard_push_stops_short_of_the_wall(assist: str, force_n: float) -> None:
    params = default_params()
    trace = _push(assist, force_n, params)
    metrics = run_metrics(trace)
    assert metrics["collisions"] == 0 and metrics["min_clearance_m"] > 0.0
    assert metrics["monitor_onsets"] >= 1 and trace.manifest["guards"]["monitor_onsets"] >= 1
    assert abs(trace["xd_s"][-1, 0]) < 1e-9  # at rest, however hard the hand pushes
    # Without it the same push collides: the assistance alone cannot hold the hand.
    off = replace(params, monitor=replace(params.monitor, enabled=False))
    assert run_metrics(_push(assist, force_n, off))["collisions"] >= 1


@pytest.mark.parametrize("assist", ["mpc-points", "mpc-lines"])
def test_a_push_from_beside_a_wall_stops_before_any_segment_is_made(assist: str) -> None:
    """35 cm from the wall, pushed at 100 N from the start: no segment holds the wall yet
    (Table 5.3 needs NThr echoes), but the latest sweep's echoes are the monitor's too."""
    params = default_params()
    world = replace(get_scenario("wall").world, start=np.array([2.4, 0.0, 0.0]))
    hand = ReplayOperator(np.array([0.0, 10.0]), np.array([[100.0, 0.0, 0.0]] * 2))
    trace = run(world, params, make_assist(assist, params), hand, 2.0, seed=5)
    assert not trace["collision"].any() and trace["clearance"].min() > 0.0


@pytest.mark.parametrize("assist", ["mpc-points", "mpc-lines"])
def test_a_hard_pull_stops_at_the_unseen_arc(assist: str) -> None:
    """A 30 N pull backward, a wall 0.6 m behind that no sonar sees: the 5 N bound cannot
    hold the hand, but the monitor keeps the robot from the MPC's own unseen arc (E21),
    r + margin behind where it stood: its inflated footprint stops there. Without the
    monitor it reverses into the wall."""
    params = default_params()
    world = World(name="pulled", walls=np.array([[-0.85, -2.0, -0.85, 2.0]]), start=np.zeros(3))
    hand = ReplayOperator(np.array([0.0, 10.0]), np.array([[-30.0, 0.0, 0.0]] * 2))
    trace = run(world, params, make_assist(assist, params), hand, 3.0, seed=5)
    assert not trace["collision"].any()
    arc_m = params.mpc.radius_m + params.mpc.unseen_margin_m
    stop_m = params.robot.radius_m + params.monitor.margin_m
    assert -trace["x_s"][:, 0].min() < arc_m - stop_m + 0.005
    off = replace(params, monitor=replace(params.monitor, enabled=False))
    blind = run(world, off, make_assist(assist, off), hand, 3.0, seed=5)
    assert blind["collision"].any()


def test_thesis_runs_as_without_any_monitor(monkeypatch: pytest.MonkeyPatch) -> None:
    params = SystemParams()  # thesis: the monitor is off
    assert not params.monitor.enabled
    trace = _push("mpc-points", 20.0, params)
    assert run_metrics(trace)["collisions"] >= 1  # the thesis design, as it is
    assert np.all(trace["monitor"] == 1.0) and trace.manifest["guards"]["monitor_onsets"] == 0
    # The same run with no obstacle ever handed to the monitor: bit for bit the same.
    monkeypatch.setattr(Simulation, "_cull_monitor", lambda self, x_s: None)
    bare = _push("mpc-points", 20.0, params)
    for name in ("x_s", "qd_s_des", "f_c", "collision"):
        assert np.array_equal(trace[name], bare[name])


def test_monitor_parameters_have_physical_limits() -> None:
    with pytest.raises(ConfigError, match="margin_m"):
        MonitorParams(margin_m=0.5)
    with pytest.raises(ConfigError, match="deceleration_m_s2"):
        MonitorParams(deceleration_m_s2=20.0)
    with pytest.raises(ConfigError, match=r"monitor\.enabled"):
        params_from_mapping({"monitor": {"enabled": "yes"}})
    assert default_params().monitor.enabled
