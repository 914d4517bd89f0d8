"""A plain-Python reference of the MPC problem (4.23) [thesis] and its segment form (5.18).

Written from the thesis equations as THESIS_NOTES.md reads them, with nothing of the
project's kernels or helpers: the :mod:`math` module, lists and small tuples (numpy only
converts the inputs, in :func:`floats`). It is slow (a 6x6 matrix exponential per step in
pure Python, a few milliseconds) and meant for tests only.

What it computes, for a plan z (the decision variables of E18):

- the projections P_uxx, P_uxc of (3.16)-(3.19) for the robot (3.26), for any W_xc (E2);
- the felt force (3.24) with the pseudo-inverse reading of E3;
- the continuous closed loop (4.3)-(4.4) with the corrected B of E4 (k_h kept general);
- its zero-order hold (4.14) with theta frozen over each step (E7), by a Taylor series of
  the augmented exponential with scaling and squaring (an independent method: the project
  uses scipy's Pade approximant or a rotation of one exponential);
- the prediction (4.7)/(4.9) over the k steps, the isotropic and the general model alike
  (the reference never uses the rotation shortcut: it builds A(theta), B(theta) per step);
- the operator-force forecast of (4.7), E15: a least-squares line through the recent
  samples, extrapolated to t + i T_s and bounded;
- the interference cost (4.19)-(4.21) with the norm made smooth at f_c = 0 (E14);
- the speed, turn-rate and force constraints (4.11)-(4.13), E5, E6, normalised;
- the collision constraints for points (4.18) and segments (5.14)-(5.18), with the exact
  clamped distance (E17, the project's default) or the smoothed blend (5.19), E8-E10;
- the penalised objective of E16 (soft collision constraints, heavy penalties).

Conventions taken from the project's interface (``avoidance/problem.py``, ``model.py``):

- state ``X = [x, y, theta, x_dot, y_dot, theta_dot]`` (4.3), (4.24), world frame, SI;
- step i (1..k) runs from ``t + (i-1) T_s`` to ``t + i T_s``: theta is frozen at the
  predicted heading at its start (E7), the input is ``U_i = [f_hat(t + i T_s); c_d,i]``
  and the constraints bind the predicted state at ``t + i T_s``. This pairs each step with
  the labels of (4.19)-(4.23) and applies ``c_d(t + T_s)`` now, as (4.25) does; (4.7) as
  printed starts its recursion at ``X(t + T_s)``, which it never defines;
- decision variables (E18): ``z = (z_f,1, z_tau,1, ..., z_f,k, z_tau,k)``, and
  ``c_d,i = J_s(theta_i) S z_i`` with ``S = diag(s_f, s_tau)`` scaled so that each unit of
  z is a felt force of unit norm at theta = 0 (:func:`command_scale`): with the thesis
  weights z_f is the felt force along the heading [N] and z_tau the felt torque [N m];
- segments are rows ``x1, y1, x2, y2``: P1 = LE = (x1, y1), P2 = RE = (x2, y2);
- the hard rows of a step, in order: speed, +turn rate, -turn rate, +force (3 axes),
  -force (3 axes), each ``g <= 0`` when met.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

Vec = list[float]
Mat = list[list[float]]

N_HARD = 9  # hard rows per step: speed, +-turn rate, +-force (3 axes)
SHARPNESS = 100.0  # of the smoothed step (5.19)


# ------------------------------------------------------------------ conversions ---------


def floats(x: Any) -> Vec:
    """Any array-like as a flat list of Python floats (the only use of numpy here)."""
    return [float(v) for v in np.asarray(x, dtype=float).reshape(-1).tolist()]


def rows(x: Any, width: int) -> list[Vec]:
    """An array-like as a list of rows of ``width`` Python floats."""
    flat = floats(x)
    return [flat[i : i + width] for i in range(0, len(flat), width)]


# ------------------------------------------------------------------ small linear algebra -


def zeros(n: int, m: int) -> Mat:
    return [[0.0] * m for _ in range(n)]


def eye(n: int) -> Mat:
    return [[1.0 if i == j else 0.0 for j in range(n)] for i in range(n)]


def transpose(A: Mat) -> Mat:
    return [list(col) for col in zip(*A, strict=True)]


def matmul(A: Mat, B: Mat) -> Mat:
    Bt = transpose(B)
    return [[math.fsum(a * b for a, b in zip(row, col, strict=True)) for col in Bt] for row in A]


def matvec(A: Mat, x: Sequence[float]) -> Vec:
    return [math.fsum(a * b for a, b in zip(row, x, strict=True)) for row in A]


def madd(A: Mat, B: Mat, s: float = 1.0) -> Mat:
    """A + s B."""
    return [[a + s * b for a, b in zip(ra, rb, strict=True)] for ra, rb in zip(A, B, strict=True)]


def mscale(A: Mat, s: float) -> Mat:
    return [[s * a for a in row] for row in A]


def norm1(A: Mat) -> float:
    """Largest absolute column sum."""
    return max(sum(abs(row[j]) for row in A) for j in range(len(A[0])))


def inv2(M: Mat) -> Mat:
    """Inverse of a 2x2 matrix."""
    det = M[0][0] * M[1][1] - M[0][1] * M[1][0]
    return [[M[1][1] / det, -M[0][1] / det], [-M[1][0] / det, M[0][0] / det]]


def dot(a: Sequence[float], b: Sequence[float]) -> float:
    return math.fsum(x * y for x, y in zip(a, b, strict=True))


# ------------------------------------------------------------------ parameters ----------


@dataclass(frozen=True)
class Teleop:
    """The controller quantities the closed loop (4.4) needs; Table 6.1 defaults.

    admittance : diagonal of a [(m/s)/N, (m/s)/N, (rad/s)/(N m)] (E6)
    omega : diagonal of Omega; w_x, w_c : the weights of W_xc (3.19)
    cutoff : C of (3.15) [rad/s]; k_h : gain of the hand force in (3.13)-(3.14)
    """

    admittance: tuple[float, float, float] = (0.1, 0.1, 10.0)
    omega: tuple[float, float, float] = (0.2, 0.2, 0.2)
    w_x: float = 1.0
    w_c: float = 1.0
    cutoff: float = 100.0 * math.pi
    k_h: float = 1.0


@dataclass(frozen=True)
class Mpc:
    """The quantities of (4.11)-(4.23); Table 6.1 defaults, SI (E6).

    step_s : T_s [s]; radius : r of (4.18) and (5.18) (E8) [m]; weights : w (k,)
    lam, Q (diagonal), eps : of (4.19)-(4.21); force : force threshold of (4.13), E6
    speed, turn : TV [m/s] and RV [rad/s] of (4.11), (4.12), E5
    distance : 'exact' (clamped, E17) or 'thesis' (the blend (5.19)) for segments
    rho_col, rho_hard : the penalties of the soft form (E16), per metre of collision slack
    and per unit of the worst normalised hard violation
    """

    step_s: float = 0.2
    radius: float = 0.15
    weights: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0, 1.0)
    lam: float = 0.4
    Q: tuple[float, float, float] = (1.0, 1.0, 0.1)
    eps: float = 1e-4
    force: tuple[float, float, float] = (5.0, 5.0, 2.0)
    speed: float = 1.0
    turn: float = 5.0
    distance: str = "exact"
    rho_col: float = 1e5
    rho_hard: float = 1e5


def teleop_from(p: Any) -> Teleop:
    """A :class:`Teleop` from the project's ``TeleopParams`` (read by attribute name)."""
    a, om = floats(p.admittance), floats(p.omega)
    return Teleop(
        admittance=(a[0], a[1], a[2]), omega=(om[0], om[1], om[2]), w_x=float(p.w_x),
        w_c=float(p.w_c), cutoff=float(p.cutoff_rad_s), k_h=float(p.k_h),
    )  # fmt: skip


