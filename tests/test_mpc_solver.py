"""Solvers of (4.23)/(5.18): the QP, the SQP against SLSQP, the MPC block; E14, E16, E19."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from mpcteleop.avoidance.base import Observation, Status
from mpcteleop.avoidance.mpc import problem as mp
from mpcteleop.avoidance.mpc._qp import _qp_solve
from mpcteleop.avoidance.mpc.assistance import MpcAssistance
from mpcteleop.avoidance.mpc.model import build_model
from mpcteleop.avoidance.mpc.reference import solve_slsqp
from mpcteleop.avoidance.mpc.sqp import SqpSettings, solve_sqp
from mpcteleop.bench.problem_io import load_problems, save_problems
from mpcteleop.bench.solver import make_episodes, run_solver_bench
from mpcteleop.params import MpcParams, SystemParams, TeleopParams

PARAMS = SystemParams()
MODEL = build_model(PARAMS.teleop, PARAMS.mpc.step_s)


def _projection(theta: float) -> np.ndarray:
    """P(theta) = J_s J_s^T of (3.26), E2: onto the heading, and the rotation."""
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c * c, c * s, 0.0], [c * s, s * s, 0.0], [0.0, 0.0, 1.0]])


def _felt(teleop: TeleopParams, theta: float, c_d: np.ndarray) -> np.ndarray:
    """f_c = a^-1 P_uxx^+ P_uxc c_d (3.24), E3: ``(w_c / w_x) a^-1 P(theta) c_d`` [N, N, N m]."""
    a = np.asarray(teleop.admittance)
    return (teleop.w_c / teleop.w_x) * (_projection(theta) @ c_d) / a


def _forecast(obs: Observation, mpc: MpcParams, i: int) -> np.ndarray:
    """(4.7), E15: the least-squares line through the samples of the last window, at t + i T_s,
    bounded by the threshold or the largest force seen in the window."""
    t, f = np.asarray(obs.force_t_s), np.asarray(obs.force)
    sel = t >= t[-1] - mpc.forecast_window_s
    slope, icpt = np.polyfit(t[sel], f[sel], 1)
    bound = np.maximum(mpc.force_threshold, np.abs(f[sel]).max(axis=0))
    return np.clip(slope * (obs.t_s + i * mpc.step_s) + icpt, -bound, bound)


@pytest.fixture(scope="module")
def episodes() -> dict[str, list[list[Observation]]]:
    """Synthetic closed-loop problems near walls (the benchmark's generator)."""
    return {
        "segments": make_episodes("segments", 10, 3, 4, seed=0),
        "points": make_episodes("points", 10, 2, 4, seed=1),
    }


def test_qp_solution_satisfies_kkt(rng: np.random.Generator) -> None:
    """Goldfarb-Idnani: primal and dual feasibility, stationarity, complementarity."""
    for _ in range(20):
        n, m = 8, 25
        M = rng.normal(size=(n, n))
        H = M @ M.T + 0.1 * np.eye(n)
        g, C = rng.normal(size=n), rng.normal(size=(m, n))
        # Feasible by construction (a point strictly inside), so every QP has an answer.
        b = C @ rng.normal(size=n) + rng.uniform(0.0, 1.0, m)
        x, u = np.empty(n), np.empty(m)
        rows = np.arange(m, dtype=np.int64)
        status, _ = _qp_solve(H, g, C, b, rows, m, n, 0, x, u)
        assert status == 0
        assert np.all(C @ x - b <= 1e-8)
        assert np.all(u >= -1e-12)
        assert np.allclose(H @ x + g + C.T @ u, 0.0, atol=1e-8)
        assert np.allclose(u * (C @ x - b), 0.0, atol=1e-8)


@pytest.mark.parametrize("kind", ["segments", "points"])
def test_ok_plans_meet_every_constraint(
    kind: str, episodes: dict[str, list[list[Observation]]]
) -> None:
    """Whenever the production solver reports OK, the plan meets all constraints (E16)."""
    st = SqpSettings()
    for ep in episodes[kind]:
        for obs in ep:
            pr = mp.build_problem(obs, MODEL, PARAMS.mpc, kind)  # type: ignore[arg-type]
            res = solve_sqp(pr, np.vstack(mp.start_plans(pr)), st)
            assert np.all(np.isfinite(res.z))
            if res.status == Status.OK:
                col, hard = mp.violations(pr, res.z)
                assert col <= st.feas_tol_m and hard <= st.hard_tol


@pytest.mark.parametrize("kind", ["segments", "points"])
def test_production_matches_or_beats_the_reference(
    kind: str, episodes: dict[str, list[list[Observation]]]
) -> None:
    """SQP vs SLSQP on the identical problem from the same starts: within 1 % or lower."""
    for ep in episodes[kind]:
        for obs in ep[:2]:
            pr = mp.build_problem(obs, MODEL, PARAMS.mpc, kind)  # type: ignore[arg-type]
            z0 = np.vstack(mp.start_plans(pr))
            j_sqp = mp.objective(pr, solve_sqp(pr, z0).z, 1e-4, 1e-6)
            j_ref = mp.objective(pr, solve_slsqp(pr, z0).z, 1e-4, 1e-6)
            assert j_sqp <= j_ref + 0.01 * max(1.0, abs(j_ref))


@pytest.mark.parametrize("kind", ["segments", "points"])
def test_multi_start_keeps_the_best_end_of_every_start(
    kind: str, episodes: dict[str, list[list[Observation]]]
) -> None:
    """With multi_start the SQP runs from each candidate start of the loop (free space, brake,
    shifted plans) and keeps the end of lowest merit: the plan of the best single-start solve
    bit for bit, every start's iterations counted; never worse than descending from the
    start of lowest merit, and better on some problem."""
    assist = MpcAssistance(PARAMS, kind)
    captured: list[tuple[mp.MpcProblem, np.ndarray]] = []
    solve = assist.solve

    def spy(problem: mp.MpcProblem, starts: np.ndarray) -> object:
        captured.append((problem, starts.copy()))
        return solve(problem, starts)

    assist.solve = spy  # type: ignore[method-assign]
    for ep in episodes[kind]:
        assist.reset()
        for obs in ep:
            assist.step(obs)
    st, multi_st = SqpSettings(), SqpSettings(multi_start=True)
    gains = []
    for pr, starts in captured:
        each = [solve_sqp(pr, row, st) for row in starts]
        best = min(range(len(each)), key=lambda c: each[c].objective)
        multi, single = solve_sqp(pr, starts, multi_st), solve_sqp(pr, starts, st)
        assert multi.objective == each[best].objective
        assert np.array_equal(multi.z, each[best].z)
        assert multi.iterations == sum(r.iterations for r in each)
        assert multi.objective <= single.objective
        gains.append(single.objective - multi.objective)
    assert max(gains) > 1e-3


def _stuck_observation() -> Observation:
    """The robot 5 cm from a wall (inside r = 0.15 m), pushed into it at 8 N."""
    t = np.linspace(-0.2, 0.0, 21)
    return Observation(t_s=0.0, x_s=np.zeros(3), xd_s=np.array([0.5, 0.0, 0.0]), force_t_s=t,
                       force=np.tile([8.0, 0.0, 0.0], (21, 1)),
                       points=np.array([[0.05, y] for y in np.linspace(-0.5, 0.5, 21)]),
                       segments=np.array([[0.05, -1.0, 0.05, 1.0]]))  # fmt: skip


@pytest.mark.parametrize("kind", ["segments", "points"])
def test_infeasible_problem_gives_bounded_command(kind: str) -> None:
    """E16: already within r the problem is infeasible: SOFT, counted once. The least-slack
    plan cuts through the thin wall, so the brake ``-(w_x/w_c) P a f_m_hat`` is applied: within
    the robot's speed limits, it cancels the push and the robot stops short of the wall."""
    assist = MpcAssistance(PARAMS, kind)
    obs = _stuck_observation()
    cmd = assist.step(obs)
    assert cmd.status == Status.SOFT
    assert assist.counts == {**dict.fromkeys(assist.counts, 0), "soft": 1}
    tp, robot = PARAMS.teleop, PARAMS.robot
    f_hat = _forecast(obs, PARAMS.mpc, 1)  # the 8 N push: beyond F, kept (E15)
    brake = -(tp.w_x / tp.w_c) * _projection(0.0) @ (np.asarray(tp.admittance) * f_hat)
    np.testing.assert_allclose(cmd.c_d, brake, rtol=1e-12, atol=1e-12)
    assert math.hypot(cmd.c_d[0], cmd.c_d[1]) <= robot.max_speed_m_s
    assert abs(cmd.c_d[2]) <= robot.max_turn_rate_rad_s
    # With the push cancelled the forward speed of (4.4) decays from 0.5 m/s at the rate
    # C (1 - w_x/(w_x+w_c) (1 - Omega_x)): the robot rests 0.5 m/s / rate ahead, in 3 mm.
    rate = tp.cutoff_rad_s * (1.0 - tp.w_x / (tp.w_x + tp.w_c) * (1.0 - tp.omega[0]))
    expected = np.tile([0.5 / rate, 0.0, 0.0], (PARAMS.mpc.horizon_steps, 1))
    np.testing.assert_allclose(cmd.predicted, expected, rtol=1e-9, atol=1e-12)
    assert assist.plan is None  # the brake is a fallback: the rejected plan is not kept


def test_assistance_protocol_and_free_space() -> None:
    """Names, the free-space answer (INACTIVE, E14), warm start (E19), reset, predictions."""
    pts, segs = MpcAssistance(PARAMS, "points"), MpcAssistance(PARAMS)
    assert (pts.name, pts.obstacles, segs.name, segs.obstacles) == (
        "mpc-points", "points", "mpc-lines", "segments",
    )  # fmt: skip
    t = np.linspace(-0.2, 0.0, 21)
    obs = Observation(t_s=0.0, x_s=np.zeros(3), xd_s=np.array([0.3, 0.0, 0.0]), force_t_s=t,
                      force=np.tile([3.0, 0.0, 0.0], (21, 1)))  # fmt: skip
    cmd = segs.step(obs)
    assert cmd.status == Status.INACTIVE
    assert cmd.predicted.shape == (5, 3) and cmd.solve_ms > 0.0
    assert 0.0 < cmd.c_d[0] < 0.01  # tiny and along f_m (E14): 0.027 N times a = 0.1
    assert segs.plan is not None
    segs.reset()
    assert segs.plan is None and segs.counts["inactive"] == 0


def test_non_isotropic_model_solves() -> None:
    """E14 on the scipy (objmode) path, a_x != a_y and Omega_x != Omega_y: in free space f_c
    is the optimum of (4.21) along f_m, near (lambda eps / 2)^(1/3), and the prediction runs
    along the heading at the steady-state speed of (4.4)."""
    teleop = TeleopParams(admittance=(0.1, 0.12, 10.0), omega=(0.2, 0.25, 0.2))
    mpc = MpcParams()
    assist = MpcAssistance(replace(PARAMS, teleop=teleop, mpc=mpc), "points")
    assert not assist.model.isotropic
    th, push, v0 = 0.7, 3.0, 0.3
    h, a = np.array([math.cos(th), math.sin(th), 0.0]), np.asarray(teleop.admittance)
    # f_c = a^-1 P c_d can only point along a^-1 h (3.24): the hand pushes that way.
    f_dir = h / a / np.linalg.norm(h / a)
    t = np.linspace(-0.2, 0.0, 21)
    obs = Observation(t_s=0.0, x_s=np.array([0.0, 0.0, th]), xd_s=v0 * h, force_t_s=t,
                      force=np.tile(push * f_dir, (t.size, 1)))  # fmt: skip
    cmd = assist.step(obs)
    assert cmd.status == Status.INACTIVE
    f_c = _felt(teleop, th, cmd.c_d)
    # Each step's term of (4.21) with the smooth norm, for f_c = s f_dir:
    # q s^2 - lambda' s / (sqrt(s^2 + eps^2) + eps), lambda' = lambda |f_m| / (|f_m| + eps).
    eps, q = mpc.eps, float(f_dir @ (np.asarray(mpc.force_weight) * f_dir))
    lam = mpc.angle_weight * push / (push + eps)
    best = minimize_scalar(
        lambda s: q * s * s - lam * s / (math.sqrt(s * s + eps * eps) + eps),
        bounds=(0.0, 1.0), method="bounded", options={"xatol": 1e-12},
    ).x  # fmt: skip
    # The SQP starts at E14's closed form (E19) and only lowers the cost: no farther from
    # the optimum than that form, O(eps / |f_c|) = 0.4 %.
    np.testing.assert_allclose(f_c, best * f_dir, rtol=0.0, atol=5e-3 * best)
    assert np.linalg.norm(f_c) == pytest.approx((lam * eps / (2.0 * q)) ** (1.0 / 3.0), rel=1e-2)
    # Every step the same command: after the first step's transient (rates >= 0.6 C, so
    # e^(-0.6 C T_s) ~ 1e-17 remains) the robot moves along h at the steady state of (4.4),
    # v = (w_x h.(a f_m) + w_c h.c_d) / ((w_x + w_c) - w_x h.(I - Omega) h), not turning.
    wx, wc = teleop.w_x / (teleop.w_x + teleop.w_c), teleop.w_c / (teleop.w_x + teleop.w_c)
    om = np.asarray(teleop.omega)
    v = (wx * h @ (a * push * f_dir) + wc * h @ cmd.c_d) / (1.0 - wx * h @ ((1.0 - om) * h))
    steps = np.diff(cmd.predicted, axis=0)
    np.testing.assert_allclose(steps[:, :2], np.tile(v * h[:2] * mpc.step_s, (4, 1)), atol=1e-9)
    np.testing.assert_allclose(cmd.predicted[:, 2], th, atol=1e-9)


def test_slsqp_assistance_and_recorded_problems(
    tmp_path: Path, episodes: dict[str, list[list[Observation]]]
) -> None:
    """Recorded problems come back as they were. On them the SLSQP assistance's OK plans keep
    r from every point and the force bound (4.13) at every step, its failures apply the brake
    (E16), and it never beats the SQP by more than 1 % of the penalised objective."""
    ep = episodes["points"][0]
    path = save_problems(tmp_path / "rec.npz", ep, PARAMS, "points")
    rec = load_problems(path)
    assert rec.params == PARAMS and rec.obstacles == "points"
    pairs = zip(ep, rec.observations, strict=True)
    assert all(np.array_equal(a.points, b.points) for a, b in pairs)
    mpc, tp = rec.params.mpc, rec.params.teleop
    ref = MpcAssistance(rec.params, rec.obstacles, "slsqp")
    sqp = MpcAssistance(rec.params, rec.obstacles)
    F, adm, r = np.asarray(mpc.force_threshold), np.asarray(tp.admittance), ref.mpc.radius_m
    tol_m, tol_hard = 1e-4, 1e-6  # the status tolerances of solve_slsqp
    n_ok = 0
    for obs in rec.observations:
        problem = mp.build_problem(obs, ref.model, ref.mpc, "points")
        res = ref.solve(problem, ref.starts(problem, obs.t_s))
        cmd = ref.step(obs)
        sqp.step(obs)
        f_hat = [_forecast(obs, mpc, i) for i in range(1, mpc.horizon_steps + 1)]
        if res.status == Status.OK:
            n_ok += 1
            np.testing.assert_allclose(cmd.c_d, mp.first_command(problem, res.z), atol=1e-12)
            c_d, poses = mp.commands(problem, res.z)
            dist = np.hypot(*(poses[:, None, :2] - obs.points[None]).transpose(2, 0, 1))
            assert dist.min() >= r - tol_m
            heading = np.concatenate([[obs.x_s[2]], poses[:-1, 2]])  # frozen per step (E7)
            for i in range(mpc.horizon_steps):
                total = np.clip(f_hat[i], -F, F) + _felt(tp, heading[i], c_d[i])
                assert np.all(np.abs(total) <= F * (1.0 + tol_hard))
        elif res.status == Status.FAILED:  # mpc.fallback = 'brake'
            brake = -(tp.w_x / tp.w_c) * _projection(obs.x_s[2]) @ (adm * f_hat[0])
            np.testing.assert_allclose(cmd.c_d, brake, atol=1e-9)
        if ref.plan is not None and sqp.plan is not None:
            j_ref = mp.objective(problem, ref.plan, 1e-4, 1e-6)
            j_sqp = mp.objective(problem, sqp.plan, 1e-4, 1e-6)
            assert j_ref >= j_sqp - 0.01 * max(1.0, abs(j_sqp))
    assert n_ok >= 1


def test_bench_function_reports_per_solver_and_set(
    tmp_path: Path, episodes: dict[str, list[list[Observation]]]
) -> None:
    """Per set and solver, on recorded problems: n counts them, p50 <= p99 <= max, the
    speed-up is the reference's p50 over the solver's, and the success rate, violations and
    cost gap are those of its plans, the gap against the other solver's (SLSQP's) plan on
    the same problem; the SQP is nowhere worse by 1 %."""
    ep = episodes["segments"][0]
    rec = load_problems(save_problems(tmp_path / "rec.npz", ep, PARAMS, "segments"))
    out = run_solver_bench(
        sets=(), recorded=[rec.observations], recorded_kind="segments", params=rec.params
    )
    assert list(out) == ["recorded"] and list(out["recorded"]) == ["sqp", "slsqp"]
    # The same problems walked by each solver, warm-started from its own plans (E19).
    objs, ok, col, hard = {}, {}, {}, {}
    for solver in ("sqp", "slsqp"):
        assist = MpcAssistance(rec.params, "segments", solver)
        rows = []
        for obs in rec.observations:
            good = assist.step(obs).status in (Status.OK, Status.INACTIVE)
            pr = mp.build_problem(assist.observe(obs), assist.model, assist.mpc, "segments")
            z = assist.plan if assist.plan is not None else np.zeros(2 * pr.k)
            rows.append((mp.objective(pr, z, 1e-4, 1e-6), good, *mp.violations(pr, z)))
        objs[solver], ok[solver], col[solver], hard[solver] = map(np.array, zip(*rows, strict=True))
    ref_p50 = out["recorded"]["slsqp"]["p50_ms"]
    for solver, stats in out["recorded"].items():
        gap = (objs[solver] - objs["slsqp"]) / np.maximum(1.0, np.abs(objs["slsqp"]))
        assert stats["n"] == len(rec.observations)
        assert 0.0 < stats["p50_ms"] <= stats["p99_ms"] <= stats["max_ms"]
        assert stats["speedup_vs_reference"] == pytest.approx(ref_p50 / stats["p50_ms"])
        assert stats["success_rate"] == pytest.approx(ok[solver].mean())
        assert stats["max_collision_violation_m"] == pytest.approx(col[solver].max())
        assert stats["max_hard_violation"] == pytest.approx(hard[solver].max())
        assert stats["cost_gap"] == pytest.approx(np.median(gap), abs=1e-12)
        assert stats["cost_gap_p95"] == pytest.approx(np.percentile(gap, 95), abs=1e-12)
        assert stats["worse_1pct_rate"] == pytest.approx((gap > 0.01).mean())
        assert stats["better_1pct_rate"] == pytest.approx((gap < -0.01).mean())
    gap = (objs["sqp"] - objs["slsqp"]) / np.maximum(1.0, np.abs(objs["slsqp"]))
    assert np.all(gap != 0.0)  # the plans differ on every problem: a self-gap would show
    assert out["recorded"]["sqp"]["worse_1pct_rate"] == 0.0


def _wall_ahead_observation() -> Observation:
    t = np.linspace(-0.2, 0.0, 21)
    return Observation(
        t_s=0.0,
        x_s=np.zeros(3),
        xd_s=np.array([0.3, 0.0, 0.0]),
        force_t_s=t,
        force=np.tile([4.0, 0.0, 0.0], (t.size, 1)),
        segments=np.array([[1.0, -1.0, 1.0, 1.0]]),
    )


@pytest.mark.parametrize("fallback", ["brake", "plan"])
def test_failed_solve_fallback_policy(fallback: str) -> None:
    from dataclasses import replace

    from mpcteleop.config import preset

    base = preset("default")
    params = replace(base, mpc=replace(base.mpc, fallback=fallback))  # type: ignore[arg-type]
    mpc = MpcAssistance(params, "segments")
    obs = _wall_ahead_observation()
    problem = mp.build_problem(mpc.observe(obs), mpc.model, mpc.mpc, "segments")
    starts = mpc.starts(problem, obs.t_s)
    result = mpc.solve(problem, starts)
    assert result.status == Status.OK
    # A solve that missed only a force bound: its plan keeps every obstacle constraint.
    missed_force = replace(result, status=Status.FAILED, hard_violation=0.05)
    chosen = mpc._fallback_plan(problem, starts, missed_force)
    brake = starts[1]
    if fallback == "brake":
        np.testing.assert_array_equal(chosen, brake)
    else:
        np.testing.assert_array_equal(chosen, result.z)
    # A plan that breaks an obstacle constraint is never applied: with no previous plan,
    # the brake.
    colliding = replace(result, status=Status.FAILED, collision_violation_m=0.1)
    np.testing.assert_array_equal(mpc._fallback_plan(problem, starts, colliding), brake)


def test_warm_start_follows_the_solve_rate() -> None:
    # E19: after about T_s the previous plan is shifted by one step; solved again within
    # half a step (a faster solve rate) it is continued as it is.
    from mpcteleop.config import preset

    mpc = MpcAssistance(preset("default"), "segments")
    obs = _wall_ahead_observation()
    mpc.step(obs)
    plan = mpc.plan
    assert plan is not None
    problem = mp.build_problem(mpc.observe(obs), mpc.model, mpc.mpc, "segments")
    soon = mpc.starts(problem, obs.t_s + 0.02)
    later = mpc.starts(problem, obs.t_s + mpc.mpc.step_s)
    assert soon.shape[0] == 3 and later.shape[0] == 4
    np.testing.assert_array_equal(soon[2], plan)
    np.testing.assert_array_equal(later[2], mp.shift_plan(plan))
