"""The teleoperation controller (3.13)-(3.24) against its closed forms and the claim (3.22)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mpcteleop.avoidance.base import NoAssistance
from mpcteleop.params import SystemParams, TeleopParams
from mpcteleop.sim.loop import run
from mpcteleop.sim.operators import ReplayOperator
from mpcteleop.sim.world import World
from mpcteleop.teleop import (
    felt_force,
    filter_gain,
    pantograph_jacobian,
    projections,
    robot_jacobian,
)

THETAS = [0.0, 0.7, -2.3, math.pi / 2]
WEIGHTS = [(1.0, 1.0), (3.0, 1.0), (0.2, 5.0)]


def _p_theta(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c * c, c * s, 0.0], [c * s, s * s, 0.0], [0.0, 0.0, 1.0]])


def _felt_force_pinv(
    admittance: np.ndarray, P_uxx: np.ndarray, P_uxc: np.ndarray, c_d: np.ndarray
) -> np.ndarray:
    """The reference form of (3.24) with E3: ``a^-1 P_uxx^+ P_uxc c_d``, the pseudo-inverse of
    the singular P_uxx by numpy's SVD."""
    return np.asarray((np.linalg.pinv(P_uxx) @ (P_uxc @ c_d)) / admittance)


@pytest.mark.parametrize("theta", THETAS)
@pytest.mark.parametrize(("w_x", "w_c"), WEIGHTS)
def test_projection_is_idempotent_and_complements(theta: float, w_x: float, w_c: float) -> None:
    J = robot_jacobian(theta)
    P = projections(J, J, w_x, w_c)
    P_n = np.eye(6) - P.full
    np.testing.assert_allclose(P.full @ P.full, P.full, atol=1e-12)
    np.testing.assert_allclose(P_n @ P_n, P_n, atol=1e-12)
    np.testing.assert_allclose(P.full @ P_n, 0.0, atol=1e-12)
    # E2: for the robot the blocks are the weight share of P(theta) (with W = I, half (4.5)).
    np.testing.assert_allclose(P.uxx, w_x / (w_x + w_c) * _p_theta(theta), atol=1e-12)
    np.testing.assert_allclose(P.uxc, w_c / (w_x + w_c) * _p_theta(theta), atol=1e-12)


def test_e2_numeric_check() -> None:
    J = robot_jacobian(0.7)
    assert projections(J, J, 1.0, 1.0).uxx[0, 0] == pytest.approx(0.292, abs=5e-4)


@pytest.mark.parametrize("theta", THETAS)
@pytest.mark.parametrize(("w_x", "w_c"), WEIGHTS)
def test_felt_force_equals_pseudo_inverse(theta: float, w_x: float, w_c: float) -> None:
    a = np.array([0.1, 0.1, 10.0])
    c_d = np.array([0.3, -0.2, 0.4])
    J = robot_jacobian(theta)
    P = projections(J, J, w_x, w_c)
    ref = _felt_force_pinv(a, P.uxx, P.uxc, c_d)
    np.testing.assert_allclose(felt_force(a, J, J, w_x, w_c, P.pinv, c_d), ref, atol=1e-12)
    # E3 for the robot: (w_c / w_x) a^-1 P(theta) c_d
    np.testing.assert_allclose(ref, (w_c / w_x) * _p_theta(theta) @ c_d / a, atol=1e-12)


def test_filter_gain_is_exact_step_response() -> None:
    C, dt = 100 * math.pi, 1e-3
    g = filter_gain(C, dt)
    y = 0.0
    for _ in range(10):
        y += g * (1.0 - y)
    assert y == pytest.approx(1.0 - math.exp(-C * 10 * dt), rel=1e-12)


def test_pantograph_jacobian_rows_are_related() -> None:
    # In (3.28) the first two columns of row 3 are row 1 divided by -l3 cos(theta_m).
    q = np.array([0.3, 1.1, -0.4, 2.0])
    J = pantograph_jacobian(q, 0.2, 0.25, 0.1, 0.3)
    np.testing.assert_allclose(J[2, :2], -J[0, :2] / (0.1 * math.cos(0.3)))


def _empty(theta: float) -> World:
    return World(name="empty", walls=np.zeros((0, 4)), start=np.array([0.0, 0.0, theta]))


def test_tracking_error_decays_from_an_offset() -> None:
    # (3.22): from an initial master/slave offset with c_d = 0 and no hand force, the
    # tracking error X_s - k_p X_m decays to zero.
    params = SystemParams()
    world = _empty(0.4)
    quiet = ReplayOperator(np.array([0.0, 100.0]), np.zeros((2, 3)))
    trace = run(
        world, params, NoAssistance(), quiet, 8.0, 0, handle_start=np.array([0.02, -0.01, 0.05])
    )
    kp = np.asarray(params.teleop.scaling)
    err = trace["x_s"] - kp * trace["x_m"]
    e0 = np.linalg.norm(err[0])
    assert e0 > 0.1
    assert np.linalg.norm(err[-1]) < 1e-3 * e0
    norms = np.linalg.norm(err, axis=1)
    assert norms[4000] < norms[1000] < norms[100]


@pytest.mark.parametrize(("theta", "torque"), [(0.3, 0.0), (-1.9, 0.0), (0.5, 0.02)])
def test_steady_velocity_equals_model_4_4(theta: float, torque: float) -> None:
    # Under a constant hand force the full 1 kHz loop settles where the model (4.4) built
    # from the same projections does: (I - P_uxx (I - Omega)) Xd = P_uxx a f_m. A torque
    # alone gives a steady turn rate (no steady planar velocity exists while turning).
    params = SystemParams()
    push = 0.0 if torque else 3.0
    f = np.array([push * math.cos(theta + 0.2), push * math.sin(theta + 0.2), torque])
    op = ReplayOperator(np.array([0.0, 100.0]), np.stack([f, f]))
    trace = run(_empty(theta), params, NoAssistance(), op, 4.5, 0)
    th = trace["x_s"][-1, 2]
    J = robot_jacobian(th)
    P = projections(J, J, 1.0, 1.0)
    tp = TeleopParams()
    a, om = np.asarray(tp.admittance), np.asarray(tp.omega)
    model = np.linalg.solve(np.eye(3) - P.uxx * (1 - om), P.uxx @ (a * f))
    np.testing.assert_allclose(trace["xd_s"][-1], model, atol=2e-4 * np.linalg.norm(model) + 1e-6)
