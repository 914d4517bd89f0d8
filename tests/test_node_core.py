"""The transport-free node core on synthetic inputs and a fake clock: the teleoperation map,
the solve schedule, and each safety behaviour."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
import pytest

from mpcteleop.avoidance.base import AssistCommand, NoAssistance, Observation, Status
from mpcteleop.errors import ConfigError
from mpcteleop.node.command import steady_command
from mpcteleop.node.core import NodeCore
from mpcteleop.node.inputs import CloudIn, OdomIn, ScanIn, TransformIn, TwistIn, WrenchIn
from mpcteleop.node.params import NodeParams, load_node_params
from mpcteleop.params import SystemParams
from mpcteleop.teleop import operator_force_for_command, projection_blocks, robot_jacobian


@dataclass
class FakeAssist:
    """An assistance that records its observations and answers ``answer(obs)``."""

    obstacles: str = "points"
    name: str = "fake"
    answer: object = None
    seen: list[Observation] = field(default_factory=list)

    def reset(self) -> None:
        self.seen.clear()

    def warmup(self) -> None:
        return None

    def step(self, obs: Observation) -> AssistCommand:
        self.seen.append(obs)
        if callable(self.answer):
            return self.answer(obs)  # type: ignore[no-any-return]
        return AssistCommand(c_d=np.zeros(3), status=Status.OK)


def _core(assist: object, params: SystemParams | None = None, **node: object) -> NodeCore:
    return NodeCore(params or SystemParams(), NodeParams(**node), assist)  # type: ignore[arg-type]


def _odom(t: float, pose: tuple[float, float, float] = (0.0, 0.0, 0.0), v: float = 0.0) -> OdomIn:
    return OdomIn(t, pose, v, 0.0)


def _wall_ahead(t: float, x_m: float = 1.5) -> CloudIn:
    """A short wall across the heading at ``x_m`` in base_link, as a cloud."""
    ys = np.linspace(-0.5, 0.5, 11)
    return CloudIn(t, "laser", "base_link", np.column_stack((np.full(11, x_m), ys)))


@pytest.mark.parametrize("theta", [0.0, 0.7, -2.4, 3.1])
def test_steady_command_inverts_the_joystick_map(theta: float) -> None:
    """With c_d = 0 the map is the exact inverse of the force the replay derives from a
    twist, and with c_d it is the fixed point of (3.21) with Xd_s = J qd."""
    p = SystemParams().teleop
    rng = np.random.default_rng(3)
    for _ in range(5):
        qd = rng.uniform(-1.0, 1.0, 2)
        f = operator_force_for_command(p, theta, qd)
        np.testing.assert_allclose(steady_command(p, theta, f, np.zeros(3)), qd, atol=1e-12)
        c_d = rng.uniform(-0.5, 0.5, 3)
        q = steady_command(p, theta, f, c_d)
        J = robot_jacobian(theta)
        _, _, pinv = projection_blocks(J, J, p.w_x, p.w_c)
        xd_des = np.asarray(p.admittance) * p.k_h * f + (1.0 - np.asarray(p.omega)) * (J @ q)
        np.testing.assert_allclose(pinv @ np.concatenate((xd_des, c_d)), q, atol=1e-12)


def test_a_joystick_passes_through_without_assistance() -> None:
    core = _core(NoAssistance())
    core.take(_odom(0.0, (1.0, 2.0, 0.9)))
    core.take(TwistIn(0.0, 0.4, -0.3))
    out = core.step(0.01)
    assert out.hold == "none"
    np.testing.assert_allclose(out.cmd, (0.4, -0.3), atol=1e-12)
    np.testing.assert_allclose(out.felt, 0.0, atol=1e-12)


def test_the_command_is_held_to_the_robot_limits() -> None:
    params = SystemParams()
    core = _core(NoAssistance(), params)
    core.take(_odom(0.0))
    core.take(WrenchIn(0.0, (90.0, 0.0, 9.0)))
    v, w = core.step(0.0).cmd
    assert v == pytest.approx(params.robot.max_speed_m_s)
    assert w == pytest.approx(params.robot.max_turn_rate_rad_s)


def test_a_silent_operator_gives_zero_velocity() -> None:
    core = _core(NoAssistance(), operator_timeout_s=0.25)
    core.take(TwistIn(0.0, 0.5, 0.2))
    for k in range(40):  # odometry keeps coming
        t = 0.01 * k
        core.take(_odom(t))
        out = core.step(t)
        if t <= 0.24:
            assert out.cmd == pytest.approx((0.5, 0.2)) and out.hold == "none"
        if t >= 0.26:
            assert out.cmd == (0.0, 0.0) and out.hold == "operator"


def test_silent_odometry_gives_zero_velocity() -> None:
    core = _core(NoAssistance(), odom_timeout_s=0.5)
    core.take(_odom(0.0))
    for k in range(60):
        t = 0.01 * k
        core.take(TwistIn(t, 0.5, 0.0))
        out = core.step(t)
        assert (out.hold == "odometry") == (t > 0.5)


def test_the_command_comes_from_the_latest_solve() -> None:
    """Solves at the solve period of the node's clock, not per step, and c_d is held."""
    params = SystemParams()
    period = params.sim.solve_period_ticks * params.sim.tick_s
    assist = FakeAssist(
        obstacles="none", answer=lambda o: AssistCommand(c_d=np.array([o.t_s, 0, 0]))
    )
    core = _core(assist, params)
    core.take(_odom(0.0))
    felt = []
    times = [0.01 * k for k in range(101)]
    for t in times:
        core.take(TwistIn(t, 0.0, 0.0))
        core.take(_odom(t))
        out = core.step(t)
        felt.append(out.felt[0])
    solve_t = [o.t_s for o in assist.seen]
    np.testing.assert_allclose(solve_t, np.arange(0.0, 1.0 + 1e-9, period), atol=1e-9)
    # the felt force (3.24) at theta = 0 is (w_c / w_x) c_d / a: the held c_d of the latest solve
    a = params.teleop.admittance[0]
    held = [max(s for s in solve_t if s <= t + 1e-9) for t in times]
    np.testing.assert_allclose(felt, np.asarray(held) / a, atol=1e-9)


