"""The Malysz-Sirouspour mixed teleoperation controller, (3.13)-(3.21) and (3.24).

Kernels are pure functions; :class:`TeleopController` is the block holding the filter state
(3.15). Vectors are task-space ``(x, y, theta)``; diagonal gains come as 3-vectors.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ._jit import jit
from .geometry import FloatArray
from .params import TeleopParams


class Gains(NamedTuple):
    """The controller's diagonal gains of (3.13), (3.14), each (3,) over (x, y, theta).

    a : the admittance [(m/s)/N, (m/s)/N, (rad/s)/(N m)]; lam : Lambda, the position gain
    [1/s]; kp : k_p, the position scaling; omega : Omega; sigma : Sigma (Table 6.1)
    """

    a: FloatArray
    lam: FloatArray
    kp: FloatArray
    omega: FloatArray
    sigma: FloatArray


__all__ = [
    "Gains",
    "Projections",
    "TeleopController",
    "TeleopOutput",
    "TeleopState",
    "controller_tick",
    "felt_force",
    "felt_force_of_command",
    "felt_velocity",
    "filter_gain",
    "master_velocity_command",
    "new_output",
    "operator_force_for_command",
    "pantograph_jacobian",
    "projection_blocks",
    "projections",
    "robot_jacobian",
    "slave_velocity_command",
    "teleop_gains",
    "weighted_pinv",
]


@jit
def robot_jacobian(theta: float) -> FloatArray:
    """J_s = J_c of the differential-drive robot, (3.26): (3, 2), maps (v, omega) to X_s_dot."""
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, 0.0], [s, 0.0], [0.0, 1.0]])


@jit
def _matmul(A: FloatArray, B: FloatArray) -> FloatArray:
    """A @ B by loops: for the tiny matrices here a BLAS call costs more than the work."""
    n, k = A.shape
    m = B.shape[1]
    out = np.zeros((n, m))
    for i in range(n):
        for j in range(m):
            acc = 0.0
            for q in range(k):
                acc += A[i, q] * B[q, j]
            out[i, j] = acc
    return out


@jit
def _inverse(M: FloatArray) -> FloatArray:
    """Inverse of a small square matrix (closed form for 1x1 and 2x2)."""
    if M.shape[0] == 1:
        return np.array([[1.0 / M[0, 0]]])
    if M.shape[0] == 2:
        det = M[0, 0] * M[1, 1] - M[0, 1] * M[1, 0]
        return np.array([[M[1, 1] / det, -M[0, 1] / det], [-M[1, 0] / det, M[0, 0] / det]])
    return np.asarray(np.linalg.inv(M))


@jit
def weighted_pinv(J: FloatArray, weights: FloatArray) -> FloatArray:
    """Generalised pseudo-inverse ``(J^T W^2 J)^{-1} J^T W^2`` of (3.18).

    Parameters
    ----------
    J : (n, m) with full column rank
    weights : (n,) the diagonal of W^2 (w_x and w_c repeated as in (3.19))

    Returns
    -------
    (m, n)
    """
    jtw = np.ascontiguousarray(J.T) * weights
    return _matmul(_inverse(_matmul(jtw, J)), jtw)


@jit
def projection_blocks(
    J_s: FloatArray, J_c: FloatArray, w_x: float, w_c: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Blocks P_uxx, P_uxc of P_u = J_sc J_sc^dagger (3.16) and J_sc^dagger itself (3.18).

    Computed from the general definitions for any weights of W_xc (3.19), E2.

    Returns
    -------
    uxx : (3, 3); uxc : (3, 3); pinv : (n_s, 6)
    """
    n = J_s.shape[0]
    J_sc = np.vstack((J_s, J_c))
    weights = np.empty(J_sc.shape[0])
    weights[:n] = w_x
    weights[n:] = w_c
    pinv = weighted_pinv(J_sc, weights)
    uxx = _matmul(J_s, np.ascontiguousarray(pinv[:, :n]))
    uxc = _matmul(J_s, np.ascontiguousarray(pinv[:, n:]))
    return uxx, uxc, pinv


