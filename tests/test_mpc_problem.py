"""The MPC problem (4.23)/(5.18): derivatives, culling, distances, forecast clipping; E14-E18."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Literal

import numpy as np
import pytest

from mpcteleop.avoidance.base import Observation
from mpcteleop.avoidance.mpc import problem as mp
from mpcteleop.avoidance.mpc.model import build_model
from mpcteleop.avoidance.mpc.sqp import solve_sqp
from mpcteleop.geometry import point_segment_distance, point_segment_distance_thesis
from mpcteleop.params import MpcParams, TeleopParams

TELEOP = TeleopParams()
MODEL = build_model(TELEOP, 0.2)


def _observation(rng: np.random.Generator, *, push: float = 3.0) -> Observation:
    t = np.linspace(-0.2, 0.0, 21)
    force = np.outer(np.ones_like(t), [push, 1.0, 0.3]) + np.outer(t, [2.0, 0.0, 1.0])
    segs = np.hstack([rng.uniform(-1, 1, (10, 2)), rng.uniform(-1, 1, (10, 2))])
    return Observation(t_s=0.0, x_s=np.array([0.0, 0.0, 0.4]), xd_s=np.array([0.3, 0.2, 0.5]),
                       force_t_s=t, force=force, points=rng.uniform(-1, 1, (50, 2)),
                       segments=segs)  # fmt: skip


@pytest.mark.parametrize(
    ("kind", "distance"), [("points", "exact"), ("segments", "exact"), ("segments", "thesis")]
)
def test_analytic_derivatives_match_finite_differences(
    kind: Literal["points", "segments"], distance: Literal["exact", "thesis"],
    rng: np.random.Generator,
) -> None:  # fmt: skip
    """Gradient and exact Hessian of (4.21), Jacobians of (4.11)-(4.13), (4.18)/(5.18)."""
    pr = mp.build_problem(_observation(rng), MODEL, MpcParams(distance=distance), kind)
    z = rng.normal(size=10) * 0.5
    ev = mp.evaluate(pr, z)
    h = 1e-6
    for q in range(10):
        zp, zm = z.copy(), z.copy()
        zp[q] += h
        zm[q] -= h
        ep, em = mp.evaluate(pr, zp), mp.evaluate(pr, zm)
        assert (ep.cost - em.cost) / (2 * h) == pytest.approx(ev.grad[q], abs=1e-6)
        assert np.allclose((ep.grad - em.grad) / (2 * h), ev.hess[:, q], atol=1e-5)
        assert np.allclose((ep.hard - em.hard) / (2 * h), ev.hard_jac[:, q], atol=1e-6)
        fd = (ep.collision - em.collision) / (2 * h)
        assert np.allclose(fd, ev.collision_jac[:, q], atol=1e-6)


def test_distances_are_those_of_the_geometry_kernels(rng: np.random.Generator) -> None:
    """E17: exact clamped distance by default, the (5.19) blend as the thesis option."""
    obs = _observation(rng)
    cases = ((MpcParams(distance="exact"), point_segment_distance),
             (MpcParams(distance="thesis"), point_segment_distance_thesis))  # fmt: skip
    for mpc, ref_fn in cases:
        pr = mp.build_problem(obs, MODEL, mpc, "segments")
        ev = mp.evaluate(pr, np.zeros(10))
        ref = ref_fn(ev.states[1:, :2], pr.obstacles)  # (k, N)
        for i in range(5):  # rows per step, nearest first
            mine = np.sort(0.15 - ev.collision[ev.collision_step == i])
            assert np.allclose(mine, np.sort(ref[i]), atol=1e-12)


def test_free_space_optimum_is_small_and_aligned() -> None:
    """E14: nothing in reach, f_m along the heading: cos(nu) ~ 1, |f_c| ~ (lam eps / 2)^(1/3)."""
    mpc = MpcParams()
    target = (mpc.angle_weight * mpc.eps / 2.0) ** (1.0 / 3.0)
    for th, push in ((0.3, 3.0), (2.0, 4.5), (-1.0, 1.0)):
        head = np.array([math.cos(th), math.sin(th), 0.0])
        t = np.linspace(-0.2, 0.0, 21)
        obs = Observation(t_s=0.0, x_s=np.array([1.0, 2.0, th]), xd_s=0.3 * head,
                          force_t_s=t, force=np.tile(push * head, (21, 1)))  # fmt: skip
        pr = mp.build_problem(obs, MODEL, mpc, "segments")
        res = solve_sqp(pr, np.vstack(mp.start_plans(pr)))
        assert res.status == 0
        thetas = np.concatenate([[pr.x0[2]], res.states[1:-1, 2]])
        zz = res.z.reshape(-1, 2)
        f_c = np.stack([zz[:, 0] * np.cos(thetas), zz[:, 0] * np.sin(thetas), zz[:, 1]], axis=1)
        norm = np.linalg.norm(f_c, axis=1)
        cos_nu = (f_c * pr.f_hat).sum(axis=1) / norm / np.linalg.norm(pr.f_hat, axis=1)
        assert np.all(cos_nu > 0.999)
        assert np.allclose(norm, target, rtol=0.02)


def test_culling_far_obstacles_changes_nothing(rng: np.random.Generator) -> None:
    obs = _observation(rng)
    pr = mp.build_problem(obs, MODEL, MpcParams(), "segments")
    far = np.hstack([rng.uniform(5, 50, (5000, 2)), rng.uniform(5, 50, (5000, 2))])
    obs_far = Observation(t_s=obs.t_s, x_s=obs.x_s, xd_s=obs.xd_s, force_t_s=obs.force_t_s,
                          force=obs.force, segments=np.vstack([obs.segments, far]))  # fmt: skip
    pr_far = mp.build_problem(obs_far, MODEL, MpcParams(), "segments")
    assert pr_far.n_obstacles == pr.n_obstacles + 5000
    assert np.array_equal(pr_far.obstacles, pr.obstacles)
    z0 = np.vstack(mp.start_plans(pr))
    assert np.array_equal(solve_sqp(pr, z0).z, solve_sqp(pr_far, z0).z)


@pytest.mark.parametrize("kind", ["points", "segments"])
def test_extra_obstacles_are_as_if_the_observation_held_them(
    kind: Literal["points", "segments"], rng: np.random.Generator
) -> None:
    """The unseen sector's obstacles (E21) join after the observed ones: the same culled
    set, order (ties by distance in row order: a stable sort), d0 and count."""
    obs = _observation(rng)
    cols = 2 if kind == "points" else 4
    own = np.asarray(obs.points if kind == "points" else obs.segments)
    assert np.array_equal(obs.x_s[:2], [0.0, 0.0])
    mirrors = -own[:8]  # the same distance to the robot at the origin, bit for bit: ties
    extra = np.vstack([rng.uniform(-1.5, 1.5, (6, cols)), mirrors])
    field = "points" if kind == "points" else "segments"
    held = replace(obs, **{field: np.vstack([own, extra])})
    a = mp.build_problem(held, MODEL, MpcParams(), kind)
    b = mp.build_problem(obs, MODEL, MpcParams(), kind, extra=extra)
    assert a.n_obstacles == b.n_obstacles == own.shape[0] + extra.shape[0]
    assert np.array_equal(a.obstacles, b.obstacles) and np.array_equal(a.obstacle_d0, b.obstacle_d0)
    assert np.all(np.diff(b.obstacle_d0) >= 0.0)
    rows = [tuple(r) for r in b.obstacles]
    pairs = [(rows.index(tuple(o)), rows.index(tuple(m)))
             for o, m in zip(own, mirrors, strict=False) if tuple(m) in rows]  # fmt: skip
    assert len(pairs) >= 6
    assert all(j == i + 1 for i, j in pairs)  # each observed row first, its tie right after


def test_culling_radius_is_exact(rng: np.random.Generator) -> None:
    """An obstacle just inside the reach is kept, just outside dropped; inside it could bind."""
    obs = _observation(rng)
    reach = mp.reach_radius(MODEL, MpcParams(), np.concatenate([obs.x_s, obs.xd_s]))
    mpc = MpcParams()
    assert reach > mpc.horizon_steps * mpc.step_s * mpc.speed_threshold_m_s + mpc.radius_m
    pts = np.array([[reach - 1e-6, 0.0], [0.0, reach + 1e-6]])
    o2 = Observation(t_s=0.0, x_s=np.zeros(3), xd_s=obs.xd_s, force_t_s=obs.force_t_s,
                     force=obs.force, points=pts)  # fmt: skip
    pr = mp.build_problem(o2, MODEL, mpc, "points")
    assert np.array_equal(pr.obstacles, pts[:1])


def test_force_constraint_feasible_at_zero_whatever_the_forecast() -> None:
    """E15: (4.13) uses the forecast clipped to the threshold, so z = 0 always meets it."""
    t = np.linspace(-0.2, 0.0, 21)
    force = np.stack([20.0 + 50.0 * (t + 0.2), -9.0 * np.ones_like(t), 3.0 + 0 * t], axis=1)
    obs = Observation(t_s=0.0, x_s=np.zeros(3), xd_s=np.zeros(3), force_t_s=t, force=force)
    pr = mp.build_problem(obs, MODEL, MpcParams(), "points")
    assert np.all(np.abs(pr.f_con) <= pr.F)
    assert np.all(np.abs(pr.f_hat) <= np.abs(force).max(axis=0) + 1e-12)
    hard = mp.evaluate(pr, np.zeros(10)).hard.reshape(5, 9)
    assert np.all(hard[:, 3:] <= 1e-12)


def test_objective_is_the_cost_for_a_feasible_plan(rng: np.random.Generator) -> None:
    obs = _observation(rng, push=1.0)
    # A steady 1 N push from rest with the points moved 3 m out: the free-space plan then
    # meets every constraint.
    far = replace(
        obs,
        xd_s=np.zeros(3),
        force=np.tile([1.0, 0.0, 0.0], (obs.force.shape[0], 1)),
        points=obs.points * 0.3 + np.array([3.0, 0.0]),
    )
    pr = mp.build_problem(far, MODEL, MpcParams(), "points")
    z = mp.free_space_guess(pr)
    assert mp.violations(pr, z) == (0.0, 0.0)
    assert mp.objective(pr, z) == pytest.approx(mp.evaluate(pr, z).cost, abs=1e-12)
    # Near obstacles the plan collides: the l1 collision penalty and the worst hard
    # violation's penalty (E16) are added to the cost.
    near = mp.build_problem(obs, MODEL, MpcParams(), "points")
    ev = mp.evaluate(near, z)
    col, hard = mp.violations(near, z)
    assert col > 0.0
    penalty = mp.COLLISION_PENALTY_PER_M * np.maximum(ev.clearance_viol, 0.0).sum()
    penalty += mp.HARD_PENALTY * hard
    assert mp.objective(near, z) == pytest.approx(ev.cost + penalty, rel=1e-9)
    z_bad = np.full(10, 50.0)  # far beyond the force threshold
    assert mp.objective(pr, z_bad) > mp.evaluate(pr, z_bad).cost + 1e3


def test_shift_plan_and_first_command() -> None:
    z = np.arange(10.0)
    assert np.array_equal(mp.shift_plan(z), [2, 3, 4, 5, 6, 7, 8, 9, 8, 9])
    assert np.array_equal(mp.shift_plan(z, np.array([-1.0, -2.0]))[-2:], [-1, -2])
    t = np.linspace(-0.2, 0.0, 3)
    obs = Observation(t_s=0.0, x_s=np.array([0.0, 0.0, 0.5]), xd_s=np.zeros(3), force_t_s=t,
                      force=np.zeros((3, 3)))  # fmt: skip
    pr = mp.build_problem(obs, MODEL, MpcParams(), "points")
    cd, _poses = mp.commands(pr, z)
    assert np.allclose(mp.first_command(pr, z), cd[0])


def test_problems_take_their_parameters_fresh_or_shared(rng: np.random.Generator) -> None:
    """The parameter-only parts are shared between problems of one parameter set, and
    parameters given as lists (not hashable, so not shared) build the same problem."""
    obs = _observation(rng)
    mpc = MpcParams(step_weights=(1.0, 2.0, 3.0, 4.0, 5.0), force_weight=(1.0, 2.0, 30.0))
    listed = MpcParams(step_weights=[1.0, 2.0, 3.0, 4.0, 5.0], force_weight=(1.0, 2.0, 30.0))  # type: ignore[arg-type]
    a, b = mp.build_problem(obs, MODEL, mpc, "points"), mp.build_problem(obs, MODEL, mpc, "points")
    c = mp.build_problem(obs, MODEL, listed, "points")
    assert a.w is b.w and a.prm is b.prm
    np.testing.assert_array_equal(c.w, [1.0, 2.0, 3.0, 4.0, 5.0])
    np.testing.assert_array_equal(c.Q, [1.0, 2.0, 30.0])
    for field in ("x0", "f_hat", "f_con", "obstacles", "obstacle_d0", "F"):
        np.testing.assert_array_equal(getattr(a, field), getattr(c, field))
    assert c.prm == a.prm
    segs = mp.build_problem(obs, MODEL, mpc, "segments")
    assert segs.prm.segments and not a.prm.segments and segs.n_obstacles == 10