def test_a_stale_sensor_stops_translation_but_not_turning_or_reversing() -> None:
    core = _core(FakeAssist(), sensor_period_s=0.1)
    core.take(_odom(0.0))
    for k in range(5):  # a wall 1.5 m ahead, every 0.1 s
        core.take(_wall_ahead(0.1 * k))
    t = 0.4
    core.take(TwistIn(t, 0.5, 0.0))
    core.take(_odom(t))
    assert core.step(t).cmd == pytest.approx((0.5, 0.0))  # fresh: forward allowed
    t = 0.4 + 0.31  # silent for just over 3 periods
    core.take(_odom(t))
    core.take(TwistIn(t, 0.5, 0.8))
    out = core.step(t)
    assert out.hold == "stale_sensor" and out.stale_streams == ("laser",)
    assert out.cmd[0] == 0.0 and out.cmd[1] == pytest.approx(0.8)
    core.take(TwistIn(t, -0.4, 0.0))  # reversing into space seen free: allowed
    assert core.step(t + 0.02).cmd[0] == pytest.approx(-0.4)


def test_reversing_on_stale_sensing_stops_short_of_what_was_seen_behind() -> None:
    params = SystemParams()
    core = _core(FakeAssist(), params, sensor_period_s=0.1)
    core.take(_odom(0.0))
    behind = np.column_stack((np.full(11, -0.30), np.linspace(-0.5, 0.5, 11)))
    core.take(CloudIn(0.0, "laser", "base_link", behind))  # 5 cm behind the footprint
    core.step(0.0)  # a solve: the model holds the cloud
    core.take(_odom(0.5))
    core.take(TwistIn(0.5, -0.4, 0.0))
    out = core.step(0.5)
    assert out.hold == "stale_sensor"
    # the monitor lets through only the speed from which it stops within the gap left
    gap = 0.30 - params.robot.radius_m - params.monitor.margin_m
    assert -0.4 < out.cmd[0] <= 0.0
    assert out.cmd[0] ** 2 <= 2 * params.monitor.deceleration_m_s2 * gap + 1e-9


@pytest.mark.parametrize("failure", ["raises", "nan"])
def test_a_failed_solve_never_publishes_an_unchecked_command(failure: str) -> None:
    def answer(obs: Observation) -> AssistCommand:
        if obs.t_s < 0.3:
            if failure == "raises":
                raise RuntimeError("solver exploded")
            return AssistCommand(c_d=np.array([np.nan, 0.0, 0.0]), status=Status.OK)
        return AssistCommand(c_d=np.zeros(3), status=Status.OK)

    core = _core(FakeAssist(obstacles="none", answer=answer))
    outs = []
    for k in range(50):
        t = 0.01 * k
        core.take(_odom(t))
        core.take(TwistIn(t, 0.5, 0.3))
        outs.append(core.step(t))
    for out in outs:
        assert np.all(np.isfinite(out.cmd)) and np.all(np.isfinite(out.felt))
        if out.t_s < 0.4 - 1e-9:
            assert out.cmd == (0.0, 0.0) and out.hold == "assist_error"
        else:
            assert out.cmd == pytest.approx((0.5, 0.3))
    assert core.counters()["status_counts"]["error"] == 2
    assert len(core.assist_errors) == 2