@dataclass(frozen=True, slots=True)
class Projections:
    """Blocks of P_u (3.16) and P_n (3.17) for n_x = n_c = 3, and the pseudo-inverse (3.18)."""

    uxx: FloatArray  # (3, 3)
    uxc: FloatArray  # (3, 3)
    nxx: FloatArray  # (3, 3)
    pinv: FloatArray  # (n_s, 6)
    full: FloatArray  # (6, 6) P_u


def projections(J_s: FloatArray, J_c: FloatArray, w_x: float, w_c: float) -> Projections:
    """P_u = J_sc J_sc^dagger (3.16), P_n = I - P_u (3.17) for W_xc = diag(sqrt w_x, sqrt w_c).

    Computed from the general definitions for any weights (E2): for the robot (3.26) this
    gives ``P_uxx = w_x / (w_x + w_c) P(theta)``, half of what (4.5) prints when W_xc = I.

    Parameters
    ----------
    J_s, J_c : (3, n_s) task Jacobians of the slave and of the autonomous subtask (3.5)-(3.6)
    w_x, w_c : task weights (3.19)
    """
    J_s = np.ascontiguousarray(J_s, dtype=float)
    J_c = np.ascontiguousarray(J_c, dtype=float)
    uxx, uxc, pinv = projection_blocks(J_s, J_c, float(w_x), float(w_c))
    full = np.vstack([J_s, J_c]) @ pinv
    n = J_s.shape[0]
    return Projections(uxx=uxx, uxc=uxc, nxx=np.eye(n) - uxx, pinv=pinv, full=full)


@jit
def felt_velocity(
    J_s: FloatArray, J_c: FloatArray, w_x: float, w_c: float, pinv: FloatArray, c_d: FloatArray
) -> FloatArray:
    """``P_uxx^+ P_uxc c_d`` of (3.24) with E3: the felt force before the admittance a^-1.

    P_uxx is singular for the robot (it cannot move sideways), so its inverse is the
    Moore-Penrose pseudo-inverse (E3), taken through the factors of P_uxx instead of an SVD.
    With ``M = J_sc^T W^2 J_sc`` (3.18), ``P_uxx = J_s (w_x M^{-1}) J_s^T``. For J_s of full
    column rank its pseudo-inverse is ``J_s^{+T} (M / w_x) J_s^+`` with
    ``J_s^+ = (J_s^T J_s)^{-1} J_s^T`` (the four Penrose conditions hold), and
    ``P_uxc c_d = J_s pinv_c c_d``, so ``P_uxx^+ P_uxc c_d = J_s^{+T} (M / w_x) pinv_c c_d``.
    For the robot (J_c = J_s of (3.26)) this is ``(w_c / w_x) P(theta) c_d``.

    Parameters
    ----------
    J_s, J_c : (3, n_s) task Jacobians; w_x, w_c : task weights (3.19)
    pinv : (n_s, 6) J_sc^dagger of (3.18); c_d : (3,) autonomous command

    Returns
    -------
    (3,) [m/s, m/s, rad/s]
    """
    n = J_s.shape[0]
    jt = np.ascontiguousarray(J_s.T)
    ct = np.ascontiguousarray(J_c.T)
    j_plus = _matmul(_inverse(_matmul(jt, J_s)), jt)  # (n_s, 3)
    m_over_wx = (w_x * _matmul(jt, J_s) + w_c * _matmul(ct, J_c)) / w_x
    u = _matmul(np.ascontiguousarray(pinv[:, n:]), c_d.reshape(-1, 1))  # pinv_c c_d
    f = _matmul(np.ascontiguousarray(j_plus.T), _matmul(m_over_wx, u))
    return f[:, 0]


