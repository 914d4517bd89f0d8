"""The MPC problem (4.23)/(5.18) as a CasADi SX graph, built from the problem's data.

Nothing here calls the compiled kernels: the prediction, the cost, the constraints and the
distances are written again, symbolically, from the model matrices (Ad0, Bd0, cd_map,
ff_map, a^-1, or the continuous-time data ``gen`` of a non-isotropic model), the scalars
``prm`` (:class:`.problem.ProblemScalars`) and the weights of the
:class:`.problem.MpcProblem`. What changes from one solve to the next (the state, the
forecast, the obstacles) is the parameter vector of :func:`pack`, so one graph serves every
problem of a shape (:class:`GraphKey`).

- prediction (4.14) with theta frozen at each step's start heading (E7): for an isotropic
  model ``X_i = T(theta) (Ad0 T^T X_{i-1} + Bd0 T^T U_i)`` with T the block rotation about
  z; otherwise ``expm`` of the augmented matrix ``[[A(theta), B(theta)], [0, 0]] T_s`` (E4)
  by a Taylor series with scaling and squaring, written out in the graph;
- felt force ``f_c = a^-1 R(theta) ff_map z_i`` (3.24), E3, E18;
- cost (4.21) with the norm of (4.20) smoothed as ``sqrt(|f_c|^2 + eps^2) + eps`` (E14);
- hard rows (4.11)-(4.13), E5, E6: ``|v|^2/TV^2 - 1``, ``+-theta_dot/RV - 1``,
  ``+-(f_con + f_c)/F - 1`` with f_con the forecast clipped to F (E15);
- collision rows ``d(p_i, o_j) - r + s_i >= 0`` (4.18), (5.18), E8, E16, with the exact
  clamped point-segment distance (E17, the default; E10's dot-product parameter, a
  zero-length segment read as its end point) or the thesis's blend (5.19), as ``prm`` says.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from ...geometry import FloatArray
from .problem import N_HARD, MpcProblem

__all__ = ["Graph", "GraphKey", "build_graph", "graph_key", "pack"]

DEGENERATE_M2 = 1e-18  # squared length under which a segment is its end point P2 (E10)
PAD_OFFSET_M = 1e3  # padded (masked) obstacles sit this far from the start, in x and y
TAYLOR_TERMS = 18  # of the scaled exponential (general model); error far below 1e-16

GraphKey = tuple[Any, ...]


def graph_key(problem: MpcProblem, capacity: int) -> GraphKey:
    """What a graph is built from: shape, model constants, weights and scalars."""
    m = problem.model.arrays
    consts = (m.Ad0, m.Bd0, m.cd_map, m.ff_map, m.a_inv, m.gen, problem.prm)
    data = b"".join(np.ascontiguousarray(a, dtype=float).tobytes() for a in consts)
    weights = (problem.w, problem.Q, problem.F)
    wdata = b"".join(np.ascontiguousarray(a, dtype=float).tobytes() for a in weights)
    return (problem.k, problem.kind, capacity, problem.model.isotropic, data, wdata)


def pack(problem: MpcProblem, capacity: int) -> FloatArray:
    """The parameter vector of a graph of ``capacity`` obstacles for this problem.

    ``[x0 (6), f_hat (k x 3), f_con (k x 3), obstacles (capacity x 2|4), mask (capacity),
    radius (k x capacity)]`` row-major; the obstacles beyond the problem's are placed
    ``PAD_OFFSET_M`` away from the start and masked out (their rows read ``1 + s_i >= 0``).
    """
    cols = 2 if problem.kind == "points" else 4
    n = problem.obstacles.shape[0]
    obst = np.empty((capacity, cols))
    obst[:n] = problem.obstacles.reshape(n, cols)
    obst[n:] = np.tile(problem.x0[:2] + PAD_OFFSET_M, cols // 2)
    mask = np.zeros(capacity)
    mask[:n] = 1.0
    radius = np.full((problem.k, capacity), problem.prm.radius_m)
    radius[:, :n] = problem.radius
    parts = (problem.x0, problem.f_hat.ravel(), problem.f_con.ravel(), obst.ravel(), mask,
             radius.ravel())  # fmt: skip
    return np.concatenate(parts)


@dataclass(frozen=True, slots=True)
class Graph:
    """One built NLP: the IPOPT solver, the prediction function, and the bounds.

    solver : ``casadi.nlpsol`` over ``y = (z (2k), s (k))`` with parameters :func:`pack`
    states : ``casadi.Function`` (z, p) -> (k + 1, 6) the prediction of the graph
    terms : ``casadi.Function`` (y, p) -> (objective, rows): what IPOPT is given
    lbx, ubx : (3k,) bounds of y (s >= 0); lbg, ubg : bounds of the rows
    capacity : obstacles the graph holds; build_s : time taken to build it [s]
    """

    solver: Any
    states: Any
    terms: Any
    lbx: FloatArray
    ubx: FloatArray
    lbg: FloatArray
    ubg: FloatArray
    capacity: int
    build_s: float


def _rot(c: Any, s: Any, x: Any, y: Any) -> tuple[Any, Any]:
    """``R(theta) (x, y)`` with c, s = cos theta, sin theta (symbolic)."""
    return c * x - s * y, s * x + c * y


def _taylor_expm(ca: Any, M: Any, squarings: int) -> Any:
    """``expm(M)`` by ``(sum_n (M / 2^q)^n / n!)^(2^q)``, Horner's scheme; symbolic M."""
    n = M.shape[0]
    A = M / float(2**squarings)
    E = ca.SX.eye(n)
    for j in range(TAYLOR_TERMS, 0, -1):
        E = ca.SX.eye(n) + ca.mtimes(A, E) / float(j)
    for _ in range(squarings):
        E = ca.mtimes(E, E)
    return E


