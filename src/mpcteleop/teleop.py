"""The Malysz-Sirouspour mixed teleoperation controller, (3.13)-(3.21) and (3.24).

Kernels are pure functions; :class:`TeleopController` is the block holding the filter state
(3.15). Vectors are task-space ``(x, y, theta)``; diagonal gains come as 3-vectors.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .geometry import FloatArray
from .params import TeleopParams

__all__ = [
    "Projections",
    "TeleopController",
    "TeleopOutput",
    "TeleopState",
    "felt_force",
    "filter_gain",
    "master_velocity_command",
    "pantograph_jacobian",
    "projections",
    "robot_jacobian",
    "slave_velocity_command",
    "weighted_pinv",
]


def robot_jacobian(theta: float) -> FloatArray:
    """J_s = J_c of the differential-drive robot, (3.26): (3, 2), maps (v, omega) to X_s_dot."""
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, 0.0], [s, 0.0], [0.0, 1.0]])


def weighted_pinv(J: FloatArray, weights: FloatArray) -> FloatArray:
    """Generalised pseudo-inverse ``(J^T W^2 J)^{-1} J^T W^2`` of (3.18).

    Parameters
    ----------
    J : (n, m) with full column rank
    weights : (n,) the diagonal of W^2 (that is, w_x and w_c repeated as in (3.19))

    Returns
    -------
    (m, n)
    """
    jtw = J.T * weights[None, :]
    return np.asarray(np.linalg.solve(jtw @ J, jtw))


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
    J_sc = np.vstack([J_s, J_c])
    weights = np.array([w_x] * J_s.shape[0] + [w_c] * J_c.shape[0])
    pinv = weighted_pinv(J_sc, weights)
    P_u = J_sc @ pinv
    n = J_s.shape[0]
    return Projections(
        uxx=P_u[:n, :n], uxc=P_u[:n, n:], nxx=np.eye(n) - P_u[:n, :n], pinv=pinv, full=P_u
    )


def felt_force(
    admittance: FloatArray, P_uxx: FloatArray, P_uxc: FloatArray, c_d: FloatArray
) -> FloatArray:
    """Force the operator feels from the autonomous command, (3.24): ``a^-1 P_uxx^+ P_uxc c_d``.

    P_uxx is singular for the robot (it cannot move sideways), so its inverse is read as the
    Moore-Penrose pseudo-inverse (E3); with W_xc = I this is ``a^-1 P(theta) c_d``.
    """
    return np.asarray((np.linalg.pinv(P_uxx) @ P_uxc @ c_d) / admittance)


def filter_gain(cutoff_rad_s: float, dt_s: float) -> float:
    """Exact discretisation of the first-order filter C / (s + C) (3.15) held over ``dt_s``.

    The update is ``y += g (x - y)`` with ``g = 1 - exp(-C dt)``.
    """
    return 1.0 - math.exp(-cutoff_rad_s * dt_s)


def slave_velocity_command(
    p: TeleopParams,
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
    a, lam, kp = np.asarray(p.admittance), np.asarray(p.position_gain_1_s), np.asarray(p.scaling)
    om, sg = np.asarray(p.omega), np.asarray(p.sigma)
    return np.asarray(
        a * (p.k_h * f_m + p.k_f * f_s)
        + lam * (kp * x_m - x_s)
        + (1.0 - om) * ((1.0 - sg) * xd_s_f + sg * kp * xd_m_f)
    )


def master_velocity_command(
    p: TeleopParams,
    proj: Projections,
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
    + k_p^-1 P_uxc c_d``
    with ``e = X_s - k_p X_m``.
    """
    a, lam, kp = np.asarray(p.admittance), np.asarray(p.position_gain_1_s), np.asarray(p.scaling)
    om, sg = np.asarray(p.omega), np.asarray(p.sigma)
    e = x_s - kp * x_m
    tele = (
        a * (p.k_h * f_m + p.k_f * f_s)
        + lam * e
        + (1.0 - om) * (sg * xd_s_f + (1.0 - sg) * kp * xd_m_f)
    )
    null = (1.0 - 2.0 * sg) * (1.0 - om) * (kp * xd_m_f - xd_s_f) + 2.0 * lam * e
    return np.asarray((proj.uxx @ tele + proj.nxx @ null + proj.uxc @ c_d) / kp)


