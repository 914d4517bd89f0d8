"""The inverse teleoperation map (operator intent from cmd_vel) and the felt force of a held
command, against the controller tick they are derived from."""

from __future__ import annotations

import numpy as np
import pytest

from mpcteleop.params import TeleopParams
from mpcteleop.teleop import (
    controller_tick,
    felt_force_of_command,
    new_output,
    operator_force_for_command,
    robot_jacobian,
    teleop_gains,
)


def _tick(p: TeleopParams, theta: float, f_m: np.ndarray, qd: np.ndarray, c_d: np.ndarray):
    """One controller tick in the steady state of a robot moving at ``qd``: zero tracking
    error, settled filters, the master tracking the slave."""
    kp = np.asarray(p.scaling)
    xd_s = robot_jacobian(theta) @ qd
    x_s = np.array([0.4, -1.2, theta])
    filt = np.vstack((xd_s / kp, xd_s, f_m))
    new, out = np.empty((3, 3)), new_output()
    controller_tick(
        teleop_gains(p), p.k_h, p.w_x, p.w_c, 0.3, filt, x_s / kp, xd_s / kp, f_m, x_s, xd_s,
        c_d, new, out,
    )  # fmt: skip
    return out


@pytest.mark.parametrize("w_c", [1.0, 0.25])
def test_operator_force_reproduces_the_command(w_c: float) -> None:
    rng = np.random.default_rng(7)
    p = TeleopParams(w_c=w_c, omega=(0.2, 0.3, 0.1))
    for _ in range(20):
        theta = rng.uniform(-np.pi, np.pi)
        qd = rng.uniform([-0.8, -2.0], [0.8, 2.0])
        f_m = operator_force_for_command(p, theta, qd)
        out = _tick(p, theta, f_m, qd, np.zeros(3))
        np.testing.assert_allclose(out.qd_s_des, qd, atol=1e-12)
        # The operator does not push sideways: f_m lies along the heading (and the turn).
        assert abs(-np.sin(theta) * f_m[0] + np.cos(theta) * f_m[1]) < 1e-12


@pytest.mark.parametrize("w_c", [1.0, 0.25])
def test_felt_force_of_command_is_the_controllers(w_c: float) -> None:
    p = TeleopParams(w_c=w_c)
    rng = np.random.default_rng(8)
    for _ in range(10):
        theta = rng.uniform(-np.pi, np.pi)
        c_d = rng.normal(size=3)
        out = _tick(p, theta, rng.normal(size=3), rng.normal(size=2), c_d)
        np.testing.assert_allclose(felt_force_of_command(p, theta, c_d), out.f_c, atol=1e-12)