@jit
def felt_force(
    admittance: FloatArray,
    J_s: FloatArray,
    J_c: FloatArray,
    w_x: float,
    w_c: float,
    pinv: FloatArray,
    c_d: FloatArray,
) -> FloatArray:
    """Force the operator feels from the autonomous command, (3.24) with E3:
    ``f_c = a^-1 P_uxx^+ P_uxc c_d``, for the robot ``(w_c / w_x) a^-1 P(theta) c_d``.

    Computed through the factors of P_uxx (:func:`felt_velocity`). The loop
    (:func:`controller_tick`) and the replay (:func:`felt_force_of_command`) call it; the
    MPC rotates its map at theta = 0 (:func:`mpcteleop.avoidance.mpc.model.build_model`). The
    SVD reference form lives in the tests.

    Parameters
    ----------
    admittance : (3,) a
    J_s, J_c : (3, n_s) task Jacobians; w_x, w_c : task weights (3.19)
    pinv : (n_s, 6) J_sc^dagger of (3.18); c_d : (3,) autonomous command

    Returns
    -------
    (3,) f_c [N, N, N m]
    """
    return felt_velocity(J_s, J_c, w_x, w_c, pinv, c_d) / admittance


def filter_gain(cutoff_rad_s: float, dt_s: float) -> float:
    """Exact discretisation of the first-order filter C / (s + C) (3.15) held over ``dt_s``.

    The update is ``y += g (x - y)`` with ``g = 1 - exp(-C dt)``.
    """
    return 1.0 - math.exp(-cutoff_rad_s * dt_s)


@jit
def slave_velocity_command(
    gains: Gains,
    k_h: float,
    k_f: float,
    f_m: FloatArray,
    f_s: FloatArray,
    x_m: FloatArray,
    x_s: FloatArray,
    xd_m_f: FloatArray,
    xd_s_f: FloatArray,
) -> FloatArray:
    """Desired slave task velocity, (3.14), with filtered velocities (E1).

    ``a (k_h f_m + k_f f_s) + Lambda (k_p X_m - X_s)
    + (I - Omega)((I - Sigma) X~_s + Sigma k_p X~_m)``, where f_m, f_s are the filtered
    forces and ``xd_m_f``, ``xd_s_f`` the filtered velocities.
    """
    a, lam, kp, om, sg = gains.a, gains.lam, gains.kp, gains.omega, gains.sigma
    return np.asarray(
        a * (k_h * f_m + k_f * f_s)
        + lam * (kp * x_m - x_s)
        + (1.0 - om) * ((1.0 - sg) * xd_s_f + sg * kp * xd_m_f)
    )


@jit
def master_velocity_command(
    gains: Gains,
    k_h: float,
    k_f: float,
    uxx: FloatArray,
    uxc: FloatArray,
    f_m: FloatArray,
    f_s: FloatArray,
    x_m: FloatArray,
    x_s: FloatArray,
    xd_m_f: FloatArray,
    xd_s_f: FloatArray,
    c_d: FloatArray,
) -> FloatArray:
    """Desired master task velocity, (3.13), with ``K_p^-1`` read as ``k_p^-1`` (E1).

    ``k_p^-1 P_uxx [a(k_h f_m + k_f f_s) + Lambda e
    + (I - Omega)(Sigma X~_s + (I - Sigma) k_p X~_m)]
    + k_p^-1 P_nxx [(I - 2 Sigma)(I - Omega)(k_p X~_m - X~_s) + 2 Lambda e]
    + k_p^-1 P_uxc c_d`` with ``e = X_s - k_p X_m`` and ``P_nxx = I - P_uxx`` (3.17).
    """
    a, lam, kp, om, sg = gains.a, gains.lam, gains.kp, gains.omega, gains.sigma
    e = x_s - kp * x_m
    tele = (
        a * (k_h * f_m + k_f * f_s)
        + lam * e
        + (1.0 - om) * (sg * xd_s_f + (1.0 - sg) * kp * xd_m_f)
    )
    null = (1.0 - 2.0 * sg) * (1.0 - om) * (kp * xd_m_f - xd_s_f) + 2.0 * lam * e
    nxx = np.eye(3) - uxx
    out = _matmul(uxx, tele.reshape(-1, 1)) + _matmul(nxx, null.reshape(-1, 1))
    out += _matmul(uxc, c_d.reshape(-1, 1))
    return np.asarray(out[:, 0] / kp)


