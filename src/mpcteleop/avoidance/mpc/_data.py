"""The named data the compiled MPC kernels take: model, problem, scalars, workspace, and
the SQP's settings, QP and constraint rows.

Each is a :class:`typing.NamedTuple`, which numba compiles to a plain tuple (a field read
costs what an index read does) and which the kernels read by name. Symbols and equation
numbers are those of the thesis (see :mod:`.problem` for the problem and :mod:`.model` for
the model); k is the horizon length, z = (z_f,1, z_tau,1, ..., z_f,k, z_tau,k) the plan.
The field order is part of the compiled code: this module is in the cache key.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from ..._jit import jit
from ...geometry import FloatArray
from ...params import SolverParams

__all__ = [
    "IntArray",
    "ModelArrays",
    "ProblemArrays",
    "ProblemScalars",
    "QpArrays",
    "RowArrays",
    "SqpConfig",
    "SqpEnd",
    "Workspace",
    "new_workspace_arrays",
    "sqp_config",
]

IntArray = NDArray[np.int64]


class ModelArrays(NamedTuple):
    """The closed-loop model (4.3)-(4.5), (4.14) at theta = 0, as the kernels read it.

    Ad0, Bd0 : (6, 6) ZOH matrices of ``[X_s; X_s_dot]`` at theta = 0 (4.14), E4
    KA, KB : (6, 6) ``G Ad0 - Ad0 G`` and ``G Bd0 - Bd0 G``: their theta-derivatives in the
        rotated frame (E7)
    cd_map : (3, 2) c_d in the robot frame per unit of z [m/s per N, rad/s per N m] (E18)
    ff_map : (3, 2) ``P_uxx^+ P_uxc cd_map`` (3.24), E3, robot frame
    a_inv : (3,) the inverse admittance a^-1 [N/(m/s), N/(m/s), N m/(rad/s)]
    gen : (28,) the continuous-time data of a non-isotropic model (see
        :func:`.model.fill_general_matrices`)
    """

    Ad0: FloatArray
    Bd0: FloatArray
    KA: FloatArray
    KB: FloatArray
    cd_map: FloatArray
    ff_map: FloatArray
    a_inv: FloatArray
    gen: FloatArray


class ProblemScalars(NamedTuple):
    """The scalars of one problem (4.23)/(5.18) (``MpcProblem.prm``).

    lam : lambda, the weight of the angle term of the cost (4.21)
    eps : the smoothing of the norm in cos nu (4.20), E14 [N]
    radius_m : r, the clearance of the collision constraints (4.18), (5.18) [m]
    TV : the speed threshold of (4.11) [m/s]
    RV : the turn-rate threshold of (4.12) [rad/s]
    rho_col : the cost of 1 m of collision slack (E16) [1/m]
    rho_hard : the merit weight of a normalised speed/force violation (SQP only)
    thesis_distance : segments by the thesis's smoothed blend (5.14)-(5.19) (E9, E10),
        not the exact clamped distance (E17)
    segments : the obstacles are segments (N, 4), not points (N, 2)
    sharpness : of the smooth step (5.19)
    """

    lam: float
    eps: float
    radius_m: float
    TV: float
    RV: float
    rho_col: float
    rho_hard: float
    thesis_distance: bool
    segments: bool
    sharpness: float


class ProblemArrays(NamedTuple):
    """One problem (4.23)/(5.18) as the kernels read it (see :class:`.problem.MpcProblem`).

    x0 : (6,) ``[X_s; X_s_dot]`` at the solve [m, m, rad, m/s, m/s, rad/s]
    f_hat : (k, 3) the forecast forces (4.7) of the prediction and the cost [N, N, N m]
    w : (k,) the step weights of the cost (4.21)
    Q : (3,) the force weights of the cost (4.21)
    F : (3,) the force thresholds of (4.13) [N, N, N m]
    obstacles : (N, 2) points or (N, 4) segments ``(P1, P2)`` [m], nearest first
    prm : the scalars
    f_con : (k, 3) f_hat clipped to F, for (4.13) (E15) [N, N, N m]
    obstacle_d0 : (N,) the obstacles' distances to the start position [m]
    radius : (k, N) the clearance each step must keep from each obstacle [m]: r of (4.18),
        or less where the problem holds an obstacle at what braking keeps (E33)
    """

    x0: FloatArray
    f_hat: FloatArray
    w: FloatArray
    Q: FloatArray
    F: FloatArray
    obstacles: FloatArray
    prm: ProblemScalars
    f_con: FloatArray
    obstacle_d0: FloatArray
    radius: FloatArray


class Workspace(NamedTuple):
    """Scratch arrays of the prediction (4.7) of a plan z, filled by the kernels.

    thetas : (k,) the heading at the start of each step, at which it is frozen (E7) [rad]
    Ads, Bds : (k, 6, 6) the ZOH matrices (4.14) of each step at that heading
    Ads_dtheta, Bds_dtheta : (k, 6, 6) their derivatives in the heading
    states : (k + 1, 6) the predicted ``[X_s; X_s_dot]``, states[0] = x0
    jac : (k + 1, 6, 2k) d states / d z
    """

    thetas: FloatArray
    Ads: FloatArray
    Bds: FloatArray
    Ads_dtheta: FloatArray
    Bds_dtheta: FloatArray
    states: FloatArray
    jac: FloatArray


@jit
def new_workspace_arrays(k: int) -> Workspace:
    """An uninitialised :class:`Workspace` for a horizon of k steps (from Python or a kernel)."""
    return Workspace(
        np.empty(k), np.empty((k, 6, 6)), np.empty((k, 6, 6)), np.empty((k, 6, 6)),
        np.empty((k, 6, 6)), np.empty((k + 1, 6)), np.empty((k + 1, 6, 2 * k)),
    )  # fmt: skip


# ---------------------------------------------------------------- the SQP (:mod:`.sqp`) ---


class SqpConfig(NamedTuple):
    """The settings as the compiled SQP reads them (see :class:`~mpcteleop.params.SolverParams`).

    max_iter : SQP iterations at most
    n_select : collision rows per step in each QP (the nearest obstacles; >= 1)
    select_margin_m : only obstacles within ``r + select_margin_m`` give QP rows [m]
    hess_floor : smallest eigenvalue of the QP Hessian, per unit of step weight w_i
    slack_reg : mu, the quadratic weight on the slacks (s, sigma) in the QP
    pred_tol : converged when the predicted merit decrease is below ``pred_tol (1 + |merit|)``
    step_tol : converged when the accepted step is below this (max norm of dz) [N]
    armijo, max_backtrack : sufficient-decrease fraction and halvings of the line search
    merit_tol_col_m : the merit's dead zone for collision violations in the line search,
        half the status tolerance ``feas_tol_m`` [m]
    merit_tol_hard : the same for normalised hard violations, half ``hard_tol``
    """

    max_iter: int
    n_select: int
    select_margin_m: float
    hess_floor: float
    slack_reg: float
    pred_tol: float
    step_tol: float
    armijo: float
    max_backtrack: int
    merit_tol_col_m: float
    merit_tol_hard: float


@functools.lru_cache(maxsize=64)  # a solve every T_s, a handful of settings per process
def sqp_config(st: SolverParams, n_select: int) -> SqpConfig:
    """The settings ``st`` as :class:`SqpConfig`, with ``n_select`` rows per step."""
    return SqpConfig(
        max_iter=int(st.max_iter), n_select=int(n_select),
        select_margin_m=float(st.select_margin_m), hess_floor=float(st.hess_floor),
        slack_reg=float(st.slack_reg), pred_tol=float(st.pred_tol),
        step_tol=float(st.step_tol), armijo=float(st.armijo),
        max_backtrack=int(st.max_backtrack), merit_tol_col_m=0.5 * float(st.feas_tol_m),
        merit_tol_hard=0.5 * float(st.hard_tol),
    )  # fmt: skip


class SqpEnd(NamedTuple):
    """How one run of the compiled SQP ended (:func:`.sqp._sqp`).

    iterations : SQP iterations run; converged : the decrease or step test stopped it
    qp_iterations : active-set iterations of its QPs; rows : QP rows of the last iteration
    merit, cost : the l1 merit and the cost (4.21) of the plan
    collision_violation : the worst ``r - d`` of the plan [m]; hard_violation : its worst
        normalised speed/turn/force violation (4.11)-(4.13)
    finite : the plan and its merit are finite numbers
    """

    iterations: int
    converged: bool
    qp_iterations: int
    rows: int
    merit: float
    cost: float
    collision_violation: float
    hard_violation: float
    finite: bool


class QpArrays(NamedTuple):
    """One QP ``min 1/2 x^T H x + g^T x  s.t.  C[:m] x <= b[:m]`` over ``x = (dz, s, sigma)``.

    H : (3k + 1, 3k + 1) the Hessian (the cost's in dz, ``slack_reg`` on the slacks)
    g : (3k + 1,) the cost's gradient, then rho_col per s_i and rho_hard for sigma
    C, b : (m_max, 3k + 1), (m_max,) the rows: collision rows, the k + 1 slack bounds, the
        9k hard rows (see :func:`.sqp._assemble`)
    """

    H: FloatArray
    g: FloatArray
    C: FloatArray
    b: FloatArray


class RowArrays(NamedTuple):
    """The constraints at the plan z, as the QP linearises them.

    hard : (9k,) the normalised speed/turn/force values (4.11)-(4.13), ``<= 0`` feasible
    hard_jac : (9k, 2k) their gradients in z
    col : (k n_select,) ``r - d`` of the selected (step, obstacle) pairs (4.18)/(5.18) [m]
    col_jac : (k n_select, 2k) their gradients in z
    col_step, col_obst : (k n_select,) the step and the obstacle of each collision row
    """

    hard: FloatArray
    hard_jac: FloatArray
    col: FloatArray
    col_jac: FloatArray
    col_step: IntArray
    col_obst: IntArray