def mpc_from(p: Any, rho_col: float, rho_hard: float) -> Mpc:
    """An :class:`Mpc` from the project's ``MpcParams`` and the penalties of E16."""
    Q, F = floats(p.force_weight), floats(p.force_threshold)
    return Mpc(
        step_s=float(p.step_s), radius=float(p.radius_m), weights=tuple(floats(p.step_weights)),
        lam=float(p.angle_weight), Q=(Q[0], Q[1], Q[2]), eps=float(p.eps),
        force=(F[0], F[1], F[2]), speed=float(p.speed_threshold_m_s),
        turn=float(p.turn_rate_threshold_rad_s), distance=str(p.distance),
        rho_col=float(rho_col), rho_hard=float(rho_hard),
    )  # fmt: skip


# ------------------------------------------------------------------ chapter 3 -----------


def robot_jacobian(theta: float) -> Mat:
    """J_s = J_c of the differential-drive robot, (3.26): (3, 2), columns v, omega."""
    return [[math.cos(theta), 0.0], [math.sin(theta), 0.0], [0.0, 1.0]]


def _gram(t: Teleop, theta: float) -> Mat:
    """``G = J_sc^T W_xc^2 J_sc`` of (3.18), with J_sc = [J_s; J_c] (3.25) and (3.19)."""
    J = robot_jacobian(theta)
    Jsc = J + J  # (6, 2): [J_s; J_c], J_c = J_s (3.26)
    w2 = [t.w_x] * 3 + [t.w_c] * 3  # W_xc^2 = diag(w_x I, w_c I) (3.19)
    return [[math.fsum(w2[r] * Jsc[r][a] * Jsc[r][b] for r in range(6)) for b in range(2)]
            for a in range(2)]  # fmt: skip