class TeleopOutput(NamedTuple):
    """One controller step, as the arrays :func:`controller_tick` writes into.

    xd_m_des : (3,) the master task velocity command (3.13) [m/s, m/s, rad/s]
    qd_s_des : (2,) the robot's command (v [m/s], omega [rad/s]) (3.21)
    f_c : (3,) the felt force (3.24) [N, N, N m]
    """

    xd_m_des: FloatArray
    qd_s_des: FloatArray
    f_c: FloatArray


@jit
def new_output() -> TeleopOutput:
    """An uninitialised :class:`TeleopOutput` for :func:`controller_tick` (from Python or a
    kernel)."""
    return TeleopOutput(np.empty(3), np.empty(2), np.empty(3))


@jit
def controller_tick(
    gains: Gains,
    k_h: float,
    w_x: float,
    w_c: float,
    filter_g: float,
    filt: FloatArray,
    x_m: FloatArray,
    xd_m: FloatArray,
    f_m: FloatArray,
    x_s: FloatArray,
    xd_s: FloatArray,
    c_d: FloatArray,
    filt_out: FloatArray,
    out: TeleopOutput,
) -> None:
    """One tick of the controller: filters (3.15), commands (3.13), (3.14), (3.21), force (3.24).

    ``filt`` is the (3, 3) filter state: rows filtered master velocity, filtered slave
    velocity, filtered hand force. The slave has no force sensor (f_s = 0). Results are
    written into the caller's fresh arrays (returning arrays from compiled code costs more
    than the arithmetic): ``filt_out`` (3, 3) the new filter state, ``out`` the master task
    velocity command (3.13), the robot's (v, omega) command (3.21) and the felt force (3.24)
    (:class:`TeleopOutput`).
    """
    new = filt + filter_g * (np.vstack((xd_m, xd_s, f_m)) - filt)
    J = robot_jacobian(x_s[2])
    uxx, uxc, pinv = projection_blocks(J, J, w_x, w_c)
    zero = np.zeros(3)
    xd_s_des = slave_velocity_command(gains, k_h, 0.0, new[2], zero, x_m, x_s, new[0], new[1])
    xd_m_des = master_velocity_command(
        gains, k_h, 0.0, uxx, uxc, new[2], zero, x_m, x_s, new[0], new[1], c_d
    )
    qd_s_des = _matmul(pinv, np.concatenate((xd_s_des, c_d)).reshape(-1, 1))[:, 0]
    f_c = felt_force(gains.a, J, J, w_x, w_c, pinv, c_d)
    filt_out[:, :] = new
    out.xd_m_des[:] = xd_m_des
    out.qd_s_des[:] = qd_s_des
    out.f_c[:] = f_c


def felt_force_of_command(p: TeleopParams, theta: float, c_d: FloatArray) -> FloatArray:
    """The felt force (3.24) of a held autonomous command ``c_d`` (3,) at heading ``theta``.

    The same kernels and factors as :func:`controller_tick`, for consumers that know only the
    robot's pose and the command (a replay of a recorded bag).
    """
    J = robot_jacobian(float(theta))
    _, _, pinv = projection_blocks(J, J, p.w_x, p.w_c)
    a = np.asarray(p.admittance, dtype=float)
    return np.asarray(felt_force(a, J, J, p.w_x, p.w_c, pinv, np.asarray(c_d, dtype=float)))