def _general_step(ca: Any, gen: FloatArray, c: Any, s: Any) -> tuple[Any, Any]:
    """Ad(theta), Bd(theta) of (4.14) for any a, Omega, W_xc (E2, E4, E7), symbolic.

    ``P_uxx(theta) = R P_uxx(0) R^T`` (also P_uxc) for the robot (3.26);
    ``A = [[0, I], [0, C (P_uxx (I - Omega) - I)]]``, ``B = [[0, 0], [C k_h P_uxx a, C P_uxc]]``.
    """
    Pxx0, Pxc0 = gen[:9].reshape(3, 3), gen[9:18].reshape(3, 3)
    a, om = np.diag(gen[18:21]), np.diag(1.0 - gen[21:24])
    C, k_h, step_s = float(gen[24]), float(gen[25]), float(gen[26])
    R = ca.SX.zeros(3, 3)
    R[0, 0], R[0, 1], R[1, 0], R[1, 1], R[2, 2] = c, -s, s, c, 1.0
    Pxx, Pxc = ca.mtimes([R, Pxx0, R.T]), ca.mtimes([R, Pxc0, R.T])
    M = ca.SX(12, 12)
    M[0:3, 3:6] = ca.SX.eye(3)
    M[3:6, 3:6] = C * (ca.mtimes(Pxx, om) - np.eye(3))
    M[3:6, 6:9] = C * k_h * ca.mtimes(Pxx, a)
    M[3:6, 9:12] = C * Pxc
    # A bound on |M T_s| for every theta (rotations keep the Frobenius norm of each block).
    bound = step_s * (math.sqrt(3.0) + C * (np.linalg.norm(Pxx0) * (np.abs(om).max()
                      + k_h * np.abs(a).max()) + 1.0 + np.linalg.norm(Pxc0)))  # fmt: skip
    squarings = max(0, math.ceil(math.log2(bound))) + 1
    E = _taylor_expm(ca, M * step_s, squarings)
    return E[0:6, 0:6], E[0:6, 6:12]