def projection_full(t: Teleop, theta: float) -> Mat:
    """P_u = J_sc J_sc^dagger of (3.16) with the weighted pseudo-inverse (3.18): (6, 6); E2."""
    J = robot_jacobian(theta)
    Jsc = J + J
    w2 = [t.w_x] * 3 + [t.w_c] * 3
    Gi = inv2(_gram(t, theta))
    # J_sc^dagger = G^-1 J_sc^T W_xc^2 (3.18), (2, 6)
    pinv = [[math.fsum(Gi[a][b] * Jsc[r][b] for b in range(2)) * w2[r] for r in range(6)]
            for a in range(2)]  # fmt: skip
    return matmul(Jsc, pinv)


def projection_blocks(t: Teleop, theta: float) -> tuple[Mat, Mat]:
    """P_uxx and P_uxc, the upper blocks of P_u (3.16); E2 (never the printed (4.5))."""
    P = projection_full(t, theta)
    return [row[:3] for row in P[:3]], [row[3:] for row in P[:3]]


def pinv_uxx(t: Teleop, theta: float) -> Mat:
    """Moore-Penrose pseudo-inverse of P_uxx (E3): (3, 3).

    From (3.16) and (3.18), ``P_uxx = w_x J_s G^-1 J_s^T``; J_s of (3.26) has orthonormal
    columns (``J_s^T J_s = I``), so ``P_uxx^+ = J_s (G / w_x) J_s^T`` (it meets the four
    Penrose conditions, which the tests check).
    """
    J, G = robot_jacobian(theta), _gram(t, theta)
    N = mscale(G, 1.0 / t.w_x)
    return matmul(matmul(J, N), transpose(J))


def felt_matrix(t: Teleop, theta: float) -> Mat:
    """K with ``f_c = K c_d``: ``a^-1 P_uxx^+ P_uxc`` (3.24), E3: (3, 3)."""
    _Pxx, Pxc = projection_blocks(t, theta)
    M = matmul(pinv_uxx(t, theta), Pxc)
    return [[M[r][c] / t.admittance[r] for c in range(3)] for r in range(3)]


