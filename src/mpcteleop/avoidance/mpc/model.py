"""Closed-loop model of the mixed teleoperation system for the MPC, (4.3)-(4.5), (4.14).

State ``X = [x, y, theta, x_dot, y_dot, theta_dot]`` (world frame, SI), input
``U = [f_m; c_d]`` (4.3). The decision variable of step i is ``z_i = (z_f [N], z_tau [N m])``,
the felt force (3.24) in the robot frame: the command is ``c_d = R(theta) cd_map z_i`` and
the force the operator feels ``f_c = a^-1 R(theta) ff_map z_i``, with theta the predicted
heading at the start of the step (E18: c_d has only two effective components). With the
thesis weights (W_xc = I, a and Omega isotropic in x, y) this is ``f_c = J_s(theta) z_i``.

Rotation shortcut: when the x and y entries of a and Omega are equal (Table 6.1),
``A(theta) = T A(0) T^T`` with T the block rotation about z, so
``expm(A(theta) T_s) = T expm(A(0) T_s) T^T`` and one exponential at theta = 0 serves every
step; otherwise each step falls back to scipy's expm (and its Frechet derivative).
The heading subsystem (theta, theta_dot) does not depend on theta, so the predicted headings
are affine in the torque decisions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm, expm_frechet

from ..._jit import jit
from ...geometry import FloatArray, robot_to_world
from ...params import TeleopParams
from ...teleop import felt_velocity, projections, robot_jacobian
from ._data import ModelArrays

__all__ = [
    "ClosedLoopModel",
    "Rollout",
    "build_model",
    "continuous_matrices",
    "discretise",
    "fill_general_matrices",
    "rollout",
    "step_matrices",
]

_GEN = np.zeros((6, 6))  # generator of the block rotation T(theta): dT/dtheta = T G
_GEN[0, 1], _GEN[1, 0], _GEN[3, 4], _GEN[4, 3] = -1.0, 1.0, -1.0, 1.0


def continuous_matrices(teleop: TeleopParams, theta: float) -> tuple[FloatArray, FloatArray]:
    """A(theta), B(theta) of the closed-loop model, (4.4) [thesis]; see E2, E4.

    ``A = [[0, I], [0, C (P_uxx (I - Omega) - I)]]``, ``B = [[0, 0], [C P_uxx a, C P_uxc]]``
    with k_h = 1 and P_uxx, P_uxc from the general definitions (3.16)-(3.18) (E2).

    Returns
    -------
    A : (6, 6) [1/s]
    B : (6, 6), columns for ``[f_m (N, N, N m); c_d (m/s, m/s, rad/s)]``
    """
    J = robot_jacobian(theta)
    proj = projections(J, J, teleop.w_x, teleop.w_c)
    C = teleop.cutoff_rad_s
    a = np.diag(teleop.admittance)
    om = np.diag(teleop.omega)
    A = np.zeros((6, 6))
    A[:3, 3:] = np.eye(3)
    A[3:, 3:] = C * (proj.uxx @ (np.eye(3) - om) - np.eye(3))
    B = np.zeros((6, 6))
    B[3:, :3] = C * teleop.k_h * proj.uxx @ a
    B[3:, 3:] = C * proj.uxc
    return A, B


def discretise(A: FloatArray, B: FloatArray, step_s: float) -> tuple[FloatArray, FloatArray]:
    """Zero-order hold (4.14) [thesis] by one exponential of ``[[A, B], [0, 0]] T_s``; see E7.

    A is singular and C T_s = 20 pi is stiff, so A is never inverted.

    Returns
    -------
    Ad : (n, n) ``expm(A T_s)``
    Bd : (n, m) ``int_0^T_s expm(A s) ds B``
    """
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = expm(M * step_s)
    return np.ascontiguousarray(E[:n, :n]), np.ascontiguousarray(E[:n, n:])


@dataclass(frozen=True, slots=True)
class ClosedLoopModel:
    """Constants of the discretised model (4.14) for one parameter set.

    Attributes
    ----------
    teleop : the controller parameters the model is built from
    step_s : T_s [s]
    arrays : the matrices the kernels read (:class:`._data.ModelArrays`); ``gen`` holds
        ``P_uxx(0), P_uxc(0)`` (row-major), a, Omega, C, k_h, T_s for
        :func:`fill_general_matrices`
    isotropic : whether the rotation shortcut is exact
    """

    teleop: TeleopParams
    step_s: float
    arrays: ModelArrays
    isotropic: bool


def build_model(teleop: TeleopParams, step_s: float) -> ClosedLoopModel:
    """Precompute the model (4.3)-(4.5), (4.14) at theta = 0; see E2, E3, E4, E7, E18.

    The scaling of z makes each column of ``a^-1 ff_map`` a unit vector at theta = 0, so z
    is the felt force in the robot frame (N forward, N m torque) when a_x = a_y; with
    a_x != a_y the felt force per unit of z_f varies with the heading (0.5 at pi/2 for
    a = (0.1, 0.2)), and the cost and bounds use the true f_c.

    The step indexing of (4.7), which as printed starts from an undefined X(t + T_s), is
    read as (4.25) and the cost's labels use it: the forecast f_hat(t + i T_s) acts over
    [t + (i - 1) T_s, t + i T_s], with theta taken at the start of that step.
    """
    A0, B0 = continuous_matrices(teleop, 0.0)
    Ad0, Bd0 = discretise(A0, B0, step_s)
    J0 = robot_jacobian(0.0)
    proj0 = projections(J0, J0, teleop.w_x, teleop.w_c)
    a_inv = 1.0 / np.asarray(teleop.admittance, dtype=float)
    felt = np.column_stack([  # (3.24) per unit (v, omega) at theta = 0, E3
        felt_velocity(J0, J0, teleop.w_x, teleop.w_c, proj0.pinv, np.ascontiguousarray(col))
        for col in J0.T
    ])  # fmt: skip
    scale = 1.0 / np.linalg.norm(a_inv[:, None] * felt, axis=0)
    a, om = teleop.admittance, teleop.omega
    iso = math.isclose(a[0], a[1], rel_tol=1e-12) and math.isclose(om[0], om[1], rel_tol=1e-12)
    scalars = [teleop.cutoff_rad_s, teleop.k_h, step_s]
    return ClosedLoopModel(
        teleop=teleop,
        step_s=step_s,
        arrays=ModelArrays(
            Ad0=Ad0,
            Bd0=Bd0,
            KA=_GEN @ Ad0 - Ad0 @ _GEN,
            KB=_GEN @ Bd0 - Bd0 @ _GEN,
            cd_map=np.ascontiguousarray(J0 * scale[None, :]),
            ff_map=np.ascontiguousarray(felt * scale[None, :]),
            a_inv=a_inv,
            gen=np.concatenate([proj0.uxx.ravel(), proj0.uxc.ravel(), a, om, scalars]),
        ),
        isotropic=iso,
    )


@jit
def _theta_sequence(
    x0: FloatArray,
    fhat: FloatArray,
    z: FloatArray,
    Ad0: FloatArray,
    Bd0: FloatArray,
    cd_map: FloatArray,
    out: FloatArray,
) -> None:
    """Headings at the start of each step, from the theta-independent heading rows of (4.14).

    out : (k,) heading before step i [rad]; out[0] = x0[2].
    """
    th, thd = x0[2], x0[5]
    for i in range(fhat.shape[0]):
        out[i] = th
        c_th = cd_map[2, 0] * z[2 * i] + cd_map[2, 1] * z[2 * i + 1]
        th_new = Ad0[2, 2] * th + Ad0[2, 5] * thd + Bd0[2, 2] * fhat[i, 2] + Bd0[2, 5] * c_th
        thd = Ad0[5, 2] * th + Ad0[5, 5] * thd + Bd0[5, 2] * fhat[i, 2] + Bd0[5, 5] * c_th
        th = th_new


@jit
def _sandwich(M0: FloatArray, c: float, s: float, out: FloatArray) -> None:
    """``out = T M0 T^T`` for the block rotation T = diag(R, R), R about z by (c, s)."""
    for i in range(6):
        for j in range(6):
            out[i, j] = M0[i, j]
    for p in range(0, 6, 3):
        for j in range(6):  # rows: R out
            out[p, j], out[p + 1, j] = robot_to_world(c, s, out[p, j], out[p + 1, j])
        for j in range(6):  # columns: out R^T
            out[j, p], out[j, p + 1] = robot_to_world(c, s, out[j, p], out[j, p + 1])


@jit
def _rotated_matrices(
    thetas: FloatArray,
    Ad0: FloatArray,
    Bd0: FloatArray,
    KA: FloatArray,
    KB: FloatArray,
    Ads: FloatArray,
    Bds: FloatArray,
    dAds: FloatArray,
    dBds: FloatArray,
) -> None:
    """Per-step ZOH matrices by the rotation shortcut, (4.14) [thesis]; see E7.

    ``Ad(theta) = T Ad0 T^T``, ``dAd/dtheta = T (G Ad0 - Ad0 G) T^T`` (same for Bd).
    """
    for i in range(thetas.shape[0]):
        c, s = math.cos(thetas[i]), math.sin(thetas[i])
        _sandwich(Ad0, c, s, Ads[i])
        _sandwich(Bd0, c, s, Bds[i])
        _sandwich(KA, c, s, dAds[i])
        _sandwich(KB, c, s, dBds[i])


def fill_general_matrices(
    thetas: FloatArray, gen: FloatArray, Ads: FloatArray, Bds: FloatArray, dAds: FloatArray,
    dBds: FloatArray,
) -> None:  # fmt: skip
    """Per-step ZOH matrices (4.14) and d/dtheta by scipy, for any a, Omega; E2, E4, E7.

    ``P_uxx(theta) = R P_uxx(0) R^T`` (also P_uxc) for the robot (3.26) and any W_xc, so
    ``dP/dtheta = g P - P g``; the derivative of the exponential of the augmented matrix is
    its Frechet derivative. Called directly, or from compiled code through numba's objmode.
    """
    Pxx0, Pxc0 = gen[:9].reshape(3, 3), gen[9:18].reshape(3, 3)
    a, om = np.diag(gen[18:21]), np.diag(1.0 - gen[21:24])
    C, k_h, step_s = float(gen[24]), float(gen[25]), float(gen[26])
    g = _GEN[:3, :3]
    for i, th in enumerate(np.asarray(thetas, dtype=float)):
        c, s = math.cos(th), math.sin(th)
        R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        Pxx, Pxc = R @ Pxx0 @ R.T, R @ Pxc0 @ R.T
        M, dM = np.zeros((12, 12)), np.zeros((12, 12))
        M[:3, 3:6] = np.eye(3)
        M[3:6, 3:6] = C * (Pxx @ om - np.eye(3))
        M[3:6, 6:9], M[3:6, 9:12] = C * k_h * Pxx @ a, C * Pxc
        dM[3:6, 3:6] = C * (g @ Pxx - Pxx @ g) @ om
        dM[3:6, 6:9], dM[3:6, 9:12] = C * k_h * (g @ Pxx - Pxx @ g) @ a, C * (g @ Pxc - Pxc @ g)
        E, dE = expm_frechet(M * step_s, dM * step_s)
        Ads[i], Bds[i], dAds[i], dBds[i] = E[:6, :6], E[:6, 6:], dE[:6, :6], dE[:6, 6:]


def step_matrices(
    model: ClosedLoopModel, thetas: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """ZOH matrices (4.14) and their theta-derivatives for each step's frozen heading; E7.

    Parameters
    ----------
    thetas : (k,) heading at the start of each step [rad]

    Returns
    -------
    Ads, Bds, dAds, dBds : (k, 6, 6) each; by the rotation shortcut when the model is
    isotropic, else by scipy (:func:`fill_general_matrices`).
    """
    k = thetas.shape[0]
    Ads, Bds, dAds, dBds = (np.empty((k, 6, 6)) for _ in range(4))
    th = np.ascontiguousarray(thetas, dtype=float)
    m = model.arrays
    if model.isotropic:
        _rotated_matrices(th, m.Ad0, m.Bd0, m.KA, m.KB, Ads, Bds, dAds, dBds)
    else:
        fill_general_matrices(th, m.gen, Ads, Bds, dAds, dBds)
    return Ads, Bds, dAds, dBds


@jit
def _rollout_kernel(
    x0: FloatArray,
    fhat: FloatArray,
    z: FloatArray,
    Ads: FloatArray,
    Bds: FloatArray,
    dAds: FloatArray,
    dBds: FloatArray,
    cd_map: FloatArray,
    states: FloatArray,
    jac: FloatArray,
    with_jac: bool,
) -> None:
    """k-step prediction (4.7) with theta frozen per step, and its exact Jacobian; E7, E18.

    ``X_i = Ad_i X_{i-1} + Bd_i [f_hat_i; R(theta_{i-1}) cd_map z_i]``. The Jacobian follows
    ``dX_i = Ad_i dX_{i-1} + (dAd_i X_{i-1} + dBd_i U_i + Bd_i^c R g cd_map z_i) dtheta_{i-1}
    + Bd_i^c R cd_map dz_i``, theta_{i-1} = X_{i-1}[2].

    states : (k + 1, 6) output, states[0] = x0; jac : (k + 1, 6, 2k) output d states / d z.
    """
    k = fhat.shape[0]
    for r in range(6):
        states[0, r] = x0[r]
    if with_jac:
        jac[:, :, :] = 0.0
    U = np.empty(6)
    dU = np.zeros(6)
    w = np.empty(6)
    for i in range(k):
        th = states[i, 2]
        c, s = math.cos(th), math.sin(th)
        b0 = cd_map[0, 0] * z[2 * i] + cd_map[0, 1] * z[2 * i + 1]
        b1 = cd_map[1, 0] * z[2 * i] + cd_map[1, 1] * z[2 * i + 1]
        U[0], U[1], U[2] = fhat[i, 0], fhat[i, 1], fhat[i, 2]
        U[3], U[4] = robot_to_world(c, s, b0, b1)
        U[5] = cd_map[2, 0] * z[2 * i] + cd_map[2, 1] * z[2 * i + 1]
        Ad, Bd = Ads[i], Bds[i]
        for r in range(6):
            acc = 0.0
            for j in range(6):
                acc += Ad[r, j] * states[i, j] + Bd[r, j] * U[j]
            states[i + 1, r] = acc
        if not with_jac:
            continue
        dU[3], dU[4] = -U[4], U[3]  # d/dtheta of R b
        for r in range(6):
            acc = 0.0
            for j in range(6):
                acc += dAds[i, r, j] * states[i, j] + dBds[i, r, j] * U[j] + Bd[r, j] * dU[j]
            w[r] = acc
        for q in range(2 * i):  # causality: d X_i / d z_q = 0 for q >= 2i (jac is zeroed)
            dth = jac[i, 2, q]
            for r in range(6):
                acc = w[r] * dth
                for j in range(6):
                    acc += Ad[r, j] * jac[i, j, q]
                jac[i + 1, r, q] = acc
        for col in range(2):
            e3, e4 = robot_to_world(c, s, cd_map[0, col], cd_map[1, col])
            e5 = cd_map[2, col]
            for r in range(6):
                jac[i + 1, r, 2 * i + col] += Bd[r, 3] * e3 + Bd[r, 4] * e4 + Bd[r, 5] * e5


@dataclass(frozen=True, slots=True)
class Rollout:
    """A k-step prediction: states (k + 1, 6), jacobian (k + 1, 6, 2k) or None, headings (k,)."""

    states: FloatArray
    jacobian: FloatArray | None
    thetas: FloatArray


def rollout(
    model: ClosedLoopModel,
    x0: FloatArray,
    f_hat: FloatArray,
    z: FloatArray,
    *,
    with_jacobian: bool = True,
) -> Rollout:
    """Predict the k steps (4.7) for the plan z, with d states / d z; see E7, E18.

    Parameters
    ----------
    x0 : (6,) ``[X_s; X_s_dot]`` now
    f_hat : (k, 3) forecast operator forces for each step [N, N, N m]
    z : (2k,) the plan, ``(z_f, z_tau)`` per step (robot-frame felt force)
    """
    x0 = np.ascontiguousarray(x0, dtype=float)
    f_hat = np.ascontiguousarray(f_hat, dtype=float)
    z = np.ascontiguousarray(z, dtype=float)
    k = f_hat.shape[0]
    thetas = np.empty(k)
    m = model.arrays
    _theta_sequence(x0, f_hat, z, m.Ad0, m.Bd0, m.cd_map, thetas)
    Ads, Bds, dAds, dBds = step_matrices(model, thetas)
    states = np.empty((k + 1, 6))
    jac = np.empty((k + 1, 6, 2 * k)) if with_jacobian else np.empty((1, 1, 1))
    _rollout_kernel(x0, f_hat, z, Ads, Bds, dAds, dBds, m.cd_map, states, jac, with_jacobian)
    return Rollout(states=states, jacobian=jac if with_jacobian else None, thetas=thetas)
