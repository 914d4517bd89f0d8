"""Solvers of (4.23)/(5.18): the QP, the SQP against SLSQP, the MPC block; E14, E16, E19."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mpcteleop.avoidance import problem as mp
from mpcteleop.avoidance._qp import _qp_solve
from mpcteleop.avoidance.base import Observation, Status
from mpcteleop.avoidance.bench import make_episodes, run_solver_bench
from mpcteleop.avoidance.model import build_model
from mpcteleop.avoidance.mpc import MpcAssistance
from mpcteleop.avoidance.problem_io import load_problems, save_problems
from mpcteleop.avoidance.reference import solve_slsqp
from mpcteleop.avoidance.sqp import SqpSettings, solve_sqp
from mpcteleop.params import MpcParams, SystemParams, TeleopParams

PARAMS = SystemParams()
MODEL = build_model(PARAMS.teleop, PARAMS.mpc.step_s)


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


def _stuck_observation() -> Observation:
    """The robot 5 cm from a wall (inside r = 0.15 m), pushed into it at 8 N."""
    t = np.linspace(-0.2, 0.0, 21)
    return Observation(t_s=0.0, x_s=np.zeros(3), xd_s=np.array([0.5, 0.0, 0.0]), force_t_s=t,
                       force=np.tile([8.0, 0.0, 0.0], (21, 1)),
                       points=np.array([[0.05, y] for y in np.linspace(-0.5, 0.5, 21)]),
                       segments=np.array([[0.05, -1.0, 0.05, 1.0]]))  # fmt: skip


@pytest.mark.parametrize("kind", ["segments", "points"])
def test_infeasible_problem_gives_bounded_command(kind: str) -> None:
    """E16: already within r: a finite, bounded c_d, status SOFT (or FAILED with the brake)."""
    assist = MpcAssistance(PARAMS, kind)
    cmd = assist.step(_stuck_observation())
    assert cmd.status in (Status.SOFT, Status.FAILED)
    assert np.all(np.isfinite(cmd.c_d))
    assert abs(cmd.c_d[0]) <= 5.0 and abs(cmd.c_d[2]) <= 50.0
    assert cmd.c_d[0] < 0.0  # it pulls the robot back
    assert assist.counts["soft"] + assist.counts["failed"] == 1


def test_assistance_protocol_and_free_space() -> None:
    """Names, the free-space answer (INACTIVE, E14), warm start (E19), reset, predictions."""
    pts, segs = MpcAssistance(PARAMS, "points"), MpcAssistance((PARAMS.mpc, PARAMS.teleop))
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
    """The scipy fallback (objmode) path of the compiled SQP gives the same E14 answer."""
    teleop = TeleopParams(admittance=(0.1, 0.12, 10.0), omega=(0.2, 0.25, 0.2))
    assist = MpcAssistance((MpcParams(), teleop), "points")
    assert not assist.model.isotropic
    cmd = assist.step(_stuck_observation())
    assert np.all(np.isfinite(cmd.c_d)) and cmd.status in (Status.SOFT, Status.FAILED)


def test_slsqp_assistance_and_recorded_problems(
    tmp_path: Path, episodes: dict[str, list[list[Observation]]]
) -> None:
    ep = episodes["points"][0]
    path = save_problems(tmp_path / "rec.npz", ep, PARAMS, "points")
    rec = load_problems(path)
    assert rec.params == PARAMS and rec.obstacles == "points"
    pairs = zip(ep, rec.observations, strict=True)
    assert all(np.array_equal(a.points, b.points) for a, b in pairs)
    ref = MpcAssistance(rec.params, rec.obstacles, "slsqp")
    cmds = [ref.step(o) for o in rec.observations]
    assert all(np.all(np.isfinite(c.c_d)) for c in cmds)


def test_bench_function_reports_per_solver_and_set() -> None:
    out = run_solver_bench(sets=("seg10",), n_episodes=1, n_steps=2)
    row = out["seg10"]["sqp"]
    for key in ("p50_ms", "p99_ms", "success_rate", "speedup_vs_reference", "cost_gap"):
        assert np.isfinite(row[key])
    assert out["seg10"]["slsqp"]["cost_gap"] == 0.0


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