def command_scale(t: Teleop) -> tuple[float, float]:
    """S of E18: per unit of (z_f, z_tau), the felt force (3.24) at theta = 0 has unit norm.

    So ``c_d = J_s(theta) S z``: z_f scales the forward command [m/s per N], z_tau the turn
    command [rad/s per N m].
    """
    K, J = felt_matrix(t, 0.0), robot_jacobian(0.0)
    out = []
    for col in range(2):
        f = matvec(K, [J[r][col] for r in range(3)])
        out.append(1.0 / math.sqrt(dot(f, f)))
    return out[0], out[1]


def command(t: Teleop, theta: float, z_f: float, z_tau: float) -> Vec:
    """c_d of one step, ``J_s(theta) S (z_f, z_tau)`` (E18) [m/s, m/s, rad/s]."""
    s_f, s_tau = command_scale(t)
    return matvec(robot_jacobian(theta), [s_f * z_f, s_tau * z_tau])


# ------------------------------------------------------------------ the model (4.3)-(4.14)


def continuous_matrices(t: Teleop, theta: float) -> tuple[Mat, Mat]:
    """A(theta), B(theta) of (4.3)-(4.4) as E4 reads them: (6, 6) each.

    ``A = [[0, I], [0, C (P_uxx (I - Omega) - I)]]``,
    ``B = [[0, 0], [C k_h P_uxx a, C P_uxc]]``, P from (3.16)-(3.18) (E2), k_h = 1 in E4
    (kept general: the hand force enters (3.13)-(3.14) as ``a k_h f_m``).
    """
    Pxx, Pxc = projection_blocks(t, theta)
    C, a, om = t.cutoff, t.admittance, t.omega
    A, B = zeros(6, 6), zeros(6, 6)
    for r in range(3):
        A[r][3 + r] = 1.0
        for c in range(3):
            A[3 + r][3 + c] = C * (Pxx[r][c] * (1.0 - om[c]) - (1.0 if r == c else 0.0))
            B[3 + r][c] = C * t.k_h * Pxx[r][c] * a[c]
            B[3 + r][3 + c] = C * Pxc[r][c]
    return A, B


def zoh(A: Mat, B: Mat, step_s: float) -> tuple[Mat, Mat]:
    """Zero-order hold (4.14), E7: ``Ad = expm(A T)``, ``Bd = int_0^T expm(A s) ds B``.

    The exponential of the augmented matrix ``[[A, B], [0, 0]] T`` is ``[[Ad, Bd], [0, I]]``
    (A is singular: it is never inverted). With ``h = T / 2^m`` small, the Taylor series give
    ``E(h) = sum (A h)^n / n!`` and ``F(h) = sum (A h)^n / (n + 1)! B h``; then ``m``
    squarings ``E(2h) = E(h)^2``, ``F(2h) = E(h) F(h) + F(h)``.
    """
    n = len(A)
    m = 0
    while norm1(A) * step_s / 2.0**m > 0.25:
        m += 1
    h = step_s / 2.0**m
    Ah = mscale(A, h)
    E, G, term = eye(n), eye(n), eye(n)  # G = sum (A h)^j / (j + 1)!
    for j in range(1, 60):
        term = mscale(matmul(term, Ah), 1.0 / j)
        E = madd(E, term)
        G = madd(G, term, 1.0 / (j + 1))
        if norm1(term) < 1e-18:
            break
    F = matmul(G, mscale(B, h))
    for _ in range(m):
        F = madd(matmul(E, F), F)
        E = matmul(E, E)
    return E, F


# ------------------------------------------------------------------ forecast (4.7) ------


