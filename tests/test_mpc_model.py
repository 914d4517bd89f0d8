"""The closed-loop model of the MPC, (4.3)-(4.5) and its zero-order hold (4.14); E2-E4, E7."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm

from mpcteleop.avoidance.mpc.model import (
    build_model,
    continuous_matrices,
    discretise,
    rollout,
    step_matrices,
)
from mpcteleop.params import TeleopParams
from mpcteleop.teleop import felt_force_of_command, robot_jacobian

THESIS = TeleopParams()
SKEWED = TeleopParams(admittance=(0.1, 0.2, 10.0), omega=(0.2, 0.3, 0.2), w_c=2.0)


def _rk4(
    A: np.ndarray, B: np.ndarray, x: np.ndarray, u: np.ndarray, t: float, h: float
) -> np.ndarray:
    def f(s: np.ndarray) -> np.ndarray:
        return np.asarray(A @ s + B @ u)

    for _ in range(round(t / h)):
        k1 = f(x)
        k2 = f(x + 0.5 * h * k1)
        k3 = f(x + 0.5 * h * k2)
        k4 = f(x + h * k3)
        x = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


@pytest.mark.parametrize("theta", [0.0, 0.7, -2.5])
def test_zoh_matches_fine_integration(theta: float, rng: np.random.Generator) -> None:
    """(4.14): one step of Ad, Bd equals RK4 at 1e-5 s of (4.3) with theta frozen."""
    A, B = continuous_matrices(THESIS, theta)
    Ad, Bd = discretise(A, B, 0.2)
    x0 = rng.normal(size=6)
    u = rng.normal(size=6)
    ref = _rk4(A, B, x0, u, 0.2, 1e-5)
    assert np.allclose(Ad @ x0 + Bd @ u, ref, rtol=1e-8, atol=1e-9)


def test_model_uses_the_computed_projections() -> None:
    """E2/E4: P_uxx = P/2 for W_xc = I, so the steady forward speed is a F / 2 / (1 - 0.4)."""
    A, B = continuous_matrices(THESIS, 0.0)
    assert A[3, 3] == pytest.approx(100 * math.pi * (0.5 * 0.8 - 1.0))
    Ad, Bd = discretise(A, B, 0.2)
    x = Ad @ np.zeros(6) + Bd @ np.array([3.0, 0, 0, 0, 0, 0])
    assert x[3] == pytest.approx(0.1 * 3.0 * 0.5 / 0.6, rel=1e-9)
    assert abs(x[4]) < 1e-12  # no sideways motion (3.1)


@pytest.mark.parametrize("theta", [0.3, 1.9, -2.2, 4.0])
def test_rotation_shortcut_equals_scipy(theta: float) -> None:
    """A(theta) = T A(0) T^T, so expm(A(theta) T_s) = T expm(A(0) T_s) T^T (Table 6.1)."""
    model = build_model(THESIS, 0.2)
    assert model.isotropic
    Ads, Bds, dAds, dBds = step_matrices(model, np.array([theta]))
    A, B = continuous_matrices(THESIS, theta)
    M = np.zeros((12, 12))
    M[:6, :6], M[:6, 6:] = A, B
    E = expm(M * 0.2)
    assert np.allclose(Ads[0], E[:6, :6], atol=1e-12)
    assert np.allclose(Bds[0], E[:6, 6:], atol=1e-12)
    h = 1e-6
    Ap, Bp = discretise(*continuous_matrices(THESIS, theta + h), 0.2)
    Am, Bm = discretise(*continuous_matrices(THESIS, theta - h), 0.2)
    assert np.allclose(dAds[0], (Ap - Am) / (2 * h), atol=1e-7)
    assert np.allclose(dBds[0], (Bp - Bm) / (2 * h), atol=1e-7)


def test_non_isotropic_fallback_matches_scipy() -> None:
    model = build_model(SKEWED, 0.2)
    assert not model.isotropic
    th = np.array([0.4, -1.1])
    Ads, Bds, dAds, _ = step_matrices(model, th)
    for i, t in enumerate(th):
        Ad, Bd = discretise(*continuous_matrices(SKEWED, float(t)), 0.2)
        assert np.allclose(Ads[i], Ad, atol=1e-12)
        assert np.allclose(Bds[i], Bd, atol=1e-12)
        h = 1e-6
        Ap, _ = discretise(*continuous_matrices(SKEWED, float(t) + h), 0.2)
        Am, _ = discretise(*continuous_matrices(SKEWED, float(t) - h), 0.2)
        assert np.allclose(dAds[i], (Ap - Am) / (2 * h), atol=1e-7)


@pytest.mark.parametrize("teleop", [THESIS, SKEWED], ids=["isotropic", "skewed"])
def test_rollout_matches_stepwise_scipy_and_its_jacobian_fd(
    teleop: TeleopParams, rng: np.random.Generator
) -> None:
    """k-step rollout (4.7), theta frozen at each step's start (E7), c_d = R cd_map z (E18)."""
    model = build_model(teleop, 0.2)
    x0 = np.array([0.3, -0.2, 0.7, 0.2, 0.1, 0.5])
    f_hat = np.tile([3.0, 1.0, 0.2], (5, 1))
    z = rng.normal(size=10) * 0.5
    r = rollout(model, x0, f_hat, z)
    x = x0.copy()
    for i in range(5):
        th = x[2]
        Ad, Bd = discretise(*continuous_matrices(teleop, th), 0.2)
        c, s = math.cos(th), math.sin(th)
        R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
        x = Ad @ x + Bd @ np.concatenate([f_hat[i], R @ model.arrays.cd_map @ z[2 * i : 2 * i + 2]])
        assert np.allclose(r.states[i + 1], x, atol=1e-12)
    h = 1e-6
    assert r.jacobian is not None
    for q in range(10):
        zp, zm = z.copy(), z.copy()
        zp[q] += h
        zm[q] -= h
        fd = (rollout(model, x0, f_hat, zp).states - rollout(model, x0, f_hat, zm).states) / 2e-6
        assert np.allclose(r.jacobian[:, :, q], fd, atol=1e-7)


def test_decision_variable_is_the_felt_force() -> None:
    """E3, E18: with the thesis weights f_c = a^-1 P c_d = J_s(theta) z."""
    model = build_model(THESIS, 0.2)
    for th in (0.0, 1.2, -2.8):
        J = robot_jacobian(th)
        c, s = math.cos(th), math.sin(th)
        R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
        z = np.array([1.5, -0.3])
        c_d = R @ model.arrays.cd_map @ z
        f_c = (J @ J.T @ c_d) / np.asarray(THESIS.admittance)
        assert np.allclose(f_c, J @ z)
        assert np.allclose(model.arrays.a_inv * (R @ model.arrays.ff_map @ z), J @ z)


@pytest.mark.parametrize("teleop", [THESIS, SKEWED], ids=["thesis", "skewed"])
def test_model_felt_force_is_the_loops(teleop: TeleopParams) -> None:
    """(3.24), E3, E18: the MPC's ``a^-1 R(theta) ff_map z`` is what the controller's
    :func:`felt_force_of_command` makes of ``c_d = R(theta) cd_map z``, for any weights."""
    model = build_model(teleop, 0.2)
    z = np.array([0.7, -0.4])
    for th in (0.0, 0.9, -2.5):
        c, s = math.cos(th), math.sin(th)
        R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
        c_d = R @ model.arrays.cd_map @ z
        want = felt_force_of_command(teleop, th, c_d)
        felt = model.arrays.a_inv * (R @ model.arrays.ff_map @ z)
        np.testing.assert_allclose(felt, want, atol=1e-12)
