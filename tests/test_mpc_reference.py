"""The compiled MPC problem against a plain-Python reference written from the thesis.

:mod:`mpc_reference` implements (3.16)-(3.26), (4.3)-(4.4), (4.7), (4.11)-(4.21), (5.14)-(5.19)
as THESIS_NOTES reads them (E2-E10, E14-E17) in pure Python. Here the project's model
(``continuous_matrices``, ``discretise``, ``step_matrices``, ``rollout``), forecast
(``forecast_and_bound``), problem (``build_problem``, ``evaluate``, ``objective``,
``violations``, ``commands``, ``first_command``), felt force (``felt_force_of_command``)
and the production solver's report (``solve_sqp``) are compared with it on seeded random
problems, for the isotropic model (Table 6.1, the rotation shortcut) and a general one
(a, Omega anisotropic, w_c != w_x, k_h != 1: scipy's exponential per step), and on a few
cases whose answer is worked out by hand.

Tolerances: the reference's exponential (Taylor series with scaling and squaring) and
scipy's (Pade) agree to about 1e-15 of the matrix norm; every other quantity is a short
chain of arithmetic on them, so values are compared at a relative 1e-9 with an absolute
floor of 1e-12 (in the unit of the quantity) for values near zero. The forecast is a
least-squares fit, compared at 1e-10 N.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import mpc_reference as ref
import numpy as np
import pytest

from mpcteleop.avoidance.base import Observation
from mpcteleop.avoidance.mpc import problem as mp
from mpcteleop.avoidance.mpc.forecast import forecast_and_bound
from mpcteleop.avoidance.mpc.model import (
    ClosedLoopModel,
    build_model,
    continuous_matrices,
    discretise,
    rollout,
    step_matrices,
)
from mpcteleop.avoidance.mpc.sqp import solve_sqp
from mpcteleop.params import MpcParams, TeleopParams
from mpcteleop.teleop import felt_force_of_command, projections, robot_jacobian

STEP_S = 0.2
TELEOPS = {
    "isotropic": TeleopParams(),
    "general": TeleopParams(admittance=(0.1, 0.2, 10.0), omega=(0.2, 0.3, 0.45), w_c=2.0,
                            k_h=1.25),
}  # fmt: skip
MODELS = {name: build_model(p, STEP_S) for name, p in TELEOPS.items()}
KINDS = [("points", "exact"), ("segments", "exact"), ("segments", "thesis")]
RTOL, ATOL = 1e-9, 1e-12


def close(
    code: object, expected: object, what: str, rtol: float = RTOL, atol: float = ATOL
) -> None:
    """Elementwise ``|code - expected| <= atol + rtol |expected|``, with a readable message."""
    np.testing.assert_allclose(
        np.asarray(code, dtype=float), np.asarray(expected, dtype=float), rtol=rtol, atol=atol,
        err_msg=what,
    )  # fmt: skip


def ref_mpc(mpc: MpcParams) -> ref.Mpc:
    return ref.mpc_from(mpc, mp.COLLISION_PENALTY_PER_M, mp.HARD_PENALTY)


# ------------------------------------------------------------------ random problems -----


@dataclass(frozen=True)
class Case:
    """One random problem: the observation, the parameters, a plan and the built problem."""

    name: str
    obs: Observation
    mpc: MpcParams
    model: ClosedLoopModel
    kind: Literal["points", "segments"]
    z: np.ndarray
    problem: mp.MpcProblem


def _history(rng: np.random.Generator, t_s: float) -> tuple[np.ndarray, np.ndarray]:
    """A hand-force history up to t_s: an offset, a ramp and noise; sometimes a bad sample."""
    times = t_s + np.sort(rng.uniform(-0.4, 0.0, 41))
    times[-1] = t_s
    base = rng.normal(0.0, [3.0, 3.0, 0.8])
    slope = rng.normal(0.0, [6.0, 6.0, 2.0])
    force = base + np.outer(times - t_s, slope) + rng.normal(0.0, 0.1, (41, 3))
    if rng.uniform() < 0.5:
        force[rng.integers(0, 40)] = [np.nan, 1.0, 0.0]
    return times, force


def _mpc(rng: np.random.Generator, distance: str, mode: str) -> MpcParams:
    """Random but valid MPC parameters around Table 6.1 (so no default is taken on trust)."""
    return MpcParams(
        step_s=STEP_S, radius_m=float(rng.uniform(0.1, 0.35)),
        step_weights=tuple(float(w) for w in rng.uniform(0.5, 2.0, 5)),
        angle_weight=float(rng.uniform(0.1, 1.0)),
        force_weight=(float(rng.uniform(0.5, 2.0)), float(rng.uniform(0.5, 2.0)),
                      float(rng.uniform(0.05, 0.5))),
        eps=float(10.0 ** rng.uniform(-5.0, -3.0)),
        force_threshold=(float(rng.uniform(3.0, 6.0)), float(rng.uniform(3.0, 6.0)),
                         float(rng.uniform(1.0, 3.0))),
        speed_threshold_m_s=float(rng.uniform(0.5, 1.5)),
        turn_rate_threshold_rad_s=float(rng.uniform(2.0, 6.0)),
        forecast=mode, forecast_window_s=float(rng.uniform(0.1, 0.3)), distance=distance,
    )  # fmt: skip


def _obstacles_near(rng: np.random.Generator, path: np.ndarray, kind: str) -> np.ndarray:
    """Obstacles a few radii from the predicted positions (some inside r), plus far ones."""
    out = []
    for p in path:
        for _ in range(3):
            phi, rho = rng.uniform(-math.pi, math.pi), rng.uniform(0.03, 0.45)
            c = p + rho * np.array([math.cos(phi), math.sin(phi)])
            if kind == "points":
                out.append(c)
                continue
            psi = rng.choice([rng.uniform(-math.pi, math.pi), 0.0, math.pi / 2])  # E10 cases
            e = np.array([math.cos(psi), math.sin(psi)])
            l1, l2 = rng.uniform(-0.3, 0.8), rng.uniform(-0.3, 0.8)
            out.append(np.concatenate([c + l1 * e, c - l2 * e]))
    if kind == "segments":
        p = path[rng.integers(0, len(path))]
        out.append(np.concatenate([p + 0.1, p + 0.1]))  # zero-length (E10's guard)
    far = rng.uniform(15.0, 20.0, (4, 2 if kind == "points" else 4))
    return np.vstack([np.array(out), far])


def make_case(
    seed: int, model_name: str, kind: Literal["points", "segments"], distance: str,
    mode: str = "linear",
) -> Case:  # fmt: skip
    rng = np.random.default_rng(seed)
    teleop, model = ref.teleop_from(TELEOPS[model_name]), MODELS[model_name]
    t_s = float(rng.uniform(0.0, 2.0))  # late times: see the forecast precision test
    th = float(rng.uniform(-math.pi, math.pi))
    x_s = np.array([rng.uniform(-3, 3), rng.uniform(-3, 3), th])
    v = rng.uniform(0.0, 0.9)
    xd_s = np.array([v * math.cos(th) - 0.05 * math.sin(th), v * math.sin(th), 0.0])
    xd_s[2] = rng.uniform(-1.5, 1.5)
    times, force = _history(rng, t_s)
    mpc = _mpc(rng, distance, mode)
    z = rng.normal(0.0, [1.5, 0.4] * 5)
    if rng.uniform() < 0.25:  # felt forces near eps: where the smooth norm of E14 matters
        z *= 10.0 ** rng.uniform(-5.0, -3.0)
    f_hat, _, _ = ref.forecast(
        t_s, ref.floats(times), ref.rows(force, 3), k=5, step_s=STEP_S,
        window_s=mpc.forecast_window_s, mode=mode, threshold=ref.floats(mpc.force_threshold),
    )  # fmt: skip
    path = ref.predict(teleop, STEP_S, ref.floats(np.r_[x_s, xd_s]), f_hat, ref.floats(z))
    obst = _obstacles_near(rng, np.array(path.states)[1:, :2], kind)
    obs = Observation(
        t_s=t_s, x_s=x_s, xd_s=xd_s, force_t_s=times, force=force,
        points=obst if kind == "points" else np.zeros((0, 2)),
        segments=obst if kind == "segments" else np.zeros((0, 4)),
    )  # fmt: skip
    problem = mp.build_problem(obs, model, mpc, kind)
    name = f"seed {seed}, {model_name}, {kind}/{distance}/{mode}"
    return Case(name=name, obs=obs, mpc=mpc, model=model, kind=kind, z=z, problem=problem)


def reference_of(case: Case, z: np.ndarray | None = None) -> ref.Evaluation:
    """The reference at plan z (default: the case's), from the observation, not the problem:
    its own forecast, and the obstacles the problem kept (the culling is checked apart)."""
    o, mpc = case.obs, case.mpc
    f_hat, f_con, _ = ref.forecast(
        o.t_s, ref.floats(o.force_t_s), ref.rows(o.force, 3), k=mpc.horizon_steps,
        step_s=mpc.step_s, window_s=mpc.forecast_window_s, mode=mpc.forecast,
        threshold=ref.floats(mpc.force_threshold),
    )  # fmt: skip
    width = 2 if case.kind == "points" else 4
    return ref.evaluate(
        ref.teleop_from(case.model.teleop), ref_mpc(mpc), ref.floats(np.r_[o.x_s, o.xd_s]),
        f_hat, f_con, ref.rows(case.problem.obstacles, width), case.kind,
        ref.floats(case.z if z is None else z),
    )  # fmt: skip


CASES = [
    (seed, model, kind, distance)
    for model in MODELS
    for kind, distance in KINDS
    for seed in range(4)
]


@pytest.fixture(scope="module", params=CASES, ids=lambda c: f"{c[1]}-{c[2]}-{c[3]}-{c[0]}")
def case(request: pytest.FixtureRequest) -> Case:
    seed, model, kind, distance = request.param
    return make_case(100 * seed + 7, model, kind, distance, "hold" if seed == 3 else "linear")


# ------------------------------------------------------------------ comparisons ---------


def test_model_matrices_match_the_reference() -> None:
    """(4.4) with E2, E4, and its hold (4.14), E7, at several headings, both models."""
    for name, p in TELEOPS.items():
        t = ref.teleop_from(p)
        for th in (0.0, 0.7, -2.5, 3.1):
            A, B = continuous_matrices(p, th)
            rA, rB = ref.continuous_matrices(t, th)
            close(A, rA, f"A, {name}, theta {th}", atol=1e-12 * np.abs(rA).max())
            close(B, rB, f"B, {name}, theta {th}", atol=1e-12 * np.abs(rB).max())
            Ad, Bd = discretise(A, B, STEP_S)
            rAd, rBd = ref.zoh(rA, rB, STEP_S)
            close(Ad, rAd, f"Ad, {name}, theta {th}", atol=1e-12 * np.abs(rAd).max())
            close(Bd, rBd, f"Bd, {name}, theta {th}", atol=1e-12 * np.abs(rBd).max())
        thetas = np.array([0.3, -1.2, 2.9, -3.0, 0.0])
        Ads, Bds, _, _ = step_matrices(MODELS[name], thetas)  # the rotation shortcut if iso
        for i, th in enumerate(thetas):
            rAd, rBd = ref.zoh(*ref.continuous_matrices(t, float(th)), STEP_S)
            close(Ads[i], rAd, f"step Ad, {name}, theta {th}", atol=1e-12 * np.abs(rAd).max())
            close(Bds[i], rBd, f"step Bd, {name}, theta {th}", atol=1e-12 * np.abs(rBd).max())


def test_felt_force_matches_the_reference() -> None:
    """(3.24) with the pseudo-inverse of E3, as the loop renders it, both models."""
    rng = np.random.default_rng(3)
    for name, p in TELEOPS.items():
        t = ref.teleop_from(p)
        for th in rng.uniform(-math.pi, math.pi, 5):
            cd = rng.normal(size=3)
            expected = ref.matvec(ref.felt_matrix(t, float(th)), ref.floats(cd))
            close(felt_force_of_command(p, float(th), cd), expected, f"f_c, {name}")
            J = robot_jacobian(float(th))
            pr = projections(J, J, p.w_x, p.w_c)
            rxx, rxc = ref.projection_blocks(t, float(th))
            close(pr.uxx, rxx, f"P_uxx, {name}")
            close(pr.uxc, rxc, f"P_uxc, {name}")


def test_forecast_matches_the_reference(case: Case) -> None:
    """(4.7), E15: the fitted line at t + i T_s, bounded; f_con clipped to the threshold."""
    o, mpc = case.obs, case.mpc
    for mode in ("linear", "hold"):
        F = np.asarray(mpc.force_threshold)
        f_hat, bound = forecast_and_bound(
            o.t_s, o.force_t_s, o.force, horizon_steps=5, step_s=mpc.step_s,
            window_s=mpc.forecast_window_s, mode=mode, threshold=F,
        )  # fmt: skip
        r_hat, r_con, r_bound = ref.forecast(
            o.t_s, ref.floats(o.force_t_s), ref.rows(o.force, 3), k=5, step_s=mpc.step_s,
            window_s=mpc.forecast_window_s, mode=mode, threshold=ref.floats(F),
        )  # fmt: skip
        close(f_hat, r_hat, f"f_hat ({mode}), {case.name}", rtol=1e-10, atol=1e-10)
        close(bound, r_bound, f"bound ({mode}), {case.name}", rtol=0.0, atol=0.0)
        close(np.clip(f_hat, -F, F), r_con, f"f_con ({mode}), {case.name}", 1e-10, 1e-10)
        if mode == mpc.forecast:  # what the problem holds
            close(case.problem.f_hat, r_hat, f"problem f_hat, {case.name}", 1e-10, 1e-10)
            close(case.problem.f_con, r_con, f"problem f_con, {case.name}", 1e-10, 1e-10)


def test_culling_keeps_what_the_reference_finds_in_reach(case: Case) -> None:
    """The obstacles kept are those within the reach radius of the start (exact distance)."""
    pr, o = case.problem, case.obs
    raw = o.points if case.kind == "points" else o.segments
    p0 = ref.floats(o.x_s)[:2]
    dist = [ref.distance(p0, ob, case.kind, "exact") for ob in ref.rows(raw, raw.shape[1])]
    kept = sorted((d, tuple(ob)) for d, ob in zip(dist, ref.rows(raw, raw.shape[1]), strict=True)
                  if d <= pr.reach_m)  # fmt: skip
    assert len(kept) == pr.obstacles.shape[0], case.name
    close(pr.obstacles, [ob for _, ob in kept], f"kept obstacles, {case.name}", 0.0, 0.0)
    close(pr.obstacle_d0, [d for d, _ in kept], f"d0, {case.name}")
    assert pr.obstacles.shape[0] >= 5, "the random obstacles should lie near the path"


def test_prediction_matches_the_reference(case: Case) -> None:
    """(4.7)/(4.9) with (4.4), (4.14), E7, E18: states, headings and commands of plan z."""
    r = reference_of(case)
    ev = mp.evaluate(case.problem, case.z)
    close(ev.states, r.pred.states, f"evaluate states, {case.name}")
    ro = rollout(case.model, case.problem.x0, case.problem.f_hat, case.z)
    close(ro.states, r.pred.states, f"rollout states, {case.name}")
    close(ro.thetas, r.pred.thetas, f"rollout headings, {case.name}")
    cd, poses = mp.commands(case.problem, case.z)
    close(cd, r.pred.commands, f"c_d, {case.name}")
    close(poses, [x[:3] for x in r.pred.states[1:]], f"poses, {case.name}")
    close(mp.first_command(case.problem, case.z), r.pred.commands[0], f"(4.25), {case.name}")


def test_cost_and_constraints_match_the_reference(case: Case) -> None:
    """(4.21) with E14; (4.11)-(4.13) normalised; (4.18)/(5.18) per step; the objective."""
    r = reference_of(case)
    ev = mp.evaluate(case.problem, case.z)
    close(ev.cost, r.cost, f"H (4.21), {case.name}")
    close(ev.hard, r.hard, f"hard rows (4.11)-(4.13), {case.name}")
    k, n_obst = 5, case.problem.obstacles.shape[0]
    assert ev.collision.shape == (k * n_obst,)
    for i in range(k):  # the rows of a step come nearest first
        mine = np.sort(ev.collision[ev.collision_step == i])
        close(mine, np.sort(r.collision[i]), f"r - d of step {i + 1}, {case.name}")
    close(ev.clearance_viol, r.clearance, f"max_j (r - d), {case.name}")
    close(mp.objective(case.problem, case.z), r.objective, f"objective (E16), {case.name}")
    col, hard = mp.violations(case.problem, case.z)
    close(col, max(0.0, *r.clearance), f"collision violation, {case.name}")
    close(hard, max(0.0, *r.hard), f"hard violation, {case.name}")


SOLVES = [("isotropic", kind, distance) for kind, distance in KINDS]
SOLVES.append(("general", "points", "exact"))  # scipy in object mode per evaluation: slow


@pytest.mark.parametrize(("model_name", "kind", "distance"), SOLVES)
def test_solver_reports_the_reference_values_of_its_plan(
    model_name: str, kind: Literal["points", "segments"], distance: str
) -> None:
    """The compiled SQP's own evaluation (objective, H, prediction, violations) of its plan."""
    case = make_case(11, model_name, kind, distance)
    res = solve_sqp(case.problem, np.vstack(mp.start_plans(case.problem)))
    r = reference_of(case, res.z)
    close(res.states, r.pred.states, f"SQP states, {case.name}")
    close(res.cost, r.cost, f"SQP cost, {case.name}")
    close(res.objective, r.objective, f"SQP objective, {case.name}")
    close(res.collision_violation_m, max(0.0, *r.clearance), f"SQP collision, {case.name}")
    close(res.hard_violation, max(0.0, *r.hard), f"SQP hard, {case.name}")


# ------------------------------------------------------------------ known answers -------


def _at(
    x_s: tuple[float, float, float], xd_s: tuple[float, float, float], f_m: tuple[float, ...],
    mpc: MpcParams, model: ClosedLoopModel, kind: Literal["points", "segments"] = "points",
    obstacles: np.ndarray | None = None,
) -> mp.MpcProblem:  # fmt: skip
    """A problem whose forecast is the one force sample f_m (held, (4.7) with one sample)."""
    width = 2 if kind == "points" else 4
    o = np.zeros((0, width)) if obstacles is None else obstacles
    obs = Observation(
        t_s=0.0, x_s=np.array(x_s), xd_s=np.array(xd_s), force_t_s=np.array([0.0]),
        force=np.array([f_m], dtype=float),
        points=o if kind == "points" else np.zeros((0, 2)),
        segments=o if kind == "segments" else np.zeros((0, 4)),
    )  # fmt: skip
    return mp.build_problem(obs, model, mpc, kind)


@pytest.mark.parametrize("model_name", list(MODELS))
def test_zero_command_in_free_space_gives_the_open_loop_closed_form(model_name: str) -> None:
    """z = 0 (c_d = 0), a held force, no turning: (4.4) along the heading in closed form.

    With theta_dot = 0 and no torque the heading stays put (its rows of (4.4) do not depend
    on theta), so the hold of E7 is exact. P_uxx = alpha P(theta) (E2, alpha = w_x/(w_x+w_c))
    makes the heading e_h an eigenvector of the velocity block of (4.4) with rate
    ``lam = C (alpha (1 - omega_h) - 1)``, omega_h = e_h . Omega e_h, and the input
    ``g = C k_h alpha e_h . (a f_m)``: ``v(t) = v_ss + (v0 - v_ss) e^(lam t)``,
    ``v_ss = -g / lam``. Across the heading (isotropic model only) ``l_dot = -C l_dot``.
    Table 6.1: lam = -0.6 C, v_ss = f / 12 [m/s per N]. No felt force: H = 0.
    """
    p = TELEOPS[model_name]
    th, v0, F, L = 0.7, 0.3, 3.0, 1.0
    lat0 = 0.2 if model_name == "isotropic" else 0.0
    c, s = math.cos(th), math.sin(th)
    eh, el = np.array([c, s]), np.array([-s, c])
    f = F * eh + L * el
    x0 = (1.0, 2.0, th)
    xd0 = (*(v0 * eh + lat0 * el), 0.0)
    pr = _at(x0, xd0, (*f, 0.0), MpcParams(), MODELS[model_name])
    alpha = p.w_x / (p.w_x + p.w_c)
    a, om, C = np.asarray(p.admittance), np.asarray(p.omega), p.cutoff_rad_s
    lam = C * (alpha * (1.0 - (om[0] * c * c + om[1] * s * s)) - 1.0)
    g = C * p.k_h * alpha * float(eh @ (a[:2] * f))
    v_ss = -g / lam
    if model_name == "isotropic":
        assert lam == pytest.approx(-0.6 * C, rel=1e-14)
        assert v_ss == pytest.approx(F / 12.0, rel=1e-14)
    expected = []
    for i in range(6):
        t = i * STEP_S
        along = v_ss * t + (v0 - v_ss) * math.expm1(lam * t) / lam
        across = lat0 * -math.expm1(-C * t) / C
        pos = np.array(x0[:2]) + along * eh + across * el
        vel = (v_ss + (v0 - v_ss) * math.exp(lam * t)) * eh + lat0 * math.exp(-C * t) * el
        expected.append([*pos, th, *vel, 0.0])
    z = np.zeros(10)
    ev = mp.evaluate(pr, z)
    close(ev.states, expected, f"open loop, {model_name}")
    close(rollout(pr.model, pr.x0, pr.f_hat, z).states, expected, f"rollout, {model_name}")
    t = ref.teleop_from(p)
    close(ref.predict(t, STEP_S, list(pr.x0), pr.f_hat.tolist(), z.tolist()).states, expected,
          f"reference open loop, {model_name}")  # fmt: skip
    assert ev.cost == 0.0
    close(mp.commands(pr, z)[0], np.zeros((5, 3)), "c_d = 0", atol=0.0)


def test_brake_plan_cancels_the_operator_force() -> None:
    """Table 6.1: f_c = J_s(theta) z (E3, E18), so z = (-f_h, 0) per step, f_h the forecast
    along the heading, cancels the operator's share (P_uxx a f_m + P_uxc c_d = 0): the robot
    coasts down, ``v = v0 e^(-0.6 C t)``, and each step costs
    ``f_h^2 + lambda f_h^2 / ((sqrt(f_h^2 + eps^2) + eps) (|f_m| + eps))`` (4.21), E14."""
    th, v0, F, L = -2.2, 0.4, 2.5, -1.5
    c, s = math.cos(th), math.sin(th)
    eh, el = np.array([c, s]), np.array([-s, c])
    f = F * eh + L * el
    mpc = MpcParams()
    pr = _at((0.5, -1.0, th), (*(v0 * eh), 0.0), (*f, 0.0), mpc, MODELS["isotropic"])
    z = np.tile([-F, 0.0], 5)
    close(mp.brake_plan(pr), z, "brake plan (-f_h, 0)")
    ev = mp.evaluate(pr, z)
    lam = -0.6 * TELEOPS["isotropic"].cutoff_rad_s
    for i in range(6):
        t = i * STEP_S
        pos = np.array([0.5, -1.0]) + v0 * math.expm1(lam * t) / lam * eh
        close(ev.states[i], [*pos, th, *(v0 * math.exp(lam * t) * eh), 0.0], f"coast, t = {t}")
    eps, lam_w = mpc.eps, mpc.angle_weight
    term = F * F + lam_w * F * F / ((math.sqrt(F * F + eps * eps) + eps) * (math.hypot(F, L) + eps))
    close(ev.cost, 5.0 * term, "H of the brake")
    fmax = np.asarray(mpc.force_threshold)
    rows = ev.hard.reshape(5, 9)
    close(rows[:, 6:9], np.tile(-np.r_[L * el, 0.0] / fmax - 1.0, (5, 1)), "-force rows")
    close(rows[:, 3:6], np.tile(np.r_[L * el, 0.0] / fmax - 1.0, (5, 1)), "+force rows")


def test_distances_at_rest_are_those_worked_out_by_hand() -> None:
    """A robot at rest with no force stays at p = (1, 2): (4.18), (5.14)-(5.19), E9, E10, E17.

    Points: (1.3, 2.4) at 0.5. Segments: vertical x = 1.1 (A.5 would divide by zero) at 0.1,
    horizontal y = 2.2 (A.6) at 0.2, one whose end (1.3, 2.4) is nearest at 0.5 (r < 0), a
    zero-length one at 0.3. The blend (5.19) at the middle of a segment (r = 1/2) gives
    ``(d1 + d2) u(-1/2) + dn (u(1/2) - u(-1/2))``, about 1 cm more than dn here (E17).
    """
    model, r = MODELS["isotropic"], 0.15
    rest = ((1.0, 2.0, 0.4), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    pts = np.array([[1.3, 2.4], [0.7, 2.0]])
    ev = mp.evaluate(_at(*rest, MpcParams(), model, "points", pts), np.zeros(10))
    close(np.sort(ev.collision[ev.collision_step == 0]), np.sort(r - np.array([0.5, 0.3])), "pts")
    segs = np.array([
        [1.1, 1.0, 1.1, 3.0],  # vertical, p projects on its middle
        [0.0, 2.2, 2.0, 2.2],  # horizontal, p projects on its middle
        [1.3, 5.0, 1.3, 2.4],  # nearest point is the end P2 = (1.3, 2.4): r < 0
        [1.0, 1.7, 1.0, 1.7],  # zero length
    ])  # fmt: skip
    exact = np.array([0.1, 0.2, 0.5, 0.3])
    ev = mp.evaluate(_at(*rest, MpcParams(), model, "segments", segs), np.zeros(10))
    for i in range(5):
        close(np.sort(ev.collision[ev.collision_step == i]), np.sort(r - exact), "exact")
    u_mid = 0.5 - math.atan(50.0) / math.pi  # u(-1/2) = u(1/2 - 1)
    blend_v = 2.0 * math.sqrt(1.01) * u_mid + 0.1 * (1.0 - 2.0 * u_mid)
    blend_h = 2.0 * math.sqrt(1.04) * u_mid + 0.2 * (1.0 - 2.0 * u_mid)
    assert 0.009 < blend_h - 0.2 < 0.011  # E17: not conservative in the middle of a wall
    r_end = ((1.3 - 1.3) * 0.0 + (2.0 - 2.4) * 2.6) / 2.6**2  # E10, r = -2/13
    blend_e = (
        math.hypot(0.3, 3.0) * (0.5 + math.atan(100 * (r_end - 1)) / math.pi)
        + 0.5 * (0.5 + math.atan(-100 * r_end) / math.pi)
        + 0.3 * (math.atan(100 * r_end) - math.atan(100 * (r_end - 1))) / math.pi
    )
    thesis = np.array([blend_v, blend_h, blend_e, 0.3])
    pr = _at(*rest, MpcParams(distance="thesis"), model, "segments", segs)
    ev = mp.evaluate(pr, np.zeros(10))
    for i in range(5):
        close(np.sort(ev.collision[ev.collision_step == i]), np.sort(r - thesis), "thesis")
    close(ev.hard, np.tile([-1.0] * 9, 5), "at rest every hard row is -1")
    assert ev.cost == 0.0


def test_forecast_of_a_line_is_the_line() -> None:
    """(4.7), E15: samples on a line give the line at t + i T_s; bounded by the largest
    sample or the threshold for the prediction, clipped to the threshold for (4.13)."""
    t = np.linspace(-0.2, 0.0, 21)  # at t = 0: see the precision test below
    f0, slope = np.array([1.0, -2.0, 0.5]), np.array([4.0, -8.0, 1.0])
    force = f0 + np.outer(t, slope)
    F = np.array([5.0, 5.0, 2.0])
    f_hat, bound = forecast_and_bound(0.0, t, force, horizon_steps=5, step_s=0.2,
                                      window_s=0.2, mode="linear", threshold=F)  # fmt: skip
    line = f0 + np.outer(0.2 * np.arange(1, 6), slope)
    close(bound, [5.0, 5.0, 2.0], "bound = threshold (samples are within it)", atol=0.0)
    close(f_hat, np.clip(line, -bound, bound), "the line, clipped", rtol=1e-12, atol=1e-12)
    assert f_hat[0, 0] == pytest.approx(1.8) and f_hat[4, 1] == -5.0
    pr = _at((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (9.0, 0.0, 0.0), MpcParams(), MODELS["isotropic"])
    close(pr.f_hat, np.tile([9.0, 0.0, 0.0], (5, 1)), "held 9 N, bound by itself", atol=0.0)
    close(pr.f_con, np.tile([5.0, 0.0, 0.0], (5, 1)), "f_con clipped to 5 N (E15)", atol=0.0)


def test_reference_projections_are_those_of_the_notes() -> None:
    """Checks of the reference itself: P_u idempotent, P_uxx = P/2 with W_xc = I
    (E2: P_uxx[0, 0] = 0.292 at theta = 0.7), the Penrose conditions of P_uxx^+ (E3),
    f_c = a^-1 P(theta) c_d (E3), and S = (0.1, 10) for Table 6.1 (z in N and N m)."""
    t = ref.teleop_from(TELEOPS["isotropic"])
    P = np.array(ref.projection_full(t, 0.7))
    close(P @ P, P, "P_u idempotent")
    Pxx = np.array(ref.projection_blocks(t, 0.7)[0])
    assert Pxx[0, 0] == pytest.approx(math.cos(0.7) ** 2 / 2) and round(Pxx[0, 0], 3) == 0.292
    for name, p in TELEOPS.items():
        tt = ref.teleop_from(p)
        for th in (0.7, -2.0):
            A = np.array(ref.projection_blocks(tt, th)[0])
            X = np.array(ref.pinv_uxx(tt, th))
            for lhs, rhs, what in (
                (A @ X @ A, A, "AXA"),
                (X @ A @ X, X, "XAX"),
                (A @ X, (A @ X).T, "AX sym"),
                (X @ A, (X @ A).T, "XA sym"),
            ):
                close(lhs, rhs, f"Penrose {what}, {name}", atol=1e-14)  # fmt: skip
    J = np.array(ref.robot_jacobian(0.7))
    close(ref.felt_matrix(t, 0.7), (J @ J.T) / np.array([0.1, 0.1, 10.0])[:, None], "E3")
    assert ref.command_scale(t) == pytest.approx((0.1, 10.0), rel=1e-15)


def test_forecast_keeps_its_precision_late_in_a_run() -> None:
    """(4.7) an hour into a run: the least-squares line as exact rational arithmetic gives it.

    Sums of raw t and t^2 would cancel about 13 digits at t = 3600 s (the window's spread
    of t is 0.2 s) and put the forecast off by about 1e-5 N (1e-3 N at 10 h); the kernel
    sums times relative to the newest sample, as the reference's centred sums do.
    """
    from fractions import Fraction

    rng = np.random.default_rng(5)
    t_s = 3600.0
    times = t_s + np.sort(rng.uniform(-0.4, 0.0, 41))
    times[-1] = t_s
    force = rng.normal(0, 3, 3) + np.outer(times - t_s, rng.normal(0, 6, 3))
    win = [(Fraction(tj), [Fraction(v) for v in fj]) for tj, fj in zip(times, force, strict=True)
           if tj >= t_s - 0.2]  # fmt: skip
    n = len(win)
    tbar = sum((tj for tj, _ in win), Fraction(0)) / n
    spread = sum(((tj - tbar) ** 2 for tj, _ in win), Fraction(0))
    exact = np.empty((5, 3))
    for a in range(3):
        fbar = sum((fj[a] for _, fj in win), Fraction(0)) / n
        slope = sum(((tj - tbar) * (fj[a] - fbar) for tj, fj in win), Fraction(0)) / spread
        for i in range(5):
            exact[i, a] = float(fbar + slope * (Fraction(t_s) + Fraction(0.2) * (i + 1) - tbar))
    mine, _, _ = ref.forecast(t_s, ref.floats(times), ref.rows(force, 3), k=5, step_s=0.2,
                              window_s=0.2, mode="linear", threshold=[1e9] * 3)  # fmt: skip
    close(mine, exact, "reference", rtol=0.0, atol=1e-9)
    f_hat, _ = forecast_and_bound(t_s, times, force, horizon_steps=5, step_s=0.2, window_s=0.2,
                                  mode="linear", threshold=np.full(3, 1e9))  # fmt: skip
    close(f_hat, exact, "project forecast an hour into a run", rtol=0.0, atol=1e-9)
