"""The one MPC problem, (4.23) [thesis] and its segment form (5.18), shared by every solver.

Decision variables (E18): ``z = (z_f,1, z_tau,1, ..., z_f,k, z_tau,k)``, the felt force in the
robot frame per step (see :mod:`.model`); ``c_d,i = R(theta_i) cd_map z_i``. Step i runs from
``t + (i-1) T_s`` to ``t + i T_s`` with theta frozen at the predicted heading at its start
(E7) and the forecast force ``f_m_hat(t + i T_s)`` (4.7); the constraints bind the predicted
state at ``t + i T_s``. The problem is

    min  H(z) + rho_col sum_i s_i                      cost (4.21), smooth at f_c = 0 (E14)
    s.t. r - d(p_i, o_j) <= s_i,  s_i >= 0             (4.18) / (5.18), soft (E8, E16, E17)
         |v_xy,i|^2 <= TV^2,  |theta_dot_i| <= RV       (4.11), (4.12), E5
         |f_m_hat,i + f_c,i| <= F elementwise          (4.13), E6

with ``cos nu = f_c . f_m_hat / ((sqrt(|f_c|^2 + eps^2) + eps) (|f_m_hat| + eps))``: the
norm of (4.20) made smooth at 0, with the same asymptote, so the free-space optimum keeps
``|f_c| ~ (lambda eps / 2)^(1/3)`` (E14). The hard constraints are normalised by their
thresholds. Obstacles farther than the robot can reach are culled (:func:`reach_radius`).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Literal, NamedTuple

import numpy as np

from ...geometry import FloatArray, point_segment_distance, robot_to_world, segment_projection
from ...params import MpcParams
from ..base import Observation
from ._collision import _collision, _cull_sorted
from ._data import (
    IntArray,
    ModelArrays,
    ProblemArrays,
    ProblemScalars,
    Workspace,
    new_workspace_arrays,
)
from ._kernels import (
    N_HARD,
    _cost,
    _hard,
    _merit,
    _predict,
    _starts,
    fill_general,
)
from .forecast import forecast_and_bound
from .model import ClosedLoopModel, _theta_sequence, fill_general_matrices

__all__ = [
    "COLLISION_PENALTY_PER_M",
    "N_HARD",
    "Evaluation",
    "IntArray",
    "ModelArrays",
    "MpcProblem",
    "ProblemArrays",
    "ProblemScalars",
    "Workspace",
    "brake_plan",
    "build_problem",
    "commands",
    "evaluate",
    "fill_general",
    "fill_matrices",
    "first_command",
    "free_space_guess",
    "kernel_arrays",
    "nearest_point",
    "new_workspace",
    "objective",
    "obstacle_distances",
    "reach_radius",
    "shift_plan",
    "start_plans",
    "violations",
]

COLLISION_PENALTY_PER_M = 1e5  # rho_col: cost of 1 m of collision slack (E16)
HARD_PENALTY = 1e5  # merit weight of a normalised speed/force violation (SQP only)
CULL_MARGIN_M = 0.05  # added to the reach radius (covers solver tolerances)
SHARPNESS = 100.0  # of the smooth step (5.19)


@dataclass(frozen=True, slots=True)
class MpcProblem:
    """One instance of (4.23)/(5.18), ready for the kernels.

    Attributes
    ----------
    model : the closed-loop model
    params : the MPC parameters
    x0 : (6,) ``[X_s; X_s_dot]`` at the solve
    f_hat : (k, 3) forecast forces (4.7) for the prediction and the cost [N, N, N m]
    f_con : (k, 3) the forecast clipped to the force threshold, for (4.13) (E15)
    obstacles : (N, 2) points or (N, 4) segments that survived the culling [m], nearest
        to the start first
    obstacle_d0 : (N,) their distances to the start position [m]
    radius : (k, N) the clearance step i keeps from obstacle j [m]: r (``params.radius_m``)
        everywhere, unless :func:`held_at_braking` lowered it (E33)
    kind : 'points' or 'segments'
    n_obstacles : number of obstacles before culling
    reach_m : culling radius around the start position [m]
    prm : the scalars (lambda, eps, r, TV, RV, rho_col, rho_hard, the distance and the
        obstacle kind, the sharpness of (5.19)): :class:`ProblemScalars`
    w, Q, F : (k,), (3,), (3,) step weights, force weights, force thresholds
    """

    model: ClosedLoopModel
    params: MpcParams
    x0: FloatArray
    f_hat: FloatArray
    f_con: FloatArray
    obstacles: FloatArray
    obstacle_d0: FloatArray
    radius: FloatArray
    kind: Literal["points", "segments"]
    n_obstacles: int
    reach_m: float
    prm: ProblemScalars
    w: FloatArray
    Q: FloatArray
    F: FloatArray

    @property
    def k(self) -> int:
        """Horizon length k of (4.23): the number of steps of the forecast ``f_hat``."""
        return int(self.f_hat.shape[0])


def reach_radius(model: ClosedLoopModel, mpc: MpcParams, x0: FloatArray) -> float:
    """Distance within which an obstacle can constrain the plan [m]: the culling radius.

    A plan meeting the speed constraint (4.11) at every step end moves at most
    ``T_s TV + (|v_start| + TV) / decay`` in a step (the velocity block of (4.4) is stable
    with slowest rate ``decay``); the sum over k steps, plus r and a margin, bounds where a
    constraint (4.18) can bind. So culling is exact and the solve does not grow with the map.
    """
    k, ts, tv = mpc.horizon_steps, mpc.step_s, mpc.speed_threshold_m_s
    t = model.teleop
    decay = t.cutoff_rad_s * (1.0 - max(t.w_x / (t.w_x + t.w_c), 0.0) * (1.0 - min(t.omega)))
    v0 = math.hypot(float(x0[3]), float(x0[4]))
    travel = k * ts * tv + (v0 + tv + 2.0 * (k - 1) * tv) / max(decay, 1e-9)
    return travel + mpc.radius_m + CULL_MARGIN_M


def _cull(
    obstacles: FloatArray, kind: str, centre: FloatArray, reach: float,
    extra: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray]:  # fmt: skip
    """Obstacles (then ``extra``) within ``reach`` of ``centre``, sorted by that distance;
    the culling.

    One compiled pass over the map (cheap for 10,000 segments). Returns (obstacles (N, 2|4),
    distances (N,) [m]).
    """
    cols = 2 if kind == "points" else 4
    o = np.ascontiguousarray(np.asarray(obstacles, dtype=float).reshape(-1, cols))
    e = np.zeros((0, cols)) if extra is None else np.ascontiguousarray(extra, dtype=float)
    cx, cy = float(centre[0]), float(centre[1])
    return _cull_sorted(o, e.reshape(-1, cols), kind == "points", cx, cy, reach)


def build_problem(
    obs: Observation,
    model: ClosedLoopModel,
    mpc: MpcParams,
    obstacles: Literal["points", "segments"],
    extra: FloatArray | None = None,
) -> MpcProblem:
    """Assemble (4.23) (points) or (5.18) (segments) from an observation; E15, E17.

    The state is ``[x_s; xd_s]`` of the observation; the forecast (4.7) is bounded as
    :mod:`.forecast` explains (E15); obstacles out of reach are culled (:func:`reach_radius`).
    ``extra`` : obstacles of the same kind added after the observation's (the unseen
    sector's, E21), as if the observation held them.
    """
    x0 = np.concatenate([np.asarray(obs.x_s, float), np.asarray(obs.xd_s, float)])
    x0 = np.where(np.isfinite(x0), x0, 0.0)
    c = _constants(mpc, obstacles)
    f_hat, _bound = forecast_and_bound(
        obs.t_s, obs.force_t_s, obs.force, horizon_steps=mpc.horizon_steps, step_s=mpc.step_s,
        window_s=mpc.forecast_window_s, mode=mpc.forecast, threshold=c.F,
    )  # fmt: skip
    raw = np.asarray(obs.points if obstacles == "points" else obs.segments, dtype=float)
    reach = reach_radius(model, mpc, x0)
    culled, d0 = _cull(raw, obstacles, x0[:2], reach, extra)
    n_extra = 0 if extra is None else np.size(extra) // c.columns
    return MpcProblem(
        model=model, params=mpc, x0=x0, f_hat=f_hat,
        f_con=np.minimum(np.maximum(f_hat, c.force_low), c.F), obstacles=culled,
        obstacle_d0=d0, radius=np.full((mpc.horizon_steps, d0.size), float(mpc.radius_m)),
        kind=obstacles, n_obstacles=raw.size // c.columns + n_extra, reach_m=reach,
        prm=c.prm, w=c.w, Q=c.Q, F=c.F,
    )  # fmt: skip


class _Constants(NamedTuple):
    """What a problem takes from its parameters alone (shared by its problems: not to be
    written to). force_low is -F; columns, the numbers per obstacle."""

    prm: ProblemScalars
    w: FloatArray
    Q: FloatArray
    F: FloatArray
    force_low: FloatArray
    columns: int


def _constants(mpc: MpcParams, obstacles: str) -> _Constants:
    """The parts of every problem of ``mpc`` and one obstacle kind, built once per
    parameter set: a solve runs every T_s, and converting parameters to arrays is a good
    part of building one. Parameters holding lists (not hashable) are converted each time."""
    try:
        return _cached_constants(mpc, obstacles)
    except TypeError:
        return _make_constants(mpc, obstacles)


def _make_constants(mpc: MpcParams, obstacles: str) -> _Constants:
    F = np.asarray(mpc.force_threshold, dtype=float)
    prm = ProblemScalars(
        lam=float(mpc.angle_weight), eps=float(mpc.eps), radius_m=float(mpc.radius_m),
        TV=float(mpc.speed_threshold_m_s), RV=float(mpc.turn_rate_threshold_rad_s),
        rho_col=COLLISION_PENALTY_PER_M, rho_hard=HARD_PENALTY,
        thesis_distance=mpc.distance == "thesis", segments=obstacles != "points",
        sharpness=SHARPNESS,
    )  # fmt: skip
    return _Constants(
        prm=prm, w=np.asarray(mpc.step_weights, dtype=float),
        Q=np.asarray(mpc.force_weight, dtype=float), F=F, force_low=-F,
        columns=2 if obstacles == "points" else 4,
    )  # fmt: skip


_cached_constants = functools.lru_cache(maxsize=32)(_make_constants)


# ---------------------------------------------------------------- Python interface --------


def kernel_arrays(problem: MpcProblem) -> tuple[ModelArrays, ProblemArrays]:
    """The problem as the kernels take it: the model's arrays and the problem's."""
    pb = ProblemArrays(
        x0=problem.x0, f_hat=problem.f_hat, w=problem.w, Q=problem.Q, F=problem.F,
        obstacles=problem.obstacles, prm=problem.prm, f_con=problem.f_con,
        obstacle_d0=problem.obstacle_d0, radius=problem.radius,
    )  # fmt: skip
    return problem.model.arrays, pb


def fill_matrices(problem: MpcProblem, z: FloatArray, ws: Workspace) -> bool:
    """Prepare ws for the kernels at plan z; returns their ``iso`` flag (E7).

    Isotropic models need nothing (the kernels rotate); otherwise scipy fills the matrices.
    """
    if not problem.model.isotropic:
        m = problem.model.arrays
        _theta_sequence(problem.x0, problem.f_hat, z, m.Ad0, m.Bd0, m.cd_map, ws.thetas)
        fill_general_matrices(ws.thetas, m.gen, ws.Ads, ws.Bds, ws.Ads_dtheta, ws.Bds_dtheta)
    return problem.model.isotropic


def new_workspace(problem: MpcProblem) -> Workspace:
    """Scratch arrays of the prediction of a plan of this problem (:class:`Workspace`)."""
    return new_workspace_arrays(problem.k)


@dataclass(frozen=True, slots=True)
class Evaluation:
    """Everything about one plan, with every obstacle the culling of :func:`build_problem`
    kept (no per-step pre-selection; the culling is exact for plans within (4.11)).

    cost : H(z) of (4.21); grad (2k,); hess (2k, 2k) exact
    hard : (9k,) normalised speed/turn/force constraints (<= 0 is feasible); hard_jac (9k, 2k)
    clearance_viol : (k,) ``max_j (r - d)`` per step (<= 0 is collision-free)
    collision : (M,) ``r - d`` for every (step, obstacle); collision_jac (M, 2k);
    collision_step : (M,) the step of each row
    states : (k + 1, 6) the prediction
    """

    cost: float
    grad: FloatArray
    hess: FloatArray
    hard: FloatArray
    hard_jac: FloatArray
    clearance_viol: FloatArray
    collision: FloatArray
    collision_jac: FloatArray
    collision_step: IntArray
    states: FloatArray


def evaluate(problem: MpcProblem, z: FloatArray) -> Evaluation:
    """Cost, constraints and their exact derivatives at plan z: (4.21), (4.23), (5.18)."""
    z = np.ascontiguousarray(z, dtype=float)
    k, n = problem.k, 2 * problem.k
    mdl, pb = kernel_arrays(problem)
    ws = new_workspace(problem)
    _predict(z, mdl, pb, ws, fill_matrices(problem, z, ws), True)
    grad, hblk = np.empty(n), np.empty((k, 3, 3))
    cost = _cost(z, mdl, pb, ws, grad, hblk, True)
    hess = np.zeros((n, n))
    for i in range(k):
        L = np.zeros((3, n))
        L[0, 2 * i], L[1, 2 * i + 1], L[2] = 1.0, 1.0, ws.jac[i, 2]
        hess += L.T @ hblk[i] @ L
    hard, hard_jac = np.empty(N_HARD * k), np.empty((N_HARD * k, n))
    _hard(z, mdl, pb, ws, hard, hard_jac, True)
    m = max(problem.obstacles.shape[0], 1)
    vals, rows = np.empty(k * m), np.empty((k * m, n))
    step, obst, maxviol = np.empty(k * m, np.int64), np.empty(k * m, np.int64), np.empty(k)
    cnt = _collision(pb, ws, m, np.inf, vals, rows, step, obst, maxviol, True)
    return Evaluation(
        cost=cost,
        grad=grad,
        hess=hess,
        hard=hard,
        hard_jac=hard_jac,
        clearance_viol=maxviol,
        collision=vals[:cnt],
        collision_jac=rows[:cnt],
        collision_step=step[:cnt],
        states=ws.states.copy(),
    )


def objective(
    problem: MpcProblem, z: FloatArray, tol_col_m: float = 0.0, tol_hard: float = 0.0
) -> float:
    """The penalised objective every solver is judged by (E16).

    ``H(z) + rho_col sum_i max(0, max_j (r - d_ij) - tol_col_m)
    + rho_hard max(0, hard - tol_hard)``: the cost (4.21) for a plan that meets every
    constraint (within the tolerances, for comparisons at a solver's tolerances).
    """
    z = np.ascontiguousarray(z, dtype=float)
    mdl, pb = kernel_arrays(problem)
    ws = new_workspace(problem)
    iso = fill_matrices(problem, z, ws)
    hv, mv = np.empty(N_HARD * problem.k), np.empty(problem.k)
    return float(_merit(z, mdl, pb, ws, iso, hv, mv, float(tol_col_m), float(tol_hard))[0])


def violations(problem: MpcProblem, z: FloatArray) -> tuple[float, float]:
    """Worst collision violation ``max (r - d)`` [m] and worst normalised hard violation.

    Each is clipped below at 0: (0, 0) means the plan meets every constraint.
    """
    ev = evaluate(problem, z)
    col = float(ev.clearance_viol.max()) if ev.clearance_viol.size else 0.0
    return max(col, 0.0), max(float(ev.hard.max()), 0.0)


def start_plans(
    problem: MpcProblem, out: FloatArray | None = None
) -> tuple[FloatArray, FloatArray]:
    """The free-space plan (:func:`free_space_guess`) and the brake (:func:`brake_plan`),
    written into out[0] and out[1] if given (a (c >= 2, 2k) C-ordered array)."""
    mdl, pb = kernel_arrays(problem)
    if out is None:
        out = np.empty((2, 2 * problem.k))
    _starts(mdl, pb, out[0], out[1])
    return out[0], out[1]


def free_space_guess(problem: MpcProblem) -> FloatArray:
    """The free-space optimum of E14 per step, the first starting point (E19).

    Per step, f_c points along the part of f_m_hat that f_c can take (the range of (3.24),
    at the heading predicted with z = 0) with magnitude ``(lambda' eps / (2 q))^(1/3)``
    (E14), lambda' the angle weight scaled by the best cos(nu), q the Q-weight along that
    direction; where that breaks the force bound (4.13), the same for the torque alone;
    else zero (also where f_m_hat is 0).
    """
    return start_plans(problem)[0]


def brake_plan(problem: MpcProblem) -> FloatArray:
    """The fallback plan: per step, the felt force that cancels the forecast force's share.

    With ``f_c = -proj(f_m_hat)`` onto the range of (3.24) at the current heading,
    ``P_uxx a f_m + P_uxc c_d = 0``: the model (4.4) predicts no commanded motion, the
    robot brakes. Bounded, as the forecast is (E15).
    """
    return start_plans(problem)[1]


def shift_plan(
    z: FloatArray, tail: FloatArray | None = None, out: FloatArray | None = None
) -> FloatArray:
    """The previous plan moved one step forward (warm start, E19).

    The new last step repeats the old one, or is ``tail`` (2,) if given; written into
    ``out`` (2k,) if given (not z itself).
    """
    zz = np.asarray(z, dtype=float).reshape(-1)
    if out is None:
        out = np.empty(zz.shape[0])
    out[:-2] = zz[2:]
    out[-2:] = zz[-2:] if tail is None else np.asarray(tail, dtype=float).reshape(2)
    return out


def nearest_point(problem: MpcProblem) -> FloatArray | None:
    """The nearest obstacle point to the start position (2,) [m], None without obstacles."""
    if problem.obstacles.shape[0] == 0:
        return None
    o, p = problem.obstacles[0], problem.x0[:2]  # sorted by distance (the culling)
    if problem.kind == "points":
        return np.array(o, dtype=float)
    r, _, _ = segment_projection(p, o[:2], o[2:])
    return np.asarray(o[2:] + r * (o[:2] - o[2:]), dtype=float)


def obstacle_distances(problem: MpcProblem, position: FloatArray) -> FloatArray:
    """Exact distance (E17) from ``position`` (2,) to every obstacle of the problem (n,) [m]:
    its points (4.18) or segments (5.13)-(5.16)."""
    q = np.asarray(position, dtype=float).reshape(1, 2)
    obst = problem.obstacles
    if obst.shape[0] == 0:
        return np.zeros(0)
    if problem.kind == "points":
        return np.asarray(np.hypot(obst[:, 0] - q[0, 0], obst[:, 1] - q[0, 1]), dtype=float)
    return np.asarray(point_segment_distance(q, obst)[0], dtype=float)


def first_command(problem: MpcProblem, z: FloatArray) -> FloatArray:
    """The move applied now (4.25): ``c_d = R(theta_0) cd_map z_1`` (3,) [m/s, m/s, rad/s]."""
    th, m = float(problem.x0[2]), problem.model.arrays.cd_map
    z0, z1 = float(z[0]), float(z[1])
    b0, b1 = m[0, 0] * z0 + m[0, 1] * z1, m[1, 0] * z0 + m[1, 1] * z1
    x, y = robot_to_world(math.cos(th), math.sin(th), b0, b1)
    return np.array([x, y, m[2, 0] * z0 + m[2, 1] * z1])


def commands(problem: MpcProblem, z: FloatArray) -> tuple[FloatArray, FloatArray]:
    """c_d of every step (k, 3) [m/s, m/s, rad/s] and the predicted poses (k, 3) of plan z."""
    z = np.ascontiguousarray(z, dtype=float)
    mdl, pb = kernel_arrays(problem)
    ws = new_workspace(problem)
    _predict(z, mdl, pb, ws, fill_matrices(problem, z, ws), False)
    th = ws.thetas
    zz = z.reshape(-1, 2)
    b = zz @ problem.model.arrays.cd_map.T  # (k, 3) robot frame
    x, y = robot_to_world(np.cos(th), np.sin(th), b[:, 0], b[:, 1])
    cd = np.stack([x, y, b[:, 2]], axis=1)
    return cd, ws.states[1:, :3].copy()
