"""Compiled kernels of the MPC problem (4.23): prediction, felt force, cost, speed and force
constraints, the l1 merit and the starting plans. See :mod:`.problem` for the definitions.

Scalar loops throughout: numba compiles array expressions and slicing slowly. _LITERALS:
compiled callers pass flags computed at run time, never literal True/False/ints, because
numba compiles a separate specialisation of the callee (and its callees) per literal value.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ..._jit import jit
from ...geometry import FloatArray, robot_to_world
from ._collision import _collision
from ._data import ModelArrays, ProblemArrays, Workspace
from .model import _rollout_kernel, _rotated_matrices, _theta_sequence, fill_general_matrices

__all__ = ["N_HARD", "Pair"]

N_HARD = 9  # hard rows per step: speed, +-turn rate, +-force (3 axes)
Pair = tuple[float, float]


@jit
def _predict(
    z: FloatArray, mdl: ModelArrays, pb: ProblemArrays, ws: Workspace, iso: bool, with_jac: bool
) -> None:
    """Headings, per-step ZOH matrices and rollout (4.7); E7.

    iso: the matrices by the rotation shortcut; else ws must hold them for z already
    (:func:`fill_matrices`).
    """
    Ad0, Bd0, KA, KB, cd_map = mdl.Ad0, mdl.Bd0, mdl.KA, mdl.KB, mdl.cd_map
    x0, fhat = pb.x0, pb.f_hat
    thetas, Ads, Bds, dAds, dBds, states, jac = ws
    _theta_sequence(x0, fhat, z, Ad0, Bd0, cd_map, thetas)
    if iso:
        _rotated_matrices(thetas, Ad0, Bd0, KA, KB, Ads, Bds, dAds, dBds)
    _rollout_kernel(x0, fhat, z, Ads, Bds, dAds, dBds, cd_map, states, jac, with_jac)


@jit
def _felt_map(
    c: float, s: float, ff: FloatArray, a_inv: FloatArray, K: FloatArray, d2f: FloatArray
) -> None:
    """The felt force (3.24), E3, per unit z at heading theta: ``a^-1 R(theta) ff`` into
    K[:, :2], and its derivative in theta ``a^-1 R'(theta) ff`` into d2f[:2, :2, 2] and
    d2f[:2, 2, :2] (c, s = cos theta, sin theta; ff the model's map at theta = 0, E18)."""
    for col in range(2):
        r0, r1 = robot_to_world(c, s, ff[0, col], ff[1, col])
        K[0, col] = a_inv[0] * r0
        K[1, col] = a_inv[1] * r1
        K[2, col] = a_inv[2] * ff[2, col]
        d2f[0, col, 2] = d2f[0, 2, col] = -a_inv[0] * r1
        d2f[1, col, 2] = d2f[1, 2, col] = a_inv[1] * r0


@jit
def _felt(
    z: FloatArray,
    i: int,
    th: float,
    ff: FloatArray,
    a_inv: FloatArray,
    f: FloatArray,
    dfdu: FloatArray,
    d2f: FloatArray,
) -> None:
    """Felt force (3.24), E3, of step i and its derivatives in u = (z_f, z_tau, theta).

    f (3,); dfdu (3, 3) df/du; d2f (3, 3, 3) d2f_a / du_b du_c. With Rb = R(theta) ff z_i,
    ``f = a^-1 Rb``, ``df/dtheta = a^-1 (-Rb_y, Rb_x, 0)``.
    """
    c, s = math.cos(th), math.sin(th)
    for a in range(3):
        for b in range(3):
            for e in range(3):
                d2f[a, b, e] = 0.0
    _felt_map(c, s, ff, a_inv, dfdu, d2f)
    b0 = ff[0, 0] * z[2 * i] + ff[0, 1] * z[2 * i + 1]
    b1 = ff[1, 0] * z[2 * i] + ff[1, 1] * z[2 * i + 1]
    b2 = ff[2, 0] * z[2 * i] + ff[2, 1] * z[2 * i + 1]
    rb0, rb1 = robot_to_world(c, s, b0, b1)
    f[0], f[1], f[2] = a_inv[0] * rb0, a_inv[1] * rb1, a_inv[2] * b2
    dfdu[0, 2], dfdu[1, 2], dfdu[2, 2] = -a_inv[0] * rb1, a_inv[1] * rb0, 0.0
    d2f[0, 2, 2], d2f[1, 2, 2] = -a_inv[0] * rb0, -a_inv[1] * rb1


@jit
def _cost(
    z: FloatArray,
    mdl: ModelArrays,
    pb: ProblemArrays,
    ws: Workspace,
    grad: FloatArray,
    hblk: FloatArray,
    with_derivs: bool,
) -> float:
    """Interference cost (4.21), smooth at f_c = 0 (E14); gradient and exact 3x3 blocks.

    hblk : (k, 3, 3) Hessian of step i's term in ``(z_f,i, z_tau,i, theta_i)``; theta_i is
    affine in z with gradient ``jac[i, 2]``, so the full Hessian is ``sum L_i^T hblk_i L_i``.
    """
    ff, a_inv = mdl.ff_map, mdl.a_inv
    fhat, w, Q = pb.f_hat, pb.w, pb.Q
    thetas, jac = ws.thetas, ws.jac
    lam, eps = pb.prm.lam, pb.prm.eps
    n = z.shape[0]
    for q in range(n):
        grad[q] = 0.0
    f, gh = np.empty(3), np.empty(3)
    dfdu, Hh, d2f = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3, 3))
    total = 0.0
    for i in range(fhat.shape[0]):
        _felt(z, i, thetas[i], ff, a_inv, f, dfdu, d2f)
        fh = fhat[i]
        lamp = lam / (math.sqrt(fh[0] ** 2 + fh[1] ** 2 + fh[2] ** 2) + eps)
        q = f[0] * fh[0] + f[1] * fh[1] + f[2] * fh[2]
        sn = math.sqrt(f[0] ** 2 + f[1] ** 2 + f[2] ** 2 + eps * eps)
        D = sn + eps
        total += w[i] * (Q[0] * f[0] ** 2 + Q[1] * f[1] ** 2 + Q[2] * f[2] ** 2 - lamp * q / D)
        if not with_derivs:
            continue
        for a in range(3):  # gradient and Hessian of the cost in f
            gh[a] = 2.0 * Q[a] * f[a] - lamp * (fh[a] / D - q * f[a] / (sn * D * D))
            for b in range(3):
                t = -(fh[a] * f[b] + f[a] * fh[b]) / (sn * D * D)
                t += q * (D + 2.0 * sn) * f[a] * f[b] / (sn**3 * D**3)
                if a == b:
                    t -= q / (sn * D * D)
                Hh[a, b] = (2.0 * Q[a] if a == b else 0.0) - lamp * t
        for a in range(3):  # chain rule to u = (z_f, z_tau, theta)
            ga = 0.0
            for j in range(3):
                ga += dfdu[j, a] * gh[j]
            if a < 2:
                grad[2 * i + a] += w[i] * ga
            else:
                for q2 in range(2 * i):  # theta_i depends on the steps before i only
                    grad[q2] += w[i] * ga * jac[i, 2, q2]
            for b in range(3):
                acc = 0.0
                for j in range(3):
                    acc += gh[j] * d2f[j, a, b]
                    for e in range(3):
                        acc += dfdu[j, a] * Hh[j, e] * dfdu[e, b]
                hblk[i, a, b] = w[i] * acc
    return total


