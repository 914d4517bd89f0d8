"""Reference solver: scipy's SLSQP on the identical problem (the fmincon-like baseline).

It solves (4.23)/(5.18) exactly as :mod:`.problem` defines it, over ``y = (z, s)``:

    min  H(z) + rho_col sum_i s_i
    s.t. d(p_i, o_j) - r + s_i >= 0   for every step i and every reachable obstacle j
         -g(z) >= 0                   the normalised speed (4.11), turn (4.12), force (4.13) rows
         s >= 0

with the analytic gradients of :func:`.problem.evaluate`, and no pre-selection of obstacles.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import minimize

from ...geometry import FloatArray
from .problem import Evaluation, MpcProblem, evaluate, objective
from .sqp import SolveResult, plan_status

__all__ = ["classify_plan", "solve_slsqp", "start_point"]


class _Cache:
    """One evaluation per distinct y (SLSQP asks for f, df, g, dg at the same point)."""

    def __init__(self, problem: MpcProblem) -> None:
        self.problem = problem
        self.key: bytes | None = None
        self.ev: Evaluation | None = None
        self.calls = 0

    def get(self, y: FloatArray) -> Evaluation:
        key = np.asarray(y, dtype=float).tobytes()
        if key != self.key or self.ev is None:
            self.ev = evaluate(self.problem, y[: 2 * self.problem.k])
            self.key = key
            self.calls += 1
        return self.ev


def solve_slsqp(
    problem: MpcProblem,
    z0: FloatArray,
    *,
    max_iter: int = 200,
    ftol: float = 1e-10,
    feas_tol_m: float = 1e-4,
    hard_tol: float = 1e-6,
) -> SolveResult:
    """Solve (4.23)/(5.18) with scipy SLSQP from the plan z0.

    Parameters
    ----------
    problem : from :func:`.problem.build_problem`
    z0 : (2k,) starting plan, or (c, 2k) candidates (the one of lowest objective is used);
        the slacks start at the plan's violations
    max_iter, ftol : SLSQP's iteration limit and objective tolerance
    feas_tol_m, hard_tol : tolerances of the status, as for the production solver

    Returns
    -------
    SolveResult, classified like :func:`.sqp.solve_sqp` (OK, SOFT or FAILED).
    """
    k = problem.k
    n = 2 * k
    rho = problem.prm.rho_col
    cache = _Cache(problem)
    z_start, s_start = start_point(problem, z0)
    y0 = np.concatenate([z_start, s_start])

    def fun(y: FloatArray) -> tuple[float, FloatArray]:
        ev = cache.get(y)
        grad = np.concatenate([ev.grad, np.full(k, rho)])
        return ev.cost + rho * float(y[n:].sum()), grad

    def cons(y: FloatArray) -> FloatArray:
        ev = cache.get(y)
        return np.concatenate([-ev.collision + y[n + ev.collision_step], -ev.hard])

    def cons_jac(y: FloatArray) -> FloatArray:
        ev = cache.get(y)
        J = np.zeros((ev.collision.size + ev.hard.size, n + k))
        rows = np.arange(ev.collision.size)
        J[rows, :n] = -ev.collision_jac
        J[rows, n + ev.collision_step] = 1.0
        J[ev.collision.size :, :n] = -ev.hard_jac
        return J

    res = minimize(
        fun,
        y0,
        jac=True,
        method="SLSQP",
        bounds=[(None, None)] * n + [(0.0, None)] * k,
        constraints=[{"type": "ineq", "fun": cons, "jac": cons_jac}],
        options={"maxiter": max_iter, "ftol": ftol},
    )
    z = np.asarray(res.x[:n], dtype=float)
    return classify_plan(
        problem, z if np.all(np.isfinite(z)) else z_start, iterations=int(res.nit),
        converged=bool(res.success), evaluations=cache.calls, feas_tol_m=feas_tol_m,
        hard_tol=hard_tol,
    )  # fmt: skip


def start_point(problem: MpcProblem, z0: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The starting point of a reference solve (E19): plan and collision slacks.

    Parameters
    ----------
    problem : from :func:`.problem.build_problem`
    z0 : (2k,) starting plan, or (c, 2k) candidates; non-finite entries read as 0

    Returns
    -------
    z : (2k,) the candidate of lowest penalised objective (:func:`.problem.objective`)
    s : (k,) its collision violations ``max(0, max_j (r - d_ij))`` per step [m], the slacks
    that make it feasible for the soft constraints (E16)
    """
    cands = np.atleast_2d(np.asarray(z0, dtype=float))
    cands = np.where(np.isfinite(cands), cands, 0.0)
    z_start = np.ascontiguousarray(cands[int(np.argmin([objective(problem, c) for c in cands]))])
    return z_start, np.maximum(evaluate(problem, z_start).clearance_viol, 0.0)


def classify_plan(
    problem: MpcProblem,
    z: FloatArray,
    *,
    iterations: int,
    converged: bool,
    evaluations: int,
    feas_tol_m: float = 1e-4,
    hard_tol: float = 1e-6,
) -> SolveResult:
    """The outcome of a reference solve that ended at the plan z, judged on every obstacle.

    FAILED when a normalised speed/force row (4.11)-(4.13) exceeds ``hard_tol`` or the
    objective is not finite; else SOFT when the worst collision violation ``max (r - d)``
    exceeds ``feas_tol_m`` [m] (collision slack used, E16); else OK. The same tolerances and
    order as :func:`.sqp.solve_sqp`. ``iterations``, ``converged`` and ``evaluations`` (the
    solver's function evaluations, stored as ``qp_iterations``) are the solver's own report.
    """
    ev = evaluate(problem, z)
    col = max(float(ev.clearance_viol.max()), 0.0)
    hard = max(float(ev.hard.max()), 0.0)
    phi = objective(problem, z)
    status = plan_status(math.isfinite(phi), col, hard, feas_tol_m, hard_tol)
    return SolveResult(
        z=z,
        status=status,
        objective=phi,
        cost=ev.cost,
        collision_violation_m=col,
        hard_violation=hard,
        iterations=iterations,
        converged=converged,
        qp_iterations=evaluations,
        n_rows=int(ev.collision.size + ev.hard.size),
        states=ev.states,
    )
