"""Baselines force-field, stop-zones and cbf: kernels, invariants and the closed loop."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from mpcteleop.avoidance.base import Envelope, Observation, Status
from mpcteleop.avoidance.baselines.cbf import CbfFilter, solve_scalar_qp
from mpcteleop.avoidance.baselines.force_field import ForceField, repulsion
from mpcteleop.avoidance.baselines.stop_zones import SpeedResponse, StopZones, time_to_collision
from mpcteleop.avoidance.registry import make_assist
from mpcteleop.config import params_from_mapping
from mpcteleop.errors import ConfigError
from mpcteleop.params import CbfParams, ForceFieldParams, StopZonesParams, SystemParams
from mpcteleop.report.metrics import run_metrics
from mpcteleop.sim.loop import run
from mpcteleop.sim.operators import CarelessOperator
from mpcteleop.sim.scenarios import get_scenario
from mpcteleop.sim.trace import Trace
from mpcteleop.sim.world import World

BASELINES = ("force-field", "stop-zones", "cbf")
P = SystemParams()
ENV = Envelope.of(P)  # r = 0.15 m (Table 6.1, thesis placement), c_max = 2 m/s


def _obs(
    pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
    v: float = 0.5,
    force: tuple[float, float, float] = (6.0, 0.0, 0.0),
    points: np.ndarray | None = None,
) -> Observation:
    th = pose[2]
    return Observation(
        t_s=1.0,
        x_s=np.array(pose),
        xd_s=np.array([v * math.cos(th), v * math.sin(th), 0.0]),
        force_t_s=np.array([0.9, 1.0]),
        force=np.array([force, force]),
        points=np.zeros((0, 2)) if points is None else points,
    )


# A head-on approach: a wall 3 m ahead, a hand pushing 6 N straight at it (0.5 m/s).
WALL = World("wall", walls=np.array([[3.0, -2.0, 3.0, 2.0]]), start=np.zeros(3))
PUSH = replace(P.operator, push=(6.0, 0.0, 0.0))


def _head_on(name: str) -> Trace:
    return run(WALL, P, make_assist(name, P), CarelessOperator(PUSH, 0.0), 8.0, 2)


@pytest.fixture(scope="module")
def wall_none() -> dict[str, object]:
    return run_metrics(_head_on("none"))


def test_unassisted_head_on_approach_collides(wall_none: dict[str, object]) -> None:
    assert wall_none["collisions"] == 1


@pytest.mark.parametrize("name", BASELINES)
def test_baseline_keeps_the_robot_off_the_wall(name: str) -> None:
    assist = make_assist(name, P)
    assert assist.name == name and assist.obstacles == "points"
    trace = _head_on(name)
    m = run_metrics(trace)
    assert m["collisions"] == 0 and m["min_clearance_m"] > 0.03
    # The robot did approach (it was not frozen from the start) and then stopped.
    assert trace["x_s"][-1, 0] > 2.0
    assert abs(trace["xd_s"][-1, 0]) < 0.05
    # Pushed back against the hand: the felt force opposes f_m.
    assert m["cos_nu_mean_active"] < -0.5


@pytest.mark.parametrize("name", BASELINES)
def test_zero_command_in_free_space(name: str) -> None:
    assist = make_assist(name, P)
    far = np.array([[5.0, 0.0], [0.0, 5.0], [-4.0, -4.0], [np.nan, 1.0]])
    for pts in (None, far):
        cmd = assist.step(_obs(points=pts))
        np.testing.assert_array_equal(cmd.c_d, np.zeros(3))
        assert cmd.status == Status.INACTIVE


@pytest.mark.parametrize("name", BASELINES)
def test_output_always_finite_and_bounded(name: str) -> None:
    assist = make_assist(name, P)
    rng = np.random.default_rng(7)
    bound = P.teleop.admittance[0] * P.master.force_limit[0]  # 2 m/s
    for _ in range(300):
        pts = rng.normal(scale=rng.choice([0.1, 0.5, 2.0]), size=(int(rng.integers(0, 60)), 2))
        if pts.size and rng.random() < 0.3:
            pts[0] = np.nan if rng.random() < 0.5 else 0.0  # no echo, or a point at the centre
        force = tuple(rng.normal(scale=rng.choice([1.0, 10.0, 1e4]), size=3))
        obs = _obs((0.0, 0.0, rng.uniform(-4, 4)), rng.uniform(-1, 1.5), force, pts)
        c = assist.step(obs).c_d
        assert c.shape == (3,) and np.all(np.isfinite(c))
        assert np.hypot(c[0], c[1]) <= bound + 1e-9 and abs(c[2]) <= 2.0


def test_speed_response_matches_the_closed_loop() -> None:
    r = SpeedResponse.from_teleop(P.teleop)
    assert r.g_f == pytest.approx(5 / 6) and r.g_c == pytest.approx(5 / 6) and r.instant == 0.5

    class Constant:
        name, obstacles = "constant", "none"

        def reset(self) -> None:
            return None

        def warmup(self) -> None:
            return None

        def step(self, obs: Observation) -> object:
            from mpcteleop.avoidance.base import AssistCommand

            return AssistCommand(c_d=np.array([-0.3, 0.0, 0.0]))

    world = get_scenario("empty").world
    op = CarelessOperator(PUSH, 0.0)
    trace = run(world, P, Constant(), op, 2.5, 0)  # type: ignore[arg-type]
    u = P.teleop.admittance[0] * PUSH.push[0]
    assert trace["xd_s"][-1, 0] == pytest.approx(r.g_f * u + r.g_c * -0.3, abs=5e-3)


def test_time_to_collision() -> None:
    pose = np.zeros(3)
    pts = np.array([[2.0, 0.0]])
    t = time_to_collision(pose, 0.5, 0.0, pts, 0.15, 5.0, 0.01)
    assert t == pytest.approx((2.0 - 0.15) / 0.5, abs=0.011)
    assert time_to_collision(pose, 0.5, 0.0, np.zeros((0, 2)), 0.15, 5.0, 0.01) == math.inf
    assert time_to_collision(pose, 0.5, 0.0, np.array([[0.1, 0.0]]), 0.15, 5.0, 0.01) == 0.0
    # On a left arc of radius 1 m the robot reaches (1, 1) after a quarter turn.
    t = time_to_collision(pose, 1.0, 1.0, np.array([[1.0, 1.0]]), 0.05, 5.0, 0.001)
    assert t == pytest.approx(math.pi / 2 - 0.05, abs=0.01)


def test_stop_zone_scales() -> None:
    sz = StopZones(StopZonesParams(), SpeedResponse.from_teleop(P.teleop), ENV)
    two = np.array([[1.0, 0.0], [1.0, 0.01]])
    assert sz.scale(_obs(v=0.0, force=(0.0, 0, 0), points=two * 0.2), 0.0)[0] == 0.0  # stop box
    assert sz.scale(_obs(v=0.0, force=(0.0, 0, 0), points=two * 0.5), 0.0)[0] == 0.3  # slowdown
    assert sz.scale(_obs(points=two * 0.5 + [0.0, 1.0]), 0.5)[0] == 1.0  # beside: nothing
    # Approach: 1.0 m ahead at 1 m/s, M = 1.2 s: scale = t_hit / M.
    s, _ = sz.scale(_obs(v=1.0, points=np.array([[1.0, 0.0]])), 0.0)
    assert s == pytest.approx((1.0 - 0.15) / 1.2, abs=0.05)
    # The command halves the realised speed by cancelling half the operator's command.
    cmd = sz.step(_obs(v=0.5, force=(6.0, 0, 0), points=two * 0.2))
    np.testing.assert_allclose(cmd.c_d, [-0.6, 0.0, 0.0])


def test_repulsion_law_and_combination() -> None:
    fp = ForceFieldParams()
    d = 0.3  # clearance beyond the radius
    c, n = repulsion(np.zeros(2), np.array([[ENV.radius_m + d, 0.0]]), fp, ENV)
    assert n == 1
    np.testing.assert_allclose(c, [-fp.gain_m2_s * (1 / d - 1 / fp.influence_m), 0.0])
    # Repeated points change nothing; mirrored points cancel across.
    same, _ = repulsion(np.zeros(2), np.tile([[ENV.radius_m + d, 0.0]], (30, 1)), fp, ENV)
    np.testing.assert_allclose(same, c)
    sym, _ = repulsion(np.zeros(2), np.array([[0.3, 0.3], [0.3, -0.3]]), fp, ENV)
    assert sym[1] == pytest.approx(0.0, abs=1e-12) and sym[0] < 0
    # The lateral push steers away: a wall on the left turns the robot right.
    cmd = ForceField(fp, ENV).step(_obs(points=np.array([[0.2, 0.3], [0.3, 0.3]])))
    assert cmd.c_d[2] < 0


def _brute(k: np.ndarray, b: np.ndarray, rho: float, c_max: float) -> float:
    c = np.linspace(-c_max, c_max, 400_001)
    s = np.maximum(0.0, (b[None, :] - k[None, :] * c[:, None]).max(axis=1))
    return float((c * c + rho * s * s).min())


def test_scalar_qp_is_exact() -> None:
    rng = np.random.default_rng(3)
    for _ in range(40):
        n = int(rng.integers(1, 8))
        k, b = rng.normal(size=n), rng.normal(size=n)
        rho, c_max = float(rng.choice([1.0, 10.0, 1e3])), 2.0
        c, s = solve_scalar_qp(k, b, rho, c_max)
        assert abs(c) <= c_max and s >= 0 and np.all(k * c + s >= b - 1e-12)
        assert c * c + rho * s * s <= _brute(k, b, rho, c_max) + 1e-6


def _barrier_rates(obs: Observation, c_d: np.ndarray, params: CbfParams) -> np.ndarray:
    """``dh_i/dt + alpha h_i`` per point, h_i = |p_i - x| - r, at the steady-state velocity of
    (4.4) under the latest hand force and c_d: ``0 = (P_uxx (I - Omega) - I) v + P_uxx a f_m
    + P_uxc c_d``, ``P_uxx = w_x / (w_x + w_c) P``, ``P_uxc = w_c / (w_x + w_c) P`` (E2)."""
    t, th = P.teleop, float(obs.x_s[2])
    J = np.array([[math.cos(th), 0.0], [math.sin(th), 0.0], [0.0, 1.0]])
    Pxx, Pxc = (w / (t.w_x + t.w_c) * J @ J.T for w in (t.w_x, t.w_c))
    f_m = np.asarray(obs.force)[-1]
    v = np.linalg.solve(np.eye(3) - Pxx @ np.diag(1.0 - np.asarray(t.omega)),
                        Pxx @ (np.asarray(t.admittance) * f_m) + Pxc @ c_d)  # fmt: skip
    delta = np.asarray(obs.points) - obs.x_s[:2]
    dist = np.hypot(delta[:, 0], delta[:, 1])
    return -(delta / dist[:, None]) @ v[:2] + params.alpha_1_s * (dist - ENV.radius_m)


def test_cbf_keeps_the_barrier_when_feasible() -> None:
    """The returned command meets dh/dt + alpha h >= 0 at every barrier, up to the slack an
    OK step allows, and no more than needed: the tightest barrier is active. Also for
    barriers ahead and behind within 1 cm of r, pushed at 20 N: c_d must cancel the push."""
    prm = CbfParams()
    f = CbfFilter(prm, SpeedResponse.from_teleop(P.teleop), ENV)
    ahead = _obs(
        v=0.5, force=(8.0, 0.0, 0.0), points=np.array([[0.6, 0.0], [0.5, 0.2], [0.7, -0.3]])
    )
    trap = _obs(v=0.0, force=(20.0, 0, 0), points=np.array([[0.16, 0.0], [-0.16, 0.0]]))
    for obs in (ahead, trap):
        assert np.any(_barrier_rates(obs, np.zeros(3), prm) < 0.0)  # c_d = 0 breaks one
        cmd = f.step(obs)
        assert cmd.status == Status.OK and cmd.c_d[0] < 0
        rates = _barrier_rates(obs, cmd.c_d, prm)
        assert rates.min() >= -prm.slack_tol_m_s
        assert rates.min() <= prm.slack_tol_m_s


@pytest.mark.parametrize(
    ("cls", "field", "value"),
    [
        (ForceFieldParams, "influence_m", -1.0),
        (ForceFieldParams, "gain_m2_s", math.nan),
        (StopZonesParams, "slowdown_ratio", 1.5),
        (StopZonesParams, "min_points", 0),
        (CbfParams, "alpha_1_s", 0.0),
        (CbfParams, "n_nearest", 0),
    ],
)
def test_params_are_validated(cls: type, field: str, value: float) -> None:
    with pytest.raises(ConfigError, match=field):
        cls(**{field: value})


@pytest.mark.parametrize(
    ("name", "group", "field", "value", "attr"),
    [
        ("force-field", "force_field", "gain_m2_s", 0.2, "params"),
        ("cbf", "cbf", "alpha_1_s", 0.5, "params"),
        ("stop-zones", "stop_zones", "stop_distance_m", 0.3, "params"),
    ],
)
def test_baseline_settings_come_from_the_system_params(
    name: str, group: str, field: str, value: float, attr: str
) -> None:
    """A ``[force_field]``, ``[cbf]`` or ``[stop_zones]`` table reaches the baseline; its
    radius and command bound are the system's, as every assistance's."""
    params = params_from_mapping({group: {field: value}, "sonar": {"mode": "sensor"}})
    assist = make_assist(name, params)
    assert getattr(getattr(assist, attr), field) == value
    env = assist.envelope  # type: ignore[attr-defined]
    assert env.radius_m == params.robot.radius_m  # r = 0.15 raised to the footprint (E22)
    assert env.max_command_m_s == pytest.approx(
        params.teleop.admittance[0] * params.master.force_limit[0]
    )