def forecast(
    t_s: float, times: Sequence[float], forces: Sequence[Sequence[float]], *, k: int,
    step_s: float, window_s: float, mode: str, threshold: Sequence[float],
) -> tuple[list[Vec], list[Vec], Vec]:  # fmt: skip
    """The operator-force forecast of (4.7), E15: (f_hat, f_con, bound).

    "A simple linear extrapolation based on previous measurements": per axis, the
    least-squares line through the finite samples within ``window_s`` of the newest one,
    evaluated at ``t + i T_s``, i = 1..k (mode 'hold', or fewer than two distinct times:
    the newest sample). E15, the project's reading: the prediction and the cost use the
    forecast clipped to ``bound = max(threshold, max |f| in the window)``; the force
    constraint (4.13) uses it clipped to the threshold (``f_con``), so that a forecast
    beyond the device's range cannot make the problem infeasible by itself.
    """
    finite = [
        (float(tj), [float(v) for v in fj])
        for tj, fj in zip(times, forces, strict=True)
        if math.isfinite(tj) and all(math.isfinite(v) for v in fj)
    ]
    bound = [float(v) for v in threshold]
    if not finite:
        zero = [[0.0, 0.0, 0.0] for _ in range(k)]
        return zero, [row[:] for row in zero], bound
    last = max(tj for tj, _ in finite)
    win = [(tj, fj) for tj, fj in finite if tj >= last - window_s]
    for _tj, fj in win:
        for a in range(3):
            bound[a] = max(bound[a], abs(fj[a]))
    newest = [fj for tj, fj in win if tj == last][-1]
    out = [newest[:] for _ in range(k)]
    tbar = math.fsum(tj for tj, _ in win) / len(win)
    spread = math.fsum((tj - tbar) ** 2 for tj, _ in win)
    if mode == "linear" and len(win) >= 2 and spread > 1e-12:
        for a in range(3):
            fbar = math.fsum(fj[a] for _, fj in win) / len(win)
            slope = math.fsum((tj - tbar) * (fj[a] - fbar) for tj, fj in win) / spread
            for i in range(k):
                out[i][a] = fbar + slope * (t_s + (i + 1) * step_s - tbar)
    f_hat = [[min(max(v, -b), b) for v, b in zip(row, bound, strict=True)] for row in out]
    f_con = [[min(max(v, -b), b) for v, b in zip(row, threshold, strict=True)] for row in f_hat]
    return f_hat, f_con, bound


# ------------------------------------------------------------------ prediction ----------


@dataclass(frozen=True)
class Prediction:
    """states (k + 1) x 6 (states[0] = x0); thetas (k,) frozen headings (E7);
    commands (k) x 3 c_d per step; felt (k) x 3 f_c per step (3.24)."""

    states: list[Vec]
    thetas: Vec
    commands: list[Vec]
    felt: list[Vec]


def predict(
    t: Teleop, step_s: float, x0: Sequence[float], f_hat: Sequence[Sequence[float]],
    z: Sequence[float],
) -> Prediction:  # fmt: skip
    """The k-step prediction (4.7)/(4.9) with (4.4), (4.14), E7, E18.

    ``X_i = Ad(theta_{i-1}) X_{i-1} + Bd(theta_{i-1}) [f_hat_i; c_d,i]`` with theta_{i-1}
    the predicted heading at the start of step i, ``c_d,i = J_s(theta_{i-1}) S z_i`` and
    ``f_c,i = a^-1 P_uxx^+ P_uxc c_d,i`` at that heading.
    """
    states = [[float(v) for v in x0]]
    thetas, cmds, felt = [], [], []
    for i in range(len(f_hat)):
        x = states[-1]
        th = x[2]
        cd = command(t, th, float(z[2 * i]), float(z[2 * i + 1]))
        A, B = continuous_matrices(t, th)
        Ad, Bd = zoh(A, B, step_s)
        u = [float(v) for v in f_hat[i]] + cd
        states.append([a + b for a, b in zip(matvec(Ad, x), matvec(Bd, u), strict=True)])
        thetas.append(th)
        cmds.append(cd)
        felt.append(matvec(felt_matrix(t, th), cd))
    return Prediction(states=states, thetas=thetas, commands=cmds, felt=felt)


# ------------------------------------------------------------------ cost (4.19)-(4.21) --