def _predict(
    ca: Any, problem: MpcProblem, z: Any, x0: Any, f_hat: Any
) -> tuple[list[Any], list[Any]]:
    """States X_0..X_k and headings theta_0..theta_{k-1} of (4.14), E7, symbolic."""
    m = problem.model.arrays
    X, states, thetas = x0, [x0], []
    for i in range(problem.k):
        th = X[2]
        c, s = ca.cos(th), ca.sin(th)
        b = ca.mtimes(m.cd_map, z[2 * i : 2 * i + 2])  # c_d in the robot frame (E18)
        if problem.model.isotropic:  # X_i = T (Ad0 T^T X + Bd0 T^T U), T^T U = [R^T f_hat; b]
            px, py = _rot(c, -s, X[0], X[1])
            vx, vy = _rot(c, -s, X[3], X[4])
            fx, fy = _rot(c, -s, f_hat[i, 0], f_hat[i, 1])
            Xr = ca.vertcat(px, py, X[2], vx, vy, X[5])
            Ur = ca.vertcat(fx, fy, f_hat[i, 2], b[0], b[1], b[2])
            Y = ca.mtimes(m.Ad0, Xr) + ca.mtimes(m.Bd0, Ur)
            qx, qy = _rot(c, s, Y[0], Y[1])
            wx, wy = _rot(c, s, Y[3], Y[4])
            X = ca.vertcat(qx, qy, Y[2], wx, wy, Y[5])
        else:
            Ad, Bd = _general_step(ca, m.gen, c, s)
            ux, uy = _rot(c, s, b[0], b[1])
            U = ca.vertcat(f_hat[i, 0], f_hat[i, 1], f_hat[i, 2], ux, uy, b[2])
            X = ca.mtimes(Ad, X) + ca.mtimes(Bd, U)
        states.append(X)
        thetas.append(th)
    return states, thetas


def _felt(ca: Any, problem: MpcProblem, zi: Any, th: Any) -> Any:
    """``f_c = a^-1 R(theta) ff_map z_i`` (3.24), E3, E18 (3,), symbolic."""
    m = problem.model.arrays
    bb = ca.mtimes(m.ff_map, zi)
    rx, ry = _rot(ca.cos(th), ca.sin(th), bb[0], bb[1])
    return ca.vertcat(m.a_inv[0] * rx, m.a_inv[1] * ry, m.a_inv[2] * bb[2])


def _cost(ca: Any, problem: MpcProblem, f: Any, fh: Any, w_i: float) -> Any:
    """Step term of (4.21), E14: ``w (|f_c|_Q^2 - lambda' cos nu)``, smooth at f_c = 0."""
    lam, eps = problem.prm.lam, problem.prm.eps
    Q = problem.Q
    lamp = lam / (ca.sqrt(ca.sumsqr(fh)) + eps)
    D = ca.sqrt(ca.sumsqr(f) + eps * eps) + eps
    quad = Q[0] * f[0] ** 2 + Q[1] * f[1] ** 2 + Q[2] * f[2] ** 2
    return w_i * (quad - lamp * ca.dot(f, fh) / D)


def _distance(ca: Any, px: Any, py: Any, o: Any, kind: str, thesis: bool, sharp: float) -> Any:
    """d of (4.18) (points) or (5.18) (segments: exact clamped E17, or the blend (5.19))."""
    if kind == "points":
        return ca.sqrt((px - o[0]) ** 2 + (py - o[1]) ** 2)
    ux, uy = o[0] - o[2], o[1] - o[3]  # P1 - P2
    dx, dy = px - o[2], py - o[3]
    L2 = ux * ux + uy * uy
    proper = L2 > DEGENERATE_M2
    r = (dx * ux + dy * uy) / ca.fmax(L2, DEGENERATE_M2)  # (5.12), E10: 1 at P1, 0 at P2
    if not thesis:
        t = ca.if_else(proper, ca.fmin(1.0, ca.fmax(0.0, r)), 0.0)
        return ca.sqrt((dx - t * ux) ** 2 + (dy - t * uy) ** 2)
    d2 = ca.sqrt(dx * dx + dy * dy)
    d1 = ca.fmax(ca.sqrt((px - o[0]) ** 2 + (py - o[1]) ** 2), 1e-12)
    d2c = ca.fmax(d2, 1e-12)
    a, b = o[1] - o[3], o[2] - o[0]  # (5.17), E9
    dn = ca.fabs(a * px + b * py + o[3] * o[0] - o[1] * o[2]) / ca.sqrt(ca.fmax(L2, 1e-300))
    u1 = 0.5 + ca.atan(sharp * (r - 1.0)) / math.pi
    u2 = 0.5 + ca.atan(-sharp * r) / math.pi
    u0 = 0.5 + ca.atan(sharp * r) / math.pi
    return ca.if_else(proper, d1 * u1 + d2c * u2 + dn * (u0 - u1), d2)


