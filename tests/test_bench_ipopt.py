"""The IPOPT reference: its CasADi graph is the problem (4.23)/(5.18), and it solves it.

The graph is checked against the project's model and problem (prediction (4.14) with E7's
frozen heading, cost (4.21) with E14, hard rows (4.11)-(4.13), collision rows with the
exact distance of E17 or the blend (5.19)), then its plans against the constraints and the
other solvers' objectives, then the benchmark and the CLI that report it.
"""

from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from mpcteleop.avoidance.base import Observation, Status
from mpcteleop.avoidance.mpc import problem as mp
from mpcteleop.avoidance.mpc.ipopt_reference import IpoptReference
from mpcteleop.avoidance.mpc.model import ClosedLoopModel, build_model, rollout
from mpcteleop.avoidance.mpc.reference import solve_slsqp
from mpcteleop.avoidance.mpc.sqp import solve_sqp
from mpcteleop.bench.solver import make_episodes, run_solver_bench
from mpcteleop.params import MpcParams, SystemParams, TeleopParams

pytest.importorskip("casadi", reason="the ipopt reference needs casadi (the dev extra has it)")

PARAMS = SystemParams()
MODEL = build_model(PARAMS.teleop, PARAMS.mpc.step_s)
TOL_M, TOL_HARD = 1e-4, 1e-6  # the status tolerances of every solver


@pytest.fixture(scope="module")
def episodes() -> dict[str, list[list[Observation]]]:
    """Synthetic closed-loop problems near walls (the benchmark's generator), small."""
    return {
        "segments": make_episodes("segments", 10, 3, 4, seed=0),
        "points": make_episodes("points", 10, 2, 4, seed=1),
    }


@pytest.fixture(scope="module")
def ipopt() -> IpoptReference:
    """One reference for the module, so graphs are built once per shape."""
    return IpoptReference()


def _problems(
    episodes: dict[str, list[list[Observation]]],
    model: ClosedLoopModel = MODEL,
    mpc: MpcParams = PARAMS.mpc,
) -> list[mp.MpcProblem]:
    """Every observation of the episodes as a problem, in order (segments, then points)."""
    return [
        mp.build_problem(obs, model, mpc, kind)  # type: ignore[arg-type]
        for kind, eps in episodes.items()
        for ep in eps
        for obs in ep
    ]


@pytest.mark.parametrize("isotropic", [True, False])
def test_graph_prediction_is_the_rollout(
    isotropic: bool, episodes: dict[str, list[list[Observation]]], rng: np.random.Generator
) -> None:
    """(4.14) with theta frozen at each step's start (E7): the CasADi prediction of random
    plans (felt forces up to several N, so the heading turns by radians) equals
    :func:`model.rollout`, by the rotation of one exponential (isotropic) or by the scaled
    Taylor exponential against scipy's (a_x != a_y, Omega_x != Omega_y)."""
    teleop = PARAMS.teleop
    if not isotropic:
        teleop = TeleopParams(admittance=(0.1, 0.12, 10.0), omega=(0.2, 0.25, 0.2))
    model = build_model(teleop, PARAMS.mpc.step_s)
    assert model.isotropic == isotropic
    ref = IpoptReference()
    for problem in _problems(episodes, model)[::5]:
        for scale in (0.3, 3.0):
            z = rng.normal(0.0, scale, 2 * problem.k)
            want = rollout(model, problem.x0, problem.f_hat, z, with_jacobian=False).states
            got = ref.predict(problem, z)
            assert np.ptp(want[:, 2]) > 0.01 * scale  # the heading moves: E7 matters
            np.testing.assert_allclose(got, want, rtol=0.0, atol=1e-9)