def smooth_norm(f: Sequence[float], eps: float) -> float:
    """``sqrt(|f|^2 + eps^2)``: the norm of (4.20) made smooth at f = 0 (E14)."""
    return math.sqrt(dot(f, f) + eps * eps)


def step_cost(f_c: Sequence[float], f_hat: Sequence[float], m: Mpc) -> float:
    """One term of (4.21): ``f_c^T Q f_c - lambda cos nu`` with (4.20) and E14.

    ``cos nu = f_c . f_hat / ((sqrt(|f_c|^2 + eps^2) + eps) (|f_hat| + eps))``.
    """
    quad = math.fsum(q * v * v for q, v in zip(m.Q, f_c, strict=True))
    den = (smooth_norm(f_c, m.eps) + m.eps) * (math.sqrt(dot(f_hat, f_hat)) + m.eps)
    cos_nu = dot(f_c, f_hat) / den
    return quad - m.lam * cos_nu


def cost(pred: Prediction, f_hat: Sequence[Sequence[float]], m: Mpc) -> float:
    """H of (4.21): ``sum_i w(i) [f_c,i^T Q f_c,i - lambda cos nu_i]``; E14."""
    return math.fsum(
        w * step_cost(fc, fh, m) for w, fc, fh in zip(m.weights, pred.felt, f_hat, strict=True)
    )


# ------------------------------------------------------------------ hard constraints ----


def hard(pred: Prediction, f_con: Sequence[Sequence[float]], m: Mpc) -> Vec:
    """(4.11)-(4.13), E5, E6, normalised by their thresholds, ``g <= 0`` when met: (9k,).

    Per step, at the predicted state at its end: ``|v_xy|^2 / TV^2 - 1``,
    ``+-theta_dot / RV - 1``, ``+-(f_con + f_c) / F - 1`` elementwise (E6, E15).
    """
    out: Vec = []
    for i, fc in enumerate(pred.felt):
        x = pred.states[i + 1]
        out.append((x[3] ** 2 + x[4] ** 2) / m.speed**2 - 1.0)
        out += [x[5] / m.turn - 1.0, -x[5] / m.turn - 1.0]
        tot = [(f_con[i][a] + fc[a]) / m.force[a] for a in range(3)]
        out += [v - 1.0 for v in tot] + [-v - 1.0 for v in tot]
    return out


# ------------------------------------------------------------------ collision -----------


def point_distance(p: Sequence[float], o: Sequence[float]) -> float:
    """The Euclidean distance of (4.18)."""
    return math.hypot(p[0] - o[0], p[1] - o[1])


def segment_parameter(p: Sequence[float], s: Sequence[float]) -> float:
    """r of (5.12), Appendix A in the dot-product form of E10: 1 at P1 = LE, 0 at P2 = RE."""
    ux, uy = s[0] - s[2], s[1] - s[3]
    return ((p[0] - s[2]) * ux + (p[1] - s[3]) * uy) / (ux * ux + uy * uy)


def _degenerate(s: Sequence[float]) -> bool:
    """A zero-length segment (E10's guard): a point."""
    return (s[0] - s[2]) ** 2 + (s[1] - s[3]) ** 2 <= 1e-18


def segment_distance_exact(p: Sequence[float], s: Sequence[float]) -> float:
    """The exact point-segment distance (5.13)-(5.17): r clamped to [0, 1] (E10, E17)."""
    if _degenerate(s):
        return point_distance(p, s[2:])
    r = min(1.0, max(0.0, segment_parameter(p, s)))
    return math.hypot(p[0] - (s[2] + r * (s[0] - s[2])), p[1] - (s[3] + r * (s[1] - s[3])))


def smooth_step(x: float) -> float:
    """``u_hat(x) = 0.5 + atan(100 x) / pi`` (5.19)."""
    return 0.5 + math.atan(SHARPNESS * x) / math.pi