@jit
def _hard(
    z: FloatArray,
    mdl: ModelArrays,
    pb: ProblemArrays,
    ws: Workspace,
    vals: FloatArray,
    rows: FloatArray,
    with_rows: bool,
) -> None:
    """Speed (4.11), turn-rate (4.12) and force (4.13) constraints, normalised; E5, E6.

    vals : (9k,) ``g <= 0`` per step: |v|^2/TV^2 - 1, +-theta_dot/RV - 1, +-(f_con+f_c)/F - 1
    with f_con the forecast clipped to F (E15).
    rows : (9k, 2k) their gradients.
    """
    ff, a_inv = mdl.ff_map, mdl.a_inv
    fcon, F = pb.f_con, pb.F  # the forecast clipped to F (E15)
    thetas, states, jac = ws.thetas, ws.states, ws.jac
    tv, rv = pb.prm.TV, pb.prm.RV
    n = z.shape[0]
    f, dfdu, d2f = np.empty(3), np.empty((3, 3)), np.empty((3, 3, 3))
    for i in range(fcon.shape[0]):
        x, b = states[i + 1], N_HARD * i
        vals[b] = (x[3] ** 2 + x[4] ** 2) / (tv * tv) - 1.0
        vals[b + 1], vals[b + 2] = x[5] / rv - 1.0, -x[5] / rv - 1.0
        _felt(z, i, thetas[i], ff, a_inv, f, dfdu, d2f)
        for a in range(3):
            tot = (fcon[i, a] + f[a]) / F[a]
            vals[b + 3 + a], vals[b + 6 + a] = tot - 1.0, -tot - 1.0
        if not with_rows:
            continue
        for q in range(n):
            rows[b, q] = 2.0 * (x[3] * jac[i + 1, 3, q] + x[4] * jac[i + 1, 4, q]) / (tv * tv)
            rows[b + 1, q] = jac[i + 1, 5, q] / rv
            rows[b + 2, q] = -rows[b + 1, q]
            for a in range(3):
                g = dfdu[a, 2] / F[a] * jac[i, 2, q]
                if q == 2 * i:
                    g += dfdu[a, 0] / F[a]
                elif q == 2 * i + 1:
                    g += dfdu[a, 1] / F[a]
                rows[b + 3 + a, q] = g
                rows[b + 6 + a, q] = -g


