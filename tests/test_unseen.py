"""No data, no go (E21): virtual obstacles over the sector behind the sonar ring."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from mpcteleop.avoidance.base import Observation
from mpcteleop.avoidance.mpc.assistance import MpcAssistance
from mpcteleop.avoidance.mpc.unseen import field_of_view_half_rad, unseen_obstacles
from mpcteleop.avoidance.registry import make_assist
from mpcteleop.config import preset
from mpcteleop.geometry import point_segment_distance
from mpcteleop.params import SystemParams
from mpcteleop.sim.loop import run
from mpcteleop.sim.operators import CarelessOperator
from mpcteleop.sim.world import World
from mpcteleop.sonar import transducer_poses


def _bearings(pose: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Bearing of world points relative to the heading, in [0, 2 pi)."""
    a = np.arctan2(xy[:, 1] - pose[1], xy[:, 0] - pose[0]) - pose[2]
    return np.mod(a, 2.0 * math.pi)


def test_p3dx_ring_sees_105_degrees_either_side() -> None:
    p = preset("thesis").sonar
    fov = field_of_view_half_rad(transducer_poses(p.units), math.radians(p.beam_width_deg))
    assert fov == pytest.approx(math.radians(105.0))


@pytest.mark.parametrize("theta", [0.0, 1.0, -2.5, 1.0 + 2.0 * math.pi])
def test_points_lie_on_the_arc_over_the_unseen_sector_only(theta: float) -> None:
    pose = np.array([1.5, -0.7, theta])
    fov, d = math.radians(105.0), 0.35
    pts = unseen_obstacles(pose, "points", d, fov)
    np.testing.assert_allclose(np.hypot(*(pts - pose[:2]).T), d, rtol=1e-12)
    b = _bearings(pose, pts)
    assert b.min() == pytest.approx(fov) and b.max() == pytest.approx(2 * math.pi - fov)
    # Dense enough that a circle of radius r < d cannot pass between neighbours.
    gaps = np.hypot(*np.diff(pts, axis=0).T)
    assert gaps.max() <= 0.04 + 1e-12


@pytest.mark.parametrize("side", [1.0, -1.0])
def test_the_view_is_set_by_the_outermost_sonar_on_either_side(side: float) -> None:
    """The seen sector is symmetric about the heading (module notes): half a ring, on the
    left or on the right, sees as far round as its outermost sonar plus half a beam."""
    p = preset("thesis").sonar
    units = transducer_poses(p.units)
    half = units[side * units[:, 2] >= 0.0]
    beam = math.radians(p.beam_width_deg)
    fov = field_of_view_half_rad(half, beam)
    assert fov == pytest.approx(math.radians(90.0) + 0.5 * beam)
    assert fov == field_of_view_half_rad(half * np.array([1.0, -1.0, -1.0]), beam)


def test_yaw_plus_two_pi_changes_nothing() -> None:
    pose = np.array([0.3, 0.2, 0.8])
    turned = pose + np.array([0.0, 0.0, 2.0 * math.pi])
    for kind in ("points", "segments"):
        a = unseen_obstacles(pose, kind, 0.35, math.radians(105.0))
        b = unseen_obstacles(turned, kind, 0.35, math.radians(105.0))
        np.testing.assert_allclose(a, b, atol=1e-12)


def test_chords_keep_the_distance_at_their_midpoints() -> None:
    pose = np.array([0.0, 0.0, 0.4])
    d = 0.35
    segs = unseen_obstacles(pose, "segments", d, math.radians(105.0))
    assert segs.shape[1] == 4 and segs.shape[0] >= 7
    dist = point_segment_distance(pose[None, :2], segs)[0]
    np.testing.assert_allclose(dist, d, rtol=1e-12)  # the nearest point of each chord
    mids = 0.5 * (segs[:, :2] + segs[:, 2:])
    b = _bearings(pose, mids)
    assert np.all((b > math.radians(105.0)) & (b < 2 * math.pi - math.radians(105.0)))
    # Consecutive chords share their end points: no gap in the virtual wall.
    np.testing.assert_allclose(segs[1:, :2], segs[:-1, 2:], atol=1e-12)