def build_graph(ca: Any, problem: MpcProblem, capacity: int, options: dict[str, Any]) -> Graph:
    """Build the NLP of (4.23)/(5.18) for problems of this shape; ``options`` go to nlpsol.

    Variables ``y = (z, s)``; rows: ``capacity x k`` collision rows (obstacle-major within a
    step), then the 9 hard rows of each step.
    """
    t0 = time.perf_counter()
    k, n = problem.k, 2 * problem.k
    cols = 2 if problem.kind == "points" else 4
    rho = problem.prm.rho_col
    thesis, sharp = problem.prm.thesis_distance, problem.prm.sharpness
    z, s = ca.SX.sym("z", n), ca.SX.sym("s", k)
    x0 = ca.SX.sym("x0", 6)
    f_hat = ca.reshape(ca.SX.sym("f_hat", 3 * k), 3, k).T  # row-major (k, 3)
    f_con = ca.reshape(ca.SX.sym("f_con", 3 * k), 3, k).T
    obst = ca.reshape(ca.SX.sym("obst", cols * capacity), cols, capacity).T
    mask = ca.SX.sym("mask", capacity)
    radius = ca.reshape(ca.SX.sym("radius", k * capacity), capacity, k).T  # row-major (k, cap)
    p = ca.vertcat(x0, ca.vec(f_hat.T), ca.vec(f_con.T), ca.vec(obst.T), mask, ca.vec(radius.T))
    states, thetas = _predict(ca, problem, z, x0, f_hat)
    tv, rv, F = problem.prm.TV, problem.prm.RV, problem.F
    cost, col_rows, hard_rows = 0.0, [], []
    for i in range(k):
        f = _felt(ca, problem, z[2 * i : 2 * i + 2], thetas[i])
        cost = cost + _cost(ca, problem, f, f_hat[i, :].T, float(problem.w[i]))
        X = states[i + 1]
        for j in range(capacity):
            d = _distance(ca, X[0], X[1], obst[j, :], problem.kind, thesis, sharp)
            col_rows.append(mask[j] * (d - radius[i, j]) + (1.0 - mask[j]) + s[i])
        hard_rows.append((X[3] ** 2 + X[4] ** 2) / (tv * tv) - 1.0)
        hard_rows += [X[5] / rv - 1.0, -X[5] / rv - 1.0]
        tot = [(f_con[i, a] + f[a]) / float(F[a]) for a in range(3)]
        hard_rows += [t - 1.0 for t in tot] + [-t - 1.0 for t in tot]
    g = ca.vertcat(*col_rows, *hard_rows)
    y, f = ca.vertcat(z, s), cost + rho * ca.sum1(s)
    nlp = {"x": y, "p": p, "f": f, "g": g}
    solver = ca.nlpsol("mpc_ipopt", "ipopt", nlp, options)
    traj = ca.horzcat(*states).T
    n_col, n_hard = k * capacity, N_HARD * k
    return Graph(
        solver=solver,
        states=ca.Function("mpc_states", [z, p], [traj]),
        terms=ca.Function("mpc_terms", [y, p], [f, g]),
        lbx=np.concatenate([np.full(n, -np.inf), np.zeros(k)]),
        ubx=np.full(n + k, np.inf),
        lbg=np.concatenate([np.zeros(n_col), np.full(n_hard, -np.inf)]),
        ubg=np.concatenate([np.full(n_col, np.inf), np.zeros(n_hard)]),
        capacity=capacity,
        build_s=time.perf_counter() - t0,
    )