@pytest.mark.parametrize("lowered", [False, True])
@pytest.mark.parametrize("distance", ["exact", "thesis"])
def test_graph_objective_and_rows_are_the_problem(
    distance: str,
    lowered: bool,
    episodes: dict[str, list[list[Observation]]],
    rng: np.random.Generator,
) -> None:
    """What IPOPT is given, at random plans and slacks: the objective is H(z) (4.21, E14) +
    rho_col sum s, the hard rows are :func:`problem.evaluate`'s (4.11)-(4.13) in order, and
    per step the collision rows are ``d - r_ij + s`` for every culled obstacle (exact clamped
    distance, E17, or the blend (5.19)), r_ij = r or lowered per step and obstacle (the
    floor of E33); the padding rows read ``1 + s``."""
    mpc = replace(PARAMS.mpc, distance=distance)  # type: ignore[arg-type]
    ref = IpoptReference()
    from mpcteleop.avoidance.mpc._ipopt_graph import pack

    for problem in _problems(episodes, MODEL, mpc)[::3]:
        if lowered:
            drop = rng.uniform(0.0, 0.1, problem.radius.shape)
            problem = replace(problem, radius=problem.radius - drop)
        graph = ref.prepare(problem)
        k, n_obst, cap = problem.k, problem.obstacles.shape[0], graph.capacity
        assert cap >= n_obst and cap % ref.granule == 0
        z, s = rng.normal(0.0, 1.0, 2 * k), rng.uniform(0.0, 0.1, k)
        f, g = graph.terms(np.concatenate([z, s]), pack(problem, cap))
        f, g = float(f), np.asarray(g, dtype=float).reshape(-1)
        ev = mp.evaluate(problem, z)
        f0 = float(graph.terms(np.concatenate([z, 0.0 * s]), pack(problem, cap))[0])
        assert f0 == pytest.approx(ev.cost, rel=1e-12, abs=1e-12)
        assert f - f0 == pytest.approx(problem.prm.rho_col * s.sum(), rel=1e-12)
        z_small = rng.normal(0.0, 0.02, 2 * k)  # |f_c| ~ (lambda eps / 2)^(1/3): E14 matters
        f_small = float(graph.terms(np.concatenate([z_small, 0.0 * s]), pack(problem, cap))[0])
        assert f_small == pytest.approx(mp.evaluate(problem, z_small).cost, rel=1e-12, abs=1e-12)
        np.testing.assert_allclose(g[k * cap :], ev.hard, rtol=0.0, atol=1e-12)
        col = g[: k * cap].reshape(k, cap)
        for i in range(k):
            mine = np.sort(col[i, :n_obst] - s[i])
            theirs = np.sort(-ev.collision[ev.collision_step == i])
            np.testing.assert_allclose(mine, theirs, rtol=0.0, atol=1e-9)
            np.testing.assert_allclose(col[i, n_obst:], 1.0 + s[i], rtol=0.0, atol=1e-12)


def test_ipopt_plans_meet_the_constraints_and_match_the_others(
    episodes: dict[str, list[list[Observation]]], ipopt: IpoptReference
) -> None:
    """From the candidate starts of the assistance, on near-wall problems: every IPOPT plan is
    OK (speed, turn and force rows within 1e-6, every obstacle within 1e-4 m); where IPOPT
    converged, the SQP started at IPOPT's plan cannot lower the objective by even 1e-6
    (relative): a local optimum of the project's own problem; and over the problems the
    median cost gap to the SQP is under 1e-4 and to SLSQP at most 1e-4 (measured: -9e-6 and
    -0.08; the problem is non-convex, and each solver lands in other local optima on some
    problems, IPOPT better than SLSQP on most)."""
    gap_sqp, gap_slsqp, n_conv = [], [], 0
    problems = _problems(episodes)
    for problem in problems:
        z0 = np.vstack(mp.start_plans(problem))
        res = ipopt.solve(problem, z0)
        assert res.status == Status.OK
        col, hard = mp.violations(problem, res.z)
        assert col <= TOL_M and hard <= TOL_HARD
        assert res.collision_violation_m == col and res.hard_violation == hard

        def J(z: np.ndarray, pr: mp.MpcProblem = problem) -> float:
            return mp.objective(pr, z, TOL_M, TOL_HARD)

        j_ip = J(res.z)
        assert res.objective == pytest.approx(mp.objective(problem, res.z))
        if res.converged:
            n_conv += 1
            polished = J(solve_sqp(problem, res.z).z)
            assert polished >= j_ip - 1e-6 * max(1.0, abs(j_ip))
        j_sqp, j_slsqp = J(solve_sqp(problem, z0).z), J(solve_slsqp(problem, z0).z)
        gap_sqp.append((j_ip - j_sqp) / max(1.0, abs(j_sqp)))
        gap_slsqp.append((j_ip - j_slsqp) / max(1.0, abs(j_slsqp)))
    assert n_conv >= 0.9 * len(problems)
    assert abs(np.median(gap_sqp)) <= 1e-4
    assert np.median(gap_slsqp) <= 1e-4


def test_ipopt_is_silent_without_operator_force(
    ipopt: IpoptReference, capfd: pytest.CaptureFixture[str]
) -> None:
    """No hand force (f_hat = 0, where |f_hat| is not differentiable), a wall ahead: the
    solve is OK and neither IPOPT nor CasADi prints a word."""
    t = np.linspace(-0.2, 0.0, 21)
    obs = Observation(
        t_s=0.0,
        x_s=np.zeros(3),
        xd_s=np.array([0.3, 0.0, 0.0]),
        force_t_s=t,
        force=np.zeros((t.size, 3)),
        segments=np.array([[0.6, -1.0, 0.6, 1.0]]),
    )
    problem = mp.build_problem(obs, MODEL, PARAMS.mpc, "segments")
    capfd.readouterr()
    res = ipopt.solve(problem, np.vstack(mp.start_plans(problem)))
    out, err = capfd.readouterr()
    assert res.status == Status.OK and res.converged
    assert out == "" and err == ""


