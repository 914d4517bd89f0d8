"""The production solver of (4.23)/(5.18): a compiled SQP with a dense dual active-set QP.

Each iteration linearises the problem of :mod:`.problem` at the plan z and solves

    min  1/2 dz^T H dz + grad^T dz + rho_col sum_i s_i + rho_hard sigma (+ mu/2 |s, sigma|^2)
    s.t. r - d_ij - grad d_ij . dz <= s_i,  s_i >= 0       nearest obstacles of each step
         h + grad h . dz <= sigma,  sigma >= 0             speed/turn/force rows (normalised)

first without the slacks (2k variables: enough whenever the linearisation is feasible),
then, only if that QP is infeasible, with them (3k + 1 variables). s is the problem's soft
collision slack (E16); sigma is an elastic variable that keeps every QP feasible. The QP is
solved by the Goldfarb-Idnani dual method (:mod:`._qp`). H is the exact Hessian of the cost
(4.21) (per-step 3x3 blocks in z_f, z_tau, theta, E14) when it is positive definite; else,
in the null space of the previous QP's active constraints, the same with its eigenvalues
raised to a floor, and on their span the blockwise-clipped Hessian: where the angle term is
indefinite against a direction that an active bound holds, the free directions keep their
curvature. The step is globalised by an Armijo search on the l1 merit of
:func:`.problem.objective` (with a dead zone below the status tolerances) and one
second-order correction (against the Maratos effect). The merit uses *every* reachable
obstacle, so pre-selecting the nearest obstacles per step for the QP never hides a
violation: a plan is reported OK only when it meets all of them.

The solve starts from the best, by the merit, of several candidate plans (E19) and stops
after ``max_iter`` iterations at the latest: in the loop, the next solve continues from the
shifted plan. The whole solve is one compiled call (numba); a non-isotropic model calls
scipy per evaluation through numba's object mode.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..._jit import jit
from ...geometry import FloatArray
from ...params import SolverParams
from ..base import Status
from ._collision import _collision, _collision_rows_at
from ._data import (
    ModelArrays,
    ProblemArrays,
    QpArrays,
    RowArrays,
    SqpConfig,
    SqpEnd,
    Workspace,
    new_workspace_arrays,
    sqp_config,
)
from ._kernels import N_HARD, _cost, _hard, _merit, _predict, fill_general
from ._qp import _clip_block, _dot, _qp_hessian, _qp_two_phase
from .problem import MpcProblem, kernel_arrays

__all__ = ["SolveResult", "SqpSettings", "plan_status", "solve_sqp"]


SqpSettings = SolverParams  # the solver's tuning lives with every other parameter


@dataclass(frozen=True, slots=True)
class SolveResult:
    """Outcome of one solve.

    z : (2k,) the plan; status : Status.OK, SOFT (collision slack used) or FAILED
    objective : the penalised objective of :func:`.problem.objective`; cost : H(z) (4.21)
    collision_violation_m : max over steps and obstacles of ``r - d`` (clipped at 0) [m]
    hard_violation : worst normalised speed/force violation (clipped at 0)
    iterations, qp_iterations : SQP and total QP iterations (of every start, multi-start);
    converged : stopping test met
    n_rows : constraint rows of the last QP
    states : (k + 1, 6) the prediction (4.7) of the plan, states[0] the current state
    """

    z: FloatArray
    status: int
    objective: float
    cost: float
    collision_violation_m: float
    hard_violation: float
    iterations: int
    converged: bool
    qp_iterations: int = 0
    n_rows: int = 0
    states: FloatArray = field(default_factory=lambda: np.zeros((0, 6)))


@jit
def _assemble(
    z: FloatArray, mdl: ModelArrays, pb: ProblemArrays, ws: Workspace, iso: bool,
    cfg: SqpConfig, Y: FloatArray, n_act: int, qp: QpArrays, ra: RowArrays,
    maxviol: FloatArray,
) -> tuple[int, float, float]:  # fmt: skip
    """Evaluate at z into ws and ra, and assemble the QP into qp; returns (collision rows,
    cost, merit). Rows of C: collision, k + 1 slack bounds, hard. Y (n_act, 2k) holds the
    normals of the previous QP's active rows (see :func:`._qp._qp_hessian`).
    """
    H, g, C, b = qp
    hv, hr, cv, cr = ra.hard, ra.hard_jac, ra.col, ra.col_jac
    prm, w, k = pb.prm, pb.w, pb.f_hat.shape[0]
    n, N = 2 * k, 3 * k + 1
    yes = n > 0  # True computed at run time: a literal would compile other callees (_LITERALS)
    _predict(z, mdl, pb, ws, iso, yes)
    grad, hblk = np.empty(n), np.empty((k, 3, 3))
    cost = _cost(z, mdl, pb, ws, grad, hblk, yes)
    _hard(z, mdl, pb, ws, hv, hr, yes)
    nc = _collision(pb, ws, cfg.n_select, cfg.select_margin_m, cv, cr, ra.col_step,
                    ra.col_obst, maxviol, yes)  # fmt: skip
    soft, worst, wmin = 0.0, 0.0, np.inf
    for i in range(k):
        soft += max(0.0, maxviol[i] - cfg.merit_tol_col_m)
        wmin = min(wmin, w[i])
    for r in range(hv.shape[0]):
        worst = max(worst, hv[r] - cfg.merit_tol_hard)
    jac = ws.jac
    He, Hc, hc = np.zeros((n, n)), np.zeros((n, n)), np.empty((3, 3))
    for i in range(k):  # sum_i L_i^T hblk_i L_i, L_i = [e_zf; e_ztau; dtheta], exact (He)
        for a in range(3):  # and with each block clipped (Hc)
            for c in range(3):
                hc[a, c] = hblk[i, a, c]
        _clip_block(hc, i - i, 3, cfg.hess_floor * w[i])  # i - i: 0, not a literal (_LITERALS)
        for S, hb in ((He, hblk[i]), (Hc, hc)):
            f, t = 2 * i, 2 * i + 1
            S[f, f] += hb[0, 0]
            S[f, t] += hb[0, 1]
            S[t, f] += hb[1, 0]
            S[t, t] += hb[1, 1]
            for e in range(2 * i):  # theta_i depends on the steps before i only
                d = jac[i, 2, e]
                S[f, e] += hb[0, 2] * d
                S[e, f] += hb[2, 0] * d
                S[t, e] += hb[1, 2] * d
                S[e, t] += hb[2, 1] * d
                for p in range(2 * i):
                    S[p, e] += hb[2, 2] * jac[i, 2, p] * d
    Hz = np.empty((n, n))
    _qp_hessian(He, Hc, Y, n_act, cfg.hess_floor * wmin, Hz)
    for p in range(N):
        g[p] = grad[p] if p < n else (prm.rho_col if p < N - 1 else prm.rho_hard)
        for e in range(N):
            H[p, e] = Hz[p, e] if (p < n and e < n) else (cfg.slack_reg if p == e else 0.0)
    for r in range(nc + k + 1 + hv.shape[0]):
        for p in range(N):
            C[r, p] = 0.0
    for r in range(nc):  # r - d + grad(r - d) dz - s_i <= 0
        for p in range(n):
            C[r, p] = cr[r, p]
        C[r, n + ra.col_step[r]], b[r] = -1.0, -cv[r]
    for j in range(k + 1):  # s >= 0, sigma >= 0
        C[nc + j, n + j], b[nc + j] = -1.0, 0.0
    for r in range(hv.shape[0]):  # h + grad h dz - sigma <= 0
        for p in range(n):
            C[nc + k + 1 + r, p] = hr[r, p]
        C[nc + k + 1 + r, N - 1], b[nc + k + 1 + r] = -1.0, -hv[r]
    return nc, cost, cost + prm.rho_col * soft + prm.rho_hard * worst


@jit
def _sqp(
    Z0: FloatArray, mdl: ModelArrays, pb: ProblemArrays, iso: bool, cfg: SqpConfig,
    z: FloatArray, hist: FloatArray, states: FloatArray,
) -> SqpEnd:  # fmt: skip
    """The SQP loop from the best (by the merit) of the starting plans Z0 (c, 2k).

    z receives the plan, states (k + 1, 6) its prediction, hist (max_iter, 5) the
    iterations' (merit, predicted decrease, step length, QP iterations, active rows).
    """
    prm, k = pb.prm, pb.f_hat.shape[0]
    n, N, nh = 2 * k, 3 * k + 1, N_HARD * k
    n_sel, armijo, tc, th = cfg.n_select, cfg.armijo, cfg.merit_tol_col_m, cfg.merit_tol_hard
    m_max = k * n_sel + k + 1 + nh
    ws = new_workspace_arrays(k)
    qp = QpArrays(np.empty((N, N)), np.empty(N), np.empty((m_max, N)), np.empty(m_max))
    H, g, C, b = qp
    ra = RowArrays(
        np.empty(nh), np.empty((nh, n)), np.empty(k * n_sel), np.empty((k * n_sel, n)),
        np.empty(k * n_sel, np.int64), np.empty(k * n_sel, np.int64),
    )  # fmt: skip
    hr = ra.hard_jac
    rows = np.empty(m_max, np.int64)
    x, xs, u, bs, Y = (
        np.empty(N),
        np.empty(N),
        np.empty(m_max),
        np.empty(m_max),
        np.empty((m_max, n)),
    )
    hv_t, cv_t, maxviol, zt = np.empty(nh), np.empty(k * n_sel), np.empty(k), np.empty(n)
    best = np.inf
    for c in range(Z0.shape[0]):  # the start of lowest merit
        for p in range(n):
            zt[p] = Z0[c, p] if math.isfinite(Z0[c, p]) else 0.0
        if not iso:
            fill_general(zt, mdl, pb, ws)
        phi0 = _merit(zt, mdl, pb, ws, iso, hv_t, maxviol, tc, th)[0]
        if phi0 < best or c == 0:
            best = phi0
            for p in range(n):
                z[p] = zt[p]
    n_act, conv, qp_total, it, nc = 0, False, 0, 0, 0
    while it < cfg.max_iter:
        it += 1
        if not iso:
            fill_general(z, mdl, pb, ws)
        nc, cost, merit = _assemble(z, mdl, pb, ws, iso, cfg, Y, n_act, qp, ra, maxviol)
        m = nc + k + 1 + nh
        status, qi = _qp_two_phase(H, g, C, b, nc, k, m, x, u, rows)
        qp_total += qi
        finite = True
        for p in range(N):
            finite = finite and math.isfinite(x[p])
        if status != 0 or not finite:
            break
        umax, n_act = 1.0, 0
        for j in range(m):
            umax = max(umax, u[j])
        for j in range(m):  # normals of the active rows (not the slack bounds)
            if (j < nc or j >= nc + k + 1) and u[j] > 1e-9 * umax:
                for p in range(n):
                    Y[n_act, p] = C[j, p]
                n_act += 1
        model = cost + prm.rho_hard * max(0.0, x[N - 1] - th)  # the merit's dead zone too
        for p in range(n):
            model += g[p] * x[p] + 0.5 * x[p] * _dot(H[p], x, n)
        for i in range(k):
            model += prm.rho_col * max(0.0, x[n + i] - tc)
        pred = merit - model
        hist[it - 1, 0], hist[it - 1, 1], hist[it - 1, 3] = merit, pred, qi
        hist[it - 1, 4] = n_act
        if pred <= cfg.pred_tol * (1.0 + abs(merit)):
            conv = True
            break
        for p in range(n):
            zt[p] = z[p] + x[p]
        alpha = 1.0
        if not iso:
            fill_general(zt, mdl, pb, ws)
        ok = _merit(zt, mdl, pb, ws, iso, hv_t, maxviol, tc, th)[0] <= merit - armijo * pred
        if not ok:  # second-order correction: rows shifted by their residual at z + dz
            _collision_rows_at(pb, ws, nc, ra.col_step, ra.col_obst, cv_t)
            for r in range(m):
                bs[r] = b[r]
            for r in range(nc):
                bs[r] = _dot(C[r], x, n) - cv_t[r]
            for r in range(nh):
                bs[nc + k + 1 + r] = _dot(hr[r], x, n) - hv_t[r]
            if _qp_two_phase(H, g, C, bs, nc, k, m, xs, u, rows)[0] == 0:
                for p in range(n):
                    zt[p] = z[p] + xs[p]
                if not iso:
                    fill_general(zt, mdl, pb, ws)
                ok = _merit(zt, mdl, pb, ws, iso, hv_t, maxviol, tc, th)[0] <= merit - armijo * pred
        bt = 0
        while not ok and bt < cfg.max_backtrack:
            bt += 1
            alpha *= 0.5
            for p in range(n):
                zt[p] = z[p] + alpha * x[p]
            if not iso:
                fill_general(zt, mdl, pb, ws)
            ok = (
                _merit(zt, mdl, pb, ws, iso, hv_t, maxviol, tc, th)[0]
                <= merit - armijo * alpha * pred
            )
        hist[it - 1, 2] = alpha if ok else 0.0
        if not ok:
            break
        step = 0.0
        for p in range(n):
            step = max(step, abs(zt[p] - z[p]))
            z[p] = zt[p]
        if step <= cfg.step_tol:
            conv = True
            break
    if not iso:
        fill_general(z, mdl, pb, ws)
    phi, cost = _merit(z, mdl, pb, ws, iso, hv_t, maxviol, 0.0, 0.0)
    for i in range(k + 1):
        for p in range(6):
            states[i, p] = ws.states[i, p]
    col, hard = 0.0, 0.0
    for i in range(k):
        col = max(col, maxviol[i])
    for r in range(nh):
        hard = max(hard, hv_t[r])
    finite = math.isfinite(phi)
    for p in range(n):
        finite = finite and math.isfinite(z[p])
    return SqpEnd(it, conv, qp_total, nc + k + 1 + nh, phi, cost, col, hard, finite)


History = list[tuple[float, float, float, int, int]]


def plan_status(
    finite: bool, col: float, hard: float, feas_tol_m: float, hard_tol: float
) -> Status:
    """The status of a solve's plan, for every solver: FAILED when the plan or its merit is
    not ``finite`` or the worst normalised speed/force violation ``hard`` breaks
    ``hard_tol``; else SOFT when the worst collision violation ``col`` [m] breaks
    ``feas_tol_m`` (collision slack used, E16); else OK."""
    if not finite or hard > hard_tol:
        return Status.FAILED
    return Status.SOFT if col > feas_tol_m else Status.OK


_End = tuple[SqpEnd, FloatArray, FloatArray, FloatArray]  # the end, plan, history, states


def _descend(
    starts: FloatArray, mdl: ModelArrays, pb: ProblemArrays, problem: MpcProblem,
    cfg: SqpConfig, max_iter: int, spent: list[int],
) -> _End:  # fmt: skip
    """One SQP descent from the best of ``starts``; adds its iterations to ``spent``."""
    z, states = np.empty(2 * problem.k), np.empty((problem.k + 1, 6))
    hist = np.zeros((max(max_iter, 1), 5))
    end = _sqp(starts, mdl, pb, problem.model.isotropic, cfg, z, hist, states)
    spent[0], spent[1] = spent[0] + end.iterations, spent[1] + end.qp_iterations
    return end, z, hist, states


def _better(kept: _End | None, new: _End) -> _End:
    """The end to keep: a finite one first, then the lower merit."""
    if kept is None or (new[0].finite, -new[0].merit) > (kept[0].finite, -kept[0].merit):
        return new
    return kept


def solve_sqp(
    problem: MpcProblem, z0: FloatArray, settings: SqpSettings | None = None,
    history: History | None = None,
) -> SolveResult:  # fmt: skip
    """Solve (4.23)/(5.18) from the starting plan z0 (the shifted previous plan, E19).

    Parameters
    ----------
    problem : from :func:`.problem.build_problem`
    z0 : (2k,) starting plan, or (c, 2k) candidates: the one of lowest merit is used (with
        ``settings.multi_start``, each one, and the end of lowest merit kept;); not all zero
        when f_m_hat is not (E19)
    settings : tuning (default :class:`SqpSettings`)
    history : if given, receives per iteration (merit, predicted decrease, step length,
        QP iterations, active rows) of the kept solve

    Returns
    -------
    SolveResult with a finite plan. Status OK: every constraint (every reachable obstacle)
    holds within the tolerances; SOFT: only collision slack remains (an infeasible
    problem, E16); FAILED: a speed/force constraint is broken or the plan is not finite.
    """
    st = settings or SqpSettings()
    mdl, pb = kernel_arrays(problem)
    n_sel = max(1, min(st.n_select, problem.obstacles.shape[0]))
    cfg = sqp_config(st, n_sel)
    Z0 = np.ascontiguousarray(np.atleast_2d(np.asarray(z0, dtype=float)))
    each = [Z0[c : c + 1] for c in range(Z0.shape[0])]
    spent = [0, 0]  # SQP and QP iterations over every start
    kept: tuple[SqpEnd, FloatArray, FloatArray, FloatArray] | None = None
    for starts in each if st.multi_start else [Z0]:
        kept = _better(kept, _descend(starts, mdl, pb, problem, cfg, st.max_iter, spent))
    assert kept is not None
    end, z, hist, states = kept
    if history is not None:
        history.extend((h[0], h[1], h[2], int(h[3]), int(h[4])) for h in hist[: end.iterations])
    col, hard = max(end.collision_violation, 0.0), max(end.hard_violation, 0.0)
    status = plan_status(end.finite, col, hard, st.feas_tol_m, st.hard_tol)
    if status == Status.FAILED:
        z = np.where(np.isfinite(z), z, 0.0)
    return SolveResult(
        z=z, status=status, objective=float(end.merit), cost=float(end.cost),
        collision_violation_m=col, hard_violation=hard, iterations=spent[0],
        converged=bool(end.converged), qp_iterations=spent[1], n_rows=int(end.rows),
        states=states,
    )  # fmt: skip
