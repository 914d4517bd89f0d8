"""The P3-DX: exact unicycle motion (3.1), limits and solid walls."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mpcteleop.geometry import point_segment_distance
from mpcteleop.params import RobotParams
from mpcteleop.robot import Robot, arc_step

DT = 1e-3
NO_WALLS = np.zeros((0, 4))


def _drive(
    robot: Robot, pose: np.ndarray, v: float, w: float, ticks: int, walls: np.ndarray = NO_WALLS
) -> list:
    state = robot.initial_state(pose)
    states = []
    for _ in range(ticks):
        state = robot.step(state, v, w, walls)
        states.append(state)
    return states


def _fast() -> Robot:
    return Robot(RobotParams(accel_m_s2=1e6, turn_accel_rad_s2=1e6), DT)


def test_straight_drive_is_exact() -> None:
    end = _drive(_fast(), np.array([1.0, 2.0, 0.5]), 0.8, 0.0, 1000)[-1].pose
    np.testing.assert_allclose(
        end, [1.0 + 0.8 * math.cos(0.5), 2.0 + 0.8 * math.sin(0.5), 0.5], atol=1e-12
    )


def test_pure_rotation_is_exact() -> None:
    end = _drive(_fast(), np.array([1.0, 2.0, 0.5]), 0.0, 1.5, 1000)[-1].pose
    np.testing.assert_allclose(end, [1.0, 2.0, 2.0], atol=1e-12)


def test_arc_stays_on_its_circle_and_satisfies_3_1() -> None:
    v, w = 0.6, 1.2
    states = _drive(_fast(), np.array([0.0, 0.0, 0.0]), v, w, 3000)
    poses = np.array([s.pose for s in states])
    centre = np.array([0.0, v / w])
    np.testing.assert_allclose(np.hypot(*(poses[:, :2] - centre).T), v / w, atol=1e-12)
    d = np.diff(np.vstack([[0.0, 0.0, 0.0], poses]), axis=0)
    # The chord of each tick is along the mid-tick heading: (3.1) holds at every instant.
    mid = poses[:, 2] - 0.5 * w * DT
    np.testing.assert_allclose(d[:, 0] * np.sin(mid) - d[:, 1] * np.cos(mid), 0.0, atol=1e-15)


def test_yaw_plus_two_pi_changes_nothing() -> None:
    a = arc_step(np.array([0.0, 0.0, 0.3]), 0.7, 0.9, DT)
    b = arc_step(np.array([0.0, 0.0, 0.3 + 2 * math.pi]), 0.7, 0.9, DT)
    np.testing.assert_allclose(a, b, atol=1e-15)


def test_acceleration_and_speed_limits() -> None:
    p = RobotParams()
    states = _drive(Robot(p, DT), np.zeros(3), 5.0, 0.0, 1000)
    v = np.array([s.v for s in states])
    assert np.all(np.diff(v) <= p.accel_m_s2 * DT + 1e-12)
    assert v.max() == pytest.approx(p.max_speed_m_s)


@pytest.mark.parametrize("heading_deg", [0.0, 25.0, -60.0])
def test_walls_are_solid_and_contact_is_recorded(heading_deg: float) -> None:
    p = RobotParams()
    wall = np.array([[1.0, -3.0, 1.0, 3.0]])
    theta = math.radians(heading_deg)
    states = _drive(Robot(p, DT), np.array([0.0, 0.0, theta]), 1.0, 0.0, 3000, wall)
    poses = np.array([s.pose for s in states])
    clearance = point_segment_distance(poses[:, :2], wall)[:, 0] - p.radius_m
    assert clearance.min() >= -1e-12  # never through, never into
    assert clearance.min() < 1e-9  # it did reach the wall
    contact = np.array([s.in_contact for s in states])
    assert contact.any() and contact[-1]
    assert states[-1].v == 0.0


def test_turning_in_place_at_a_wall_is_free() -> None:
    p = RobotParams()
    wall = np.array([[1.0, -3.0, 1.0, 3.0]])
    robot = Robot(p, DT)
    state = robot.initial_state(np.array([1.0 - p.radius_m, 0.0, 0.0]))
    for _ in range(500):
        state = robot.step(state, 0.0, 2.0, wall)
    assert not state.in_contact
    assert state.pose[2] > 0.5
    np.testing.assert_allclose(state.pose[:2], [1.0 - p.radius_m, 0.0])


@pytest.mark.parametrize("heading_deg", [0.0, 25.0, -60.0, 180.0])
def test_resting_against_a_wall_after_a_blocked_move_is_no_contact(heading_deg: float) -> None:
    # A blocked move leaves the footprint touching the wall to rounding: at rest it is not
    # in contact (it does not overlap), and pushing again is.
    p = RobotParams()
    x_wall = -1.0 if heading_deg == 180.0 else 1.0
    wall = np.array([[x_wall, -3.0, x_wall, 3.0]])
    robot = Robot(p, DT)
    state = robot.initial_state(np.array([0.3, 0.0, math.radians(heading_deg)]))
    for _ in range(3000):
        state = robot.step(state, 1.0, 0.0, wall)
    assert state.in_contact and state.v == 0.0
    resting = [state := robot.step(state, 0.0, 0.0, wall) for _ in range(200)]
    assert not any(s.in_contact for s in resting)
    assert robot.step(state, 1.0, 0.0, wall).in_contact
