"""Geometry kernels against brute force and closed forms."""

from __future__ import annotations

import math

import numba
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from mpcteleop.geometry import (
    point_segment_distance,
    point_segment_distance2_xy,
    point_segment_distance_thesis,
    ray_cast,
    robot_to_world,
    segment_parameter,
    segment_projection,
    segment_projection_xy,
    swept_circle_fraction,
    world_to_robot,
    wrap_angle,
)

coord = st.floats(-5, 5, allow_nan=False)


def _brute_distance(p: np.ndarray, seg: np.ndarray, n: int = 20001) -> float:
    r = np.linspace(0.0, 1.0, n)[:, None]
    pts = r * seg[:2] + (1 - r) * seg[2:]
    return float(np.hypot(*(pts - p).T).min())


@settings(max_examples=60, deadline=None)
@given(coord, coord, coord, coord, coord, coord)
def test_distance_matches_dense_sampling(
    px: float, py: float, x1: float, y1: float, x2: float, y2: float
) -> None:
    seg = np.array([x1, y1, x2, y2])
    d = point_segment_distance(np.array([[px, py]]), seg[None])[0, 0]
    length = math.hypot(x2 - x1, y2 - y1)
    point = length * length <= 1e-18  # E10: a segment this short is its end point P2
    tol = length / 20000 + 1e-12 + (length if point else 0.0)
    assert abs(d - _brute_distance(np.array([px, py]), seg)) <= tol


def test_vertical_horizontal_and_degenerate_segments() -> None:
    # E10: the printed (A.5)/(A.6) divide by zero here; the dot-product form does not.
    segs = np.array([[1.0, -1.0, 1.0, 1.0], [-1.0, 2.0, 1.0, 2.0], [3.0, 3.0, 3.0, 3.0]])
    d = point_segment_distance(np.array([[0.0, 0.0]]), segs)[0]
    np.testing.assert_allclose(d, [1.0, 2.0, math.hypot(3, 3)])
    r = segment_parameter(np.array([[1.0, 0.5]]), segs[:1])[0, 0]
    assert r == 0.25  # r = 0 at P2 = (1, 1), r = 1 at P1 = (1, -1); the point is 0.5 from P2


@settings(max_examples=60, deadline=None)
@given(coord, coord, coord, coord, coord, coord)
def test_compiled_and_vectorised_projections_agree_bit_for_bit(
    px: float, py: float, x1: float, y1: float, x2: float, y2: float
) -> None:
    """One arithmetic in both forms, and the closest point P2 + r (P1 - P2) is p - offset."""
    r, ox, oy = segment_projection_xy(px, py, x1, y1, x2, y2)
    rv, oxv, oyv = segment_projection(np.array([px, py]), np.array([x1, y1]), np.array([x2, y2]))
    assert (r, ox, oy) == (float(rv), float(oxv), float(oyv))
    assert 0.0 <= r <= 1.0
    closest = np.array([x2 + r * (x1 - x2), y2 + r * (y1 - y2)])
    np.testing.assert_allclose(closest, [px - ox, py - oy], atol=1e-12)
    seg = np.array([x1, y1, x2, y2])
    d = point_segment_distance(np.array([[px, py]]), seg[None])[0, 0]
    assert point_segment_distance2_xy(px, py, seg) == ox * ox + oy * oy
    assert d == np.hypot(ox, oy)


def test_projection_on_a_zero_length_segment_is_its_point() -> None:
    # E10: r = 0, the point P2, whatever the direction to p.
    assert segment_projection_xy(1.0, 2.0, 3.0, 3.0, 3.0, 3.0) == (0.0, -2.0, -1.0)
    r, ox, oy = segment_projection(
        np.array([[1.0, 2.0]]), np.array([[3.0, 3.0]]), np.array([[3.0, 3.0]])
    )
    assert (r[0], ox[0], oy[0]) == (0.0, -2.0, -1.0)