def test_bench_reports_both_references_and_the_load() -> None:
    """With sqp, ipopt, slsqp: every solver has the speed-up (ratio of p50 times) and cost gap
    against each reference, the historical keys are those against the last named (slsqp), a
    reference against itself is 1 and 0, and the load, CPU count and CPU probe are recorded."""
    out = run_solver_bench(("seg10",), ("sqp", "ipopt", "slsqp"), n_episodes=1, n_steps=3)
    rows = out["seg10"]
    assert list(rows) == ["sqp", "ipopt", "slsqp"]
    for solver, r in rows.items():
        for ref in ("slsqp", "ipopt"):
            assert r[f"speedup_vs_{ref}"] == pytest.approx(rows[ref]["p50_ms"] / r["p50_ms"])
            assert np.isfinite(r[f"cost_gap_vs_{ref}"])
        assert r["speedup_vs_reference"] == r["speedup_vs_slsqp"]
        assert r["cost_gap"] == r["cost_gap_vs_slsqp"]
        assert r["cpu_count"] == os.cpu_count()
        for when in ("before", "after"):
            assert all(r[f"load_{m}_{when}"] >= 0.0 for m in ("1m", "5m", "15m"))
            assert 0.0 < r[f"cpu_probe_ms_{when}"] < 1e4
        if solver != "sqp":
            assert r[f"speedup_vs_{solver}"] == 1.0 and r[f"cost_gap_vs_{solver}"] == 0.0
    assert rows["ipopt"]["success_rate"] == 1.0
    assert rows["ipopt"]["max_hard_violation"] <= TOL_HARD


def _cli(*args: str, prelude: str = "") -> subprocess.CompletedProcess[str]:
    code = f"import sys\n{prelude}\nfrom mpcteleop.cli import main\nsys.exit(main(sys.argv[1:]))"
    return subprocess.run(
        [sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=600
    )


def test_cli_runs_ipopt_and_prints_the_load() -> None:
    out = _cli("bench", "solver", "--sets", "seg10", "--episodes", "1", "--steps", "2",
               "--solvers", "sqp,ipopt,slsqp")  # fmt: skip
    assert out.returncode == 0, out.stderr
    head, *rows = out.stdout.splitlines()
    assert "x slsqp" in head and "gap ipopt" in head and "load" in head and "probe ms" in head
    assert [r.split()[1] for r in rows[:3]] == ["sqp", "ipopt", "slsqp"]
    assert f"on {os.cpu_count()} CPUs" in rows[-1]


def test_cli_without_casadi_says_what_to_install() -> None:
    out = _cli("bench", "solver", "--sets", "seg10", "--solvers", "sqp,ipopt",
               prelude="sys.modules['casadi'] = None  # as if not installed")  # fmt: skip
    assert out.returncode == 2
    assert "--solvers: ipopt needs casadi (pip install -e '.[bench]')" in out.stderr
    assert "Traceback" not in out.stderr and out.stdout == ""


def test_bench_classifies_every_solver_at_the_parameters_tolerances() -> None:
    """The solver settings come from the parameters (as ``--params`` gives them): with
    tolerances no finite plan breaks, every solver's plans are all OK, where at the strict
    thesis tolerances some of SLSQP's are not."""
    strict = SystemParams()
    loose = replace(strict, solver=replace(strict.solver, feas_tol_m=10.0, hard_tol=10.0))
    runs = {
        name: run_solver_bench(("seg10",), ("sqp", "slsqp"), n_episodes=2, n_steps=4, params=p)
        for name, p in (("strict", strict), ("loose", loose))
    }
    assert runs["strict"]["seg10"]["slsqp"]["success_rate"] < 1.0
    assert runs["loose"]["seg10"]["slsqp"]["success_rate"] == 1.0
    assert runs["loose"]["seg10"]["sqp"]["success_rate"] == 1.0


def test_sqp_all_is_the_multi_start_sqp() -> None:
    """``sqp-all`` runs the SQP from every candidate start: on first solves (the same starts
    for both: free space and brake) it is nowhere 1 % costlier than the SQP, which descends
    from the start of lowest merit, and on some problem over 1 % cheaper."""
    r = run_solver_bench(("seg10",), ("sqp-all", "sqp"), n_episodes=12, n_steps=1)["seg10"]
    assert r["sqp-all"]["worse_1pct_rate"] == 0.0
    assert r["sqp-all"]["better_1pct_rate"] > 0.0