def segment_distance_blend(p: Sequence[float], s: Sequence[float]) -> float:
    """The thesis's smoothed distance (5.18) with (5.15)-(5.17), (5.19); E9, E10, E17.

    ``d = d1 u(r - 1) + d2 u(-r) + dn (u(r) - u(r - 1))``: d1 to LE (5.15), d2 to RE
    (5.16), dn to the line ``a x + b y + c = 0`` with ``a = LE_y - RE_y``,
    ``b = RE_x - LE_x``, ``c = RE_y LE_x - LE_y RE_x`` (5.17), E9; r of E10.
    """
    if _degenerate(s):
        return point_distance(p, s[2:])
    le, re = s[:2], s[2:]
    d1, d2 = point_distance(p, le), point_distance(p, re)
    a, b = le[1] - re[1], re[0] - le[0]
    c = re[1] * le[0] - le[1] * re[0]
    dn = abs(a * p[0] + b * p[1] + c) / math.sqrt(a * a + b * b)
    r = segment_parameter(p, s)
    return (
        d1 * smooth_step(r - 1.0)
        + d2 * smooth_step(-r)
        + dn * (smooth_step(r) - smooth_step(r - 1.0))
    )


def distance(p: Sequence[float], o: Sequence[float], kind: str, how: str) -> float:
    """d of (4.18) (kind 'points') or of (5.18) (kind 'segments', 'exact' or 'thesis')."""
    if kind == "points":
        return point_distance(p, o)
    return segment_distance_blend(p, o) if how == "thesis" else segment_distance_exact(p, o)


def collision(
    pred: Prediction, obstacles: Iterable[Sequence[float]], kind: str, m: Mpc
) -> list[Vec]:
    """``r - d(p_i, o_j)`` for every step i (rows) and obstacle j (columns): (4.18), (5.18), E8.

    ``r - d <= 0`` is the constraint; the soft form of E16 allows a slack s_i per step.
    """
    obst = [list(o) for o in obstacles]
    return [[m.radius - distance(x[:2], o, kind, m.distance) for o in obst]
            for x in pred.states[1:]]  # fmt: skip


def clearance_violation(col: list[Vec]) -> Vec:
    """``max_j (r - d_ij)`` per step (-inf without obstacles): the least slack s_i of E16."""
    return [max(row) if row else -math.inf for row in col]


def objective(h_cost: float, hard_rows: Vec, col: list[Vec], m: Mpc) -> float:
    """The penalised objective of the soft problem (E16).

    ``H + rho_col sum_i max(0, max_j (r - d_ij)) + rho_hard max(0, max hard)``: H for a plan
    that meets every constraint, the cost plus heavy penalties otherwise.
    """
    soft = math.fsum(max(0.0, v) for v in clearance_violation(col))
    worst = max([0.0, *hard_rows])
    return h_cost + m.rho_col * soft + m.rho_hard * worst


# ------------------------------------------------------------------ all of it -----------


@dataclass(frozen=True)
class Evaluation:
    """Everything about one plan: the prediction, H, the hard rows, the collision values
    (per step, per obstacle), their per-step maxima and the penalised objective."""

    pred: Prediction
    cost: float
    hard: Vec
    collision: list[Vec]
    clearance: Vec
    objective: float


def evaluate(
    t: Teleop, m: Mpc, x0: Sequence[float], f_hat: Sequence[Sequence[float]],
    f_con: Sequence[Sequence[float]], obstacles: Iterable[Sequence[float]], kind: str,
    z: Sequence[float],
) -> Evaluation:  # fmt: skip
    """The problem (4.23) (kind 'points') or (5.18) (kind 'segments') at plan z."""
    pred = predict(t, m.step_s, x0, f_hat, z)
    h = cost(pred, f_hat, m)
    g = hard(pred, f_con, m)
    col = collision(pred, obstacles, kind, m)
    clear = clearance_violation(col)
    return Evaluation(
        pred=pred, cost=h, hard=g, collision=col, clearance=clear, objective=objective(h, g, col, m)
    )
