"""The teleoperation map of a live node: the operator's intent to the robot's command.

On a robot the node has no simulated master handle: the operator's intent arrives as a
hand force f_m (a haptic handle's wrench) or as a joystick twist, which is the hand force
whose steady state is that twist (:func:`~mpcteleop.teleop.operator_force_for_command`, as
the replay reads a bag's ``cmd_vel``). The command is the controller's steady state in
which the operator holds the handle: the tracking error ``k_p X_m - X_s`` is zero, the
filters (3.15) have settled and the robot moves at its command (``Xd_s = J_s qd``). Then
(3.14) reads ``Xd_s_des = a k_h f_m + (I - Omega) J_s qd`` (for any Sigma, the master
tracking the slave) and (3.21) ``qd = J_sc^dagger [Xd_s_des; c_d]``, a fixed point in qd:

    (I - P_x (I - Omega) J_s) qd = P_x a k_h f_m + P_c c_d,

with ``J_sc^dagger = [P_x, P_c]`` of (3.18). With c_d = 0 it is the exact inverse of
:func:`~mpcteleop.teleop.operator_force_for_command`: a joystick's twist goes through
unchanged without assistance. The felt force is (3.24) of the held c_d (E3).
"""

from __future__ import annotations

import numpy as np

from ..geometry import FloatArray
from ..params import TeleopParams
from ..teleop import felt_force_of_command, projection_blocks, robot_jacobian

__all__ = ["felt_force_of_command", "steady_command"]


def steady_command(
    p: TeleopParams, theta_rad: float, f_m: FloatArray, c_d: FloatArray
) -> FloatArray:
    """The robot command (v [m/s], omega [rad/s]) of the steady state above.

    Parameters
    ----------
    p : the controller's gains (Table 6.1)
    theta_rad : the robot's heading [rad]
    f_m : (3,) the operator's hand force [N, N, N m]
    c_d : (3,) the assistance's held command [m/s, m/s, rad/s] (3.6)

    Returns
    -------
    (2,) qd; (3.14), (3.18), (3.21) in the steady state (E1, E2)
    """
    J = robot_jacobian(float(theta_rad))
    _, _, pinv = projection_blocks(J, J, p.w_x, p.w_c)
    p_x, p_c = pinv[:, :3], pinv[:, 3:]
    a = np.asarray(p.admittance, dtype=float)
    carried = p_x @ ((1.0 - np.asarray(p.omega, dtype=float))[:, None] * J)
    rhs = p_x @ (a * p.k_h * np.asarray(f_m, dtype=float)) + p_c @ np.asarray(c_d, dtype=float)
    return np.asarray(np.linalg.solve(np.eye(2) - carried, rhs))