@jit
def _merit(
    z: FloatArray, mdl: ModelArrays, pb: ProblemArrays, ws: Workspace, iso: bool,
    hard_vals: FloatArray, maxviol: FloatArray, tol_col: float, tol_hard: float,
) -> Pair:  # fmt: skip
    """l1 merit and H: ``H + rho_col sum_i max(0, viol_i - tol_col)
    + rho_hard max(0, hard - tol_hard)`` (E16); the tolerances are 0 for the objective,
    a dead zone below the solver's tolerances in its line search."""
    # False and 1 computed at run time: literals would compile other callees (_LITERALS)
    no, one = z.shape[0] < 0, min(z.shape[0], 1)
    _predict(z, mdl, pb, ws, iso, no)
    prm = pb.prm
    grad, hblk, dummy = np.empty(z.shape[0]), np.empty((1, 3, 3)), np.empty((1, 1))
    cost = _cost(z, mdl, pb, ws, grad, hblk, no)
    _hard(z, mdl, pb, ws, hard_vals, dummy, no)
    idx = np.empty(1, np.int64)
    _collision(pb, ws, one, 0.0, hard_vals, dummy, idx, idx, maxviol, no)
    soft, worst = 0.0, 0.0
    for i in range(maxviol.shape[0]):
        soft += max(0.0, maxviol[i] - tol_col)
    for r in range(hard_vals.shape[0]):
        worst = max(worst, hard_vals[r] - tol_hard)
    return cost + prm.rho_col * soft + prm.rho_hard * worst, cost


@jit
def fill_general(z: FloatArray, mdl: ModelArrays, pb: ProblemArrays, ws: Workspace) -> None:
    """Headings and scipy ZOH matrices of plan z into ws from compiled code (objmode); E7."""
    _theta_sequence(pb.x0, pb.f_hat, z, mdl.Ad0, mdl.Bd0, mdl.cd_map, ws.thetas)
    thetas, gen = ws.thetas, mdl.gen  # objmode takes arrays, not the tuples
    Ads, Bds, dAds, dBds = ws.Ads, ws.Bds, ws.Ads_dtheta, ws.Bds_dtheta
    with numba.objmode():
        fill_general_matrices(thetas, gen, Ads, Bds, dAds, dBds)


@jit
def _starts(mdl: ModelArrays, pb: ProblemArrays, zf: FloatArray, zb: FloatArray) -> None:
    """The free-space plan (E14) into zf and the brake plan into zb (see the wrappers)."""
    x0, fhat, Q, F, prm, fcon = pb.x0, pb.f_hat, pb.Q, pb.F, pb.prm, pb.f_con
    ff, a_inv, k = mdl.ff_map, mdl.a_inv, fhat.shape[0]
    thetas = np.empty(k)
    for q in range(2 * k):
        zf[q], zb[q] = 0.0, 0.0
    _theta_sequence(x0, fhat, zf, mdl.Ad0, mdl.Bd0, mdl.cd_map, thetas)
    K, d2f = np.empty((3, 2)), np.empty((3, 3, 3))
    for i in range(k):
        for brake in range(2):
            th = x0[2] if brake == 1 else thetas[i]
            _felt_map(math.cos(th), math.sin(th), ff, a_inv, K, d2f)  # f_c per unit z
            fh = fhat[i]
            nf = math.sqrt(fh[0] ** 2 + fh[1] ** 2 + fh[2] ** 2)
            for ncol in range(2, 0, -1):  # the whole range, else the torque alone
                y0, y1 = 0.0, 0.0
                g00 = K[0, 0] ** 2 + K[1, 0] ** 2 + K[2, 0] ** 2
                g11 = K[0, 1] ** 2 + K[1, 1] ** 2 + K[2, 1] ** 2
                g01 = K[0, 0] * K[0, 1] + K[1, 0] * K[1, 1] + K[2, 0] * K[2, 1]
                r0 = K[0, 0] * fh[0] + K[1, 0] * fh[1] + K[2, 0] * fh[2]
                r1 = K[0, 1] * fh[0] + K[1, 1] * fh[1] + K[2, 1] * fh[2]
                det = g00 * g11 - g01 * g01
                if ncol == 2 and det > 1e-12 * g00 * g11:
                    y0, y1 = (g11 * r0 - g01 * r1) / det, (g00 * r1 - g01 * r0) / det
                elif g11 > 0.0:
                    y1 = r1 / g11
                if brake == 1:  # cancel the forecast's share of the command
                    zb[2 * i], zb[2 * i + 1] = -y0, -y1
                    break
                fd = np.empty(3)
                for a in range(3):
                    fd[a] = K[a, 0] * y0 + K[a, 1] * y1
                nd = math.sqrt(fd[0] ** 2 + fd[1] ** 2 + fd[2] ** 2)
                if nd <= 1e-9 * max(nf, 1.0):
                    break
                qq = (Q[0] * fd[0] ** 2 + Q[1] * fd[1] ** 2 + Q[2] * fd[2] ** 2) / nd**2
                lam_eff = prm.lam * (nd / nf) * nf / (nf + prm.eps)
                scale = (lam_eff * prm.eps / (2.0 * qq)) ** (1.0 / 3.0) / nd
                ok = True
                for a in range(3):
                    ok = ok and abs(fcon[i, a] + fd[a] * scale) <= F[a]
                if ok:  # meets (4.13)
                    zf[2 * i], zf[2 * i + 1] = y0 * scale, y1 * scale
                    break
