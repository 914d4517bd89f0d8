"""The master handle: velocity loop, saturation, workspace stops."""

from __future__ import annotations

import numpy as np

from mpcteleop.master import Master
from mpcteleop.params import MasterParams

DT = 1e-3


def test_velocity_loop_tracks_command_against_the_hand() -> None:
    m = Master(MasterParams(), DT)
    state = m.initial_state(np.zeros(3))
    cmd = np.array([0.02, -0.01, 0.1])
    for _ in range(50):
        state = m.step(state, cmd, np.array([3.0, 2.0, 0.1]))
    np.testing.assert_allclose(state.xd, cmd, atol=1e-9)


def test_hand_stronger_than_the_actuators_moves_the_handle() -> None:
    p = MasterParams()
    m = Master(p, DT)
    state = m.initial_state(np.zeros(3))
    push = np.array(p.force_limit) * 2.0
    for _ in range(20):
        state = m.step(state, np.zeros(3), push)
    # Net force = push - limit = limit: the handle accelerates at limit / mass.
    expected = np.asarray(p.force_limit) / np.asarray(p.mass) * 20 * DT
    np.testing.assert_allclose(state.xd, expected, rtol=1e-9)


def test_workspace_limits_are_hard_stops() -> None:
    p = MasterParams()
    m = Master(p, DT)
    state = m.initial_state(np.zeros(3))
    for _ in range(5000):
        state = m.step(state, np.array([0.5, -0.5, 5.0]), np.zeros(3))
    np.testing.assert_allclose(np.abs(state.x), p.workspace)
    np.testing.assert_allclose(state.xd, 0.0)


def test_centring_returns_the_handle() -> None:
    m = Master(MasterParams(), DT)
    state = m.initial_state(np.zeros(3))
    state.x = np.array([0.08, -0.05, 0.6])
    for _ in range(2000):
        state = m.step(state, m.centring_velocity(state), np.zeros(3))
    assert m.centred(state)
