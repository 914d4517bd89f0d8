"""Second, independent reference solver: CasADi's IPOPT on the same problem (4.23)/(5.18).

SLSQP (:mod:`.reference`) evaluates the problem with the production kernels, so a bug in
them would bend both. Here the problem of :mod:`.problem` is written again symbolically in
CasADi (:mod:`._ipopt_graph`: the closed-loop prediction (4.14) with theta frozen at each
step's start heading (E7), the felt force (3.24) (E3, E18), the cost (4.21) smoothed per
E14, the normalised speed, turn and force rows (4.11)-(4.13) (E5, E6, E15), soft collision
rows with penalty rho_col (E8, E16) and the exact clamped point-segment distance (E17) or
the thesis blend (5.19)); CasADi differentiates it (exact Hessian) and IPOPT solves

    min  H(z) + rho_col sum_i s_i
    s.t. d(p_i, o_j) - r + s_i >= 0,  s_i >= 0,  g(z) <= 0

over ``y = (z, s)`` from the same start as SLSQP (:func:`.reference.start_point`: the
candidate of lowest objective, slacks from its violations), and the plan is classified by
the same :func:`.reference.classify_plan` (OK, SOFT, FAILED) at the same tolerances.

One graph serves every problem of a shape (horizon, obstacle kind, model, weights, and a
capacity of obstacles: the culled obstacles are padded to a multiple of ``granule`` and
the padding masked); the state, the forecast and the obstacles are parameters. casadi is
imported when the first graph is built: ``pip install -e '.[bench]'``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ...geometry import FloatArray
from ._ipopt_graph import Graph, GraphKey, build_graph, graph_key, pack
from .problem import MpcProblem
from .reference import classify_plan, start_point
from .sqp import SolveResult

__all__ = ["CASADI_HINT", "IpoptReference", "import_casadi"]

CASADI_HINT = "ipopt needs casadi (pip install -e '.[bench]')"


def import_casadi() -> Any:
    """The casadi module; ImportError with :data:`CASADI_HINT` when it is not installed."""
    try:
        import casadi
    except ImportError as exc:
        raise ImportError(CASADI_HINT) from exc
    return casadi


class IpoptReference:
    """IPOPT on (4.23)/(5.18) through CasADi, with its graphs cached per problem shape.

    Parameters
    ----------
    max_iter, tol : IPOPT's iteration limit and (scaled) optimality tolerance
    constr_viol_tol : IPOPT's absolute constraint-violation tolerance, below both status
        tolerances (the hard rows are normalised)
    feas_tol_m, hard_tol : tolerances of the status, as for the other solvers
    granule : obstacle capacities are multiples of this (fewer graphs, padded rows)
    """

    def __init__(
        self,
        *,
        max_iter: int = 200,
        tol: float = 1e-8,
        constr_viol_tol: float = 1e-8,
        feas_tol_m: float = 1e-4,
        hard_tol: float = 1e-6,
        granule: int = 8,
    ) -> None:
        if granule < 1 or max_iter < 1:
            raise ValueError(f"granule and max_iter must be >= 1, got {granule}, {max_iter}")
        self.max_iter, self.tol, self.constr_viol_tol = max_iter, tol, constr_viol_tol
        self.feas_tol_m, self.hard_tol, self.granule = feas_tol_m, hard_tol, granule
        self._graphs: dict[GraphKey, Graph] = {}

    @property
    def graphs(self) -> dict[GraphKey, Graph]:
        """The built graphs by shape key (read-only use: build time, capacity)."""
        return self._graphs

    def options(self) -> dict[str, Any]:
        """The nlpsol options: IPOPT silenced, the tolerances above, no automatic scaling."""
        return {
            "print_time": False,
            "error_on_fail": False,
            "calc_lam_p": False,  # no parameter sensitivities (NaN at f_hat = 0, unused)
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.max_iter": self.max_iter,
            "ipopt.tol": self.tol,
            "ipopt.constr_viol_tol": self.constr_viol_tol,
            "ipopt.acceptable_constr_viol_tol": self.constr_viol_tol,
            # The rows are normalised already; IPOPT's gradient scaling would see rho_col =
            # 1e5 and scale the objective by 1e-3, loosening tol a thousandfold on H(z).
            "ipopt.nlp_scaling_method": "none",
        }

    def capacity(self, problem: MpcProblem) -> int:
        """Obstacles of the graph that holds this problem: its count rounded up to the granule
        (at least one granule)."""
        n = max(int(problem.obstacles.shape[0]), 1)
        return self.granule * math.ceil(n / self.granule)

    def prepare(self, problem: MpcProblem) -> Graph:
        """The graph for this problem's shape, built (and cached) if it is new."""
        cap = self.capacity(problem)
        key = graph_key(problem, cap)
        graph = self._graphs.get(key)
        if graph is None:
            graph = build_graph(import_casadi(), problem, cap, self.options())
            self._graphs[key] = graph
        return graph

    def predict(self, problem: MpcProblem, z: FloatArray) -> FloatArray:
        """The graph's prediction (4.14) of plan z: states (k + 1, 6), row 0 the start."""
        graph = self.prepare(problem)
        out = graph.states(np.asarray(z, dtype=float), pack(problem, graph.capacity))
        return np.asarray(out, dtype=float).reshape(problem.k + 1, 6)

    def solve(self, problem: MpcProblem, z0: FloatArray) -> SolveResult:
        """Solve from the plan z0 (2k,) or the best of candidates (c, 2k), as SLSQP does.

        Returns
        -------
        SolveResult classified by :func:`.reference.classify_plan`; ``iterations`` are
        IPOPT's, ``qp_iterations`` its objective evaluations.
        """
        graph = self.prepare(problem)
        n = 2 * problem.k
        z_start, s_start = start_point(problem, z0)
        sol = graph.solver(
            x0=np.concatenate([z_start, s_start]),
            p=pack(problem, graph.capacity),
            lbx=graph.lbx,
            ubx=graph.ubx,
            lbg=graph.lbg,
            ubg=graph.ubg,
        )
        stats = graph.solver.stats()
        z = np.asarray(sol["x"], dtype=float).reshape(-1)[:n]
        return classify_plan(
            problem,
            np.ascontiguousarray(z) if np.all(np.isfinite(z)) else z_start,
            iterations=int(stats.get("iter_count", 0)),
            # Only a true convergence: IPOPT's "Solved To Acceptable Level" can also be a
            # stall with a dual infeasibility of 1e5, on a slope the SQP then descends.
            converged=stats.get("return_status") == "Solve_Succeeded",
            evaluations=int(stats.get("n_call_nlp_f", 0)),
            feas_tol_m=self.feas_tol_m,
            hard_tol=self.hard_tol,
        )