def pantograph_jacobian(
    q: FloatArray, l1: float, l2: float, l3: float, theta_m: float
) -> FloatArray:
    """J_m of the planar 4-actuator pantograph, (3.28): (3, 4), maps joint rates to X_m_dot.

    Transcribed as printed; its joint-space use (3.20) is optional here because the master is
    simulated in task space.
    """
    s, c = np.sin(q), np.cos(q)
    k = l1 / l2
    return np.array(
        [
            [-k * l3 * s[0], k * l3 * s[1], k * (l2 + l3) * s[2], -k * (l2 + l3) * s[3]],
            [-k * l3 * c[0], -k * l3 * c[1], -k * (l2 - l3) * c[2], -k * (l2 - l3) * c[3]],
            [
                k * s[0] / math.cos(theta_m),
                -k * s[1] / math.cos(theta_m),
                -k * s[2] / math.cos(theta_m),
                -k * s[3] / math.cos(theta_m),
            ],
        ]
    )


@dataclass(slots=True)
class TeleopState:
    """Filter states of (3.15): filtered master/slave velocities and forces."""

    xd_m_f: FloatArray
    xd_s_f: FloatArray
    f_m_f: FloatArray

    @classmethod
    def zero(cls) -> TeleopState:
        return cls(xd_m_f=np.zeros(3), xd_s_f=np.zeros(3), f_m_f=np.zeros(3))


@dataclass(frozen=True, slots=True)
class TeleopOutput:
    """One controller step: master task velocity command, slave joint command, felt force."""

    xd_m_des: FloatArray  # (3,) [m/s, m/s, rad/s]
    qd_s_des: FloatArray  # (2,) (v [m/s], omega [rad/s])
    f_c: FloatArray  # (3,) [N, N, N m]
    proj: Projections


class TeleopController:
    """Block: the high-level controller (3.13)-(3.21), with the filters (3.15) at ``dt_s``.

    Forces and velocities are filtered (3.15) before use; positions are used raw. The slave
    force sensor is absent on the P3-DX (f_s = 0, k_f = 0).
    """

    def __init__(self, params: TeleopParams, dt_s: float) -> None:
        self.params = params
        self.gain = filter_gain(params.cutoff_rad_s, dt_s)
        self._a = np.asarray(params.admittance)
        self._zero = np.zeros(3)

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
        g = self.gain
        new = TeleopState(
            xd_m_f=state.xd_m_f + g * (xd_m - state.xd_m_f),
            xd_s_f=state.xd_s_f + g * (xd_s - state.xd_s_f),
            f_m_f=state.f_m_f + g * (f_m - state.f_m_f),
        )
        J = robot_jacobian(float(x_s[2]))
        proj = projections(J, J, self.params.w_x, self.params.w_c)
        z = self._zero
        xd_s_des = slave_velocity_command(
            self.params, new.f_m_f, z, x_m, x_s, new.xd_m_f, new.xd_s_f
        )
        xd_m_des = master_velocity_command(
            self.params, proj, new.f_m_f, z, x_m, x_s, new.xd_m_f, new.xd_s_f, c_d
        )
        qd_s_des = proj.pinv @ np.concatenate([xd_s_des, c_d])  # (3.21)
        f_c = felt_force(self._a, proj.uxx, proj.uxc, c_d)
        return new, TeleopOutput(xd_m_des=xd_m_des, qd_s_des=qd_s_des, f_c=f_c, proj=proj)