def test_bad_messages_are_rejected_counted_and_warned_about_sparingly() -> None:
    warnings: list[str] = []
    core = NodeCore(
        SystemParams(), NodeParams(warn_interval_s=5.0), NoAssistance(), warnings.append
    )
    core.take(_odom(0.0))
    core.take(TwistIn(0.0, 0.3, 0.0))
    for k in range(1000):
        t = 0.001 * k
        assert not core.take(TwistIn(t, math.nan, 0.0))
        assert not core.take(TwistIn(t, 80.0, 0.0))  # out of range: no joystick means it
        assert not core.take(OdomIn(t, (math.inf, 0.0, 0.0), 0.0, 0.0))
        assert not core.take(ScanIn(t, "scan", "laser", 0.0, math.nan, 0.1, 10.0, np.ones(3)))
        assert not core.take(WrenchIn(t, (1e6, 0.0, 0.0)))
    counts = core.counters()["rejected"]
    assert counts == {
        "operator twist": 2000,
        "odometry": 1000,
        "laser scan": 1000,
        "operator wrench": 1000,
    }
    assert len(warnings) == 4  # one per kind within the interval: no flood
    core.take(_odom(0.2))
    assert core.step(0.2).cmd == pytest.approx((0.3, 0.0))  # the last good input still holds
    core.take(TwistIn(6.0, math.nan, 0.0))
    assert len(warnings) == 5 and "2000 rejected since the last warning" in warnings[-1]


def test_readings_are_placed_through_their_frames() -> None:
    """A scan in a frame chained to the robot by hand (static) and by TF lands where the
    geometry says; a frame that reaches no robot frame is rejected."""
    core = _core(FakeAssist(), static_frames=(("base_link", "mount", 0.1, 0.0, math.pi / 2),))
    assert core.take(TransformIn(0.0, "mount", "laser", (0.2, 0.0, 0.0)))
    core.take(_odom(0.0, (1.0, 2.0, math.pi / 2)))
    scan = ScanIn(0.0, "scan", "laser", 0.0, math.pi / 2, 0.05, 10.0, np.array([1.0, np.inf]))
    assert core.take(scan)
    # laser (1, 0) -> mount (1.2, 0) -> base (0.1, 1.2) -> the robot facing +y at (1, 2)
    np.testing.assert_allclose(core.sensing.points["scan"], [[-0.2, 2.1]], atol=1e-12)
    assert not core.take(replace(scan, frame="nowhere"))
    assert core.counters()["rejected"] == {"laser scan": 1}


def test_the_sonar_ring_feeds_the_obstacle_model_as_the_simulation_places_it() -> None:
    from mpcteleop.sonar import transducer_poses, world_points

    params = SystemParams()
    units = transducer_poses(params.sonar.units)
    ranges = np.linspace(0.4, 1.6, units.shape[0])
    ranges[2] = np.inf
    echoes = world_points(np.zeros(3), ranges, units, "sensor")  # in base_link: the echoes
    core = _core(FakeAssist(), params)
    pose = (2.0, -1.0, 0.3)
    core.take(_odom(0.0, pose))
    echoes[2] = (9.0, 9.0)  # ARIA reports silence as a far point
    assert core.take(CloudIn(0.0, "sonar", "base_link", echoes, ring=True))
    expected = world_points(np.array(pose), ranges, units, params.sonar.mode)
    got = core.model.points() if core.model is not None else None
    np.testing.assert_allclose(got, expected[np.isfinite(expected[:, 0])], atol=1e-9)


def test_node_params_load_beside_the_run_parameters(tmp_path: object) -> None:
    from pathlib import Path

    path = Path(str(tmp_path)) / "p.toml"
    path.write_text(
        "[node]\noperator_timeout_s = 0.3\n"
        "static_frames = [['base_link', 'laser', 0.2, 0.0, 0.0]]\n"
        "[mpc]\nhorizon_steps = 4\n"
    )
    params, node = load_node_params(path, SystemParams())
    assert node.operator_timeout_s == 0.3 and node.static_frames[0][1] == "laser"
    assert params.mpc.horizon_steps == 4
    path.write_text("[node]\noperator_timeout = 0.3\n")
    with pytest.raises(ConfigError, match=r"p.toml: unknown key 'node.operator_timeout'"):
        load_node_params(path, SystemParams())
    path.write_text("[node]\ncontrol_period_s = -1\n")
    with pytest.raises(
        ConfigError, match=r"node.control_period_s must be a positive number, got -1"
    ):
        load_node_params(path, SystemParams())