def test_a_ring_that_sees_everything_leaves_nothing_unseen() -> None:
    assert unseen_obstacles(np.zeros(3), "points", 0.35, math.pi).shape == (0, 2)
    assert unseen_obstacles(np.zeros(3), "segments", 0.35, math.pi).shape == (0, 4)


def _backward_push(t_hist: np.ndarray) -> Observation:
    """Robot at the origin facing +x, reversing at 0.3 m/s, the hand pulling back 4 N."""
    return Observation(
        t_s=0.0,
        x_s=np.zeros(3),
        xd_s=np.array([-0.3, 0.0, 0.0]),
        force_t_s=t_hist,
        force=np.tile([-4.0, 0.0, 0.0], (t_hist.size, 1)),
    )


@pytest.mark.parametrize("kind", ["points", "segments"])
def test_occupied_policy_keeps_the_plan_out_of_the_blind_rear(kind: str) -> None:
    base = preset("default")
    t = np.linspace(-0.2, 0.0, 21)
    free = MpcAssistance(replace(base, mpc=replace(base.mpc, unseen="free")), kind)
    blocked = MpcAssistance(base, kind)
    back_free = -free.step(_backward_push(t)).predicted[:, 0].min()
    cmd = blocked.step(_backward_push(t))
    back_blocked = -cmd.predicted[:, 0].min()
    # Free space: the plan follows the operator backward; occupied: at most the margin.
    assert back_free > 0.3
    assert back_blocked <= base.mpc.unseen_margin_m + 2e-3
    # The correction pushes forward: the operator feels the blind rear as a wall.
    assert cmd.c_d[0] > 0.0


def _reversed_m(params: SystemParams) -> float:
    """How far a careless operator pulling back 4 N for 6 s reverses the robot under
    mpc-points, with a wall 2 m behind it that no sonar sees."""
    world = World(name="pulled-back", walls=np.array([[-2.0, -2.0, -2.0, 2.0]]), start=np.zeros(3))
    op = CarelessOperator(replace(params.operator, push=(-4.0, 0.0, 0.0)), 0.0)
    trace = run(world, params, make_assist("mpc-points", params), op, 6.0, 5)
    return float(-trace["x_s"][:, 0].min())


def test_the_held_arc_bounds_the_whole_way_back_at_the_fast_solve_rate() -> None:
    """E30: re-solved every 20 ms, an arc centred on each solve's pose lets the robot creep
    back a margin per solve; held where the robot backed away from, it allows one margin."""
    p = preset("default")
    assert p.sim.solve_period_ticks * p.sim.tick_s < p.mpc.step_s  # the fast rate is on
    held = _reversed_m(p)
    moving = _reversed_m(replace(p, mpc=replace(p.mpc, unseen_anchor="solve")))
    assert held <= p.mpc.unseen_margin_m + 0.01
    assert moving > 4.0 * p.mpc.unseen_margin_m


@pytest.mark.parametrize("kind", ["points", "segments"])
def test_reset_forgets_the_held_arc(kind: str) -> None:
    """A run starts with no arc held (E30): after ``reset`` an assistance that held its arc
    at the origin answers a robot 3 m behind that point, reversing, exactly as a new one
    does, with the arc behind the robot, not 3 m ahead of it where the old run left it."""
    p = preset("default")
    t = np.linspace(-0.2, 0.0, 21)
    used = MpcAssistance(p, kind)
    used.step(_backward_push(t))
    used.reset()
    elsewhere = replace(_backward_push(t), x_s=np.array([-3.0, 0.0, 0.0]))
    again, fresh = used.step(elsewhere), MpcAssistance(p, kind).step(elsewhere)
    np.testing.assert_array_equal(again.c_d, fresh.c_d)
    np.testing.assert_array_equal(again.predicted, fresh.predicted)
    assert -3.0 - again.predicted[:, 0].min() <= p.mpc.unseen_margin_m + 2e-3