def operator_force_for_command(p: TeleopParams, theta: float, qd: FloatArray) -> FloatArray:
    """The hand force f_m (3,) whose steady state is the robot command ``qd`` = (v, omega).

    Inverts (3.14) and (3.21) without assistance (c_d = 0) in the steady state the operator
    holds: the tracking error ``k_p X_m - X_s`` is zero, the filters (3.15) have settled,
    the master tracks the slave (``k_p Xd_m = Xd_s``) and the robot moves at its command
    (``Xd_s = J_s qd``). Then (3.14) reads ``Xd_s_des = a k_h f_m + (I - Omega) J_s qd`` and
    (3.21) ``qd = r J_s^+ Xd_s_des`` with ``r = w_x / (w_x + w_c)``, so
    ``a k_h f_m = J_s (qd / r - J_s^+ (I - Omega) J_s qd)``: the force in the range of J_s
    (the operator does not push the robot sideways). Used to recover an operator's intent
    from a recorded ``cmd_vel`` when a bag has no force topic.
    """
    J = robot_jacobian(float(theta))
    q = np.asarray(qd, dtype=float).reshape(2)
    r = p.w_x / (p.w_x + p.w_c)
    j_plus = np.linalg.pinv(J)
    carried = j_plus @ ((1.0 - np.asarray(p.omega, dtype=float)) * (J @ q))
    xd = J @ (q / r - carried)
    return np.asarray(xd / (np.asarray(p.admittance, dtype=float) * p.k_h))


def teleop_gains(p: TeleopParams) -> Gains:
    """The controller's diagonal gains of the parameters (Table 6.1)."""
    return Gains(
        *(np.array(v, dtype=float) for v in (p.admittance, p.position_gain_1_s, p.scaling,
                                             p.omega, p.sigma))
    )  # fmt: skip


def pantograph_jacobian(
    q: FloatArray, l1: float, l2: float, l3: float, theta_m: float
) -> FloatArray:
    """J_m of the planar 4-actuator pantograph, (3.28): (3, 4), maps joint rates to X_m_dot.

    Transcribed as printed; its joint-space use (3.20) is optional here because the master is
    simulated in task space.
    """
    s, c = np.sin(q), np.cos(q)
    k = l1 / l2
    ct = math.cos(theta_m)
    return np.array(
        [
            [-k * l3 * s[0], k * l3 * s[1], k * (l2 + l3) * s[2], -k * (l2 + l3) * s[3]],
            [-k * l3 * c[0], -k * l3 * c[1], -k * (l2 - l3) * c[2], -k * (l2 - l3) * c[3]],
            [k * s[0] / ct, -k * s[1] / ct, -k * s[2] / ct, -k * s[3] / ct],
        ]
    )


@dataclass(slots=True)
class TeleopState:
    """Filter states of (3.15): rows filtered master velocity, slave velocity, hand force."""

    filt: FloatArray  # (3, 3)

    @classmethod
    def zero(cls) -> TeleopState:
        """All filter states of (3.15) at zero: the controller at rest."""
        return cls(filt=np.zeros((3, 3)))


class TeleopController:
    """Block: the high-level controller (3.13)-(3.21), with the filters (3.15) at ``dt_s``.

    Forces and velocities are filtered (3.15) before use; positions are used raw. The slave
    force sensor is absent on the P3-DX (f_s = 0, k_f = 0).
    """

    def __init__(self, params: TeleopParams, dt_s: float) -> None:
        self.params = params
        self.gain = filter_gain(params.cutoff_rad_s, dt_s)
        self.gains = teleop_gains(params)

    def warmup(self) -> None:
        """Compile (or load) the kernels of :meth:`step`."""
        z = np.zeros(3)
        self.step(TeleopState.zero(), x_m=z, xd_m=z, f_m=z, x_s=z, xd_s=z, c_d=z)

    def step(
        self,
        state: TeleopState,
        *,
        x_m: FloatArray,
        xd_m: FloatArray,
        f_m: FloatArray,
        x_s: FloatArray,
        xd_s: FloatArray,
        c_d: FloatArray,
    ) -> tuple[TeleopState, TeleopOutput]:
        """Advance the filters one tick and compute the commands (3.13), (3.21) and (3.24)."""
        p = self.params
        filt = np.empty((3, 3))
        out = new_output()
        controller_tick(
            self.gains,
            p.k_h,
            p.w_x,
            p.w_c,
            self.gain,
            state.filt,
            x_m,
            xd_m,
            f_m,
            x_s,
            xd_s,
            c_d,
            filt,
            out,
        )
        return TeleopState(filt=filt), out