@numba.njit
def _frames_compiled(c: float, s: float, x: float, y: float) -> tuple[float, float, float, float]:
    bx, by = world_to_robot(c, s, x, y)
    wx, wy = robot_to_world(c, s, x, y)
    return bx, by, wx, wy


def test_frame_rotations_invert_each_other_in_python_and_in_kernels() -> None:
    th = 0.7
    c, s = math.cos(th), math.sin(th)
    assert robot_to_world(c, s, 1.0, 0.0) == (c, s)  # the robot's x axis is its heading
    assert world_to_robot(c, s, c, s)[1] == 0.0
    x, y = np.array([0.3, -1.0, 2.5]), np.array([-1.2, 0.4, 0.0])
    back = world_to_robot(c, s, *robot_to_world(c, s, x, y))
    np.testing.assert_allclose(back, (x, y), atol=1e-15)
    for xi, yi in zip(x.tolist(), y.tolist(), strict=True):
        py = (*world_to_robot(c, s, xi, yi), *robot_to_world(c, s, xi, yi))
        assert _frames_compiled(c, s, xi, yi) == py


def test_thesis_blend_overestimates_mid_wall_by_e17_amount() -> None:
    # E17: mid-segment (r = 1/2) u(r - 1) = u(-r) = 1/(50 pi) to first order, so the blend
    # adds (d1 + d2 - 2 dn) / (50 pi), about 0.0064 (d1 + d2), to the true distance.
    wall = np.array([[-5.0, 0.0, 5.0, 0.0]])
    p = np.array([[0.0, 0.3]])
    exact = point_segment_distance(p, wall)[0, 0]
    blend = point_segment_distance_thesis(p, wall)[0, 0]
    d12 = 2 * math.hypot(5.0, 0.3)
    assert exact == 0.3
    assert blend - exact > 0
    u = 0.5 + math.atan(-50.0) / math.pi
    np.testing.assert_allclose(blend - exact, u * (d12 - 2 * exact), rtol=1e-9)


def test_ray_cast_known_answer_and_incidence() -> None:
    wall = np.array([[2.0, -1.0, 2.0, 1.0]])
    angles = np.array([0.0, math.radians(20.0), math.pi])
    ranges, cos_inc = ray_cast(np.zeros((3, 2)), angles, wall, 5.0)
    np.testing.assert_allclose(ranges[:2], [2.0, 2.0 / math.cos(math.radians(20.0))])
    assert ranges[2] == math.inf and math.isnan(cos_inc[2])
    np.testing.assert_allclose(cos_inc[:2], [1.0, math.cos(math.radians(20.0))])


def test_wrap_angle_range() -> None:
    a = wrap_angle(np.array([math.pi, -math.pi, 3 * math.pi + 0.1, 0.2]))
    assert np.all(a >= -math.pi) and np.all(a < math.pi)
    np.testing.assert_allclose(np.cos(a), np.cos([math.pi, -math.pi, 3 * math.pi + 0.1, 0.2]))


@settings(max_examples=80, deadline=None)
@given(coord, coord, st.floats(-2, 2), st.floats(-2, 2), coord, coord, coord, coord)
def test_swept_fraction_is_the_first_contact(
    cx: float, cy: float, dx: float, dy: float, x1: float, y1: float, x2: float, y2: float
) -> None:
    seg = np.array([[x1, y1, x2, y2]])
    radius = 0.25
    c = np.array([cx, cy])
    step = np.array([dx, dy])
    d0 = point_segment_distance(c[None], seg)[0, 0]
    if d0 <= radius + 1e-6:
        return  # starting in contact is covered by the robot tests
    s = swept_circle_fraction(c, step, radius, seg)
    samples = np.linspace(0.0, s, 400)[:, None] * step + c
    # No penetration up to s...
    assert point_segment_distance(samples, seg).min() >= radius - 1e-9
    # ...and s is the first contact: just beyond it the circle would overlap the wall.
    if s < 1.0:
        beyond = c + min(1.0, s + 1e-6) * step
        assert point_segment_distance(beyond[None], seg)[0, 0] < radius + 1e-5
