"""A SOFT plan (collision slack, E16) is applied only if its first move closes on no
obstacle the robot is already within r of; otherwise the assistance brakes."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from mpcteleop.avoidance.base import Observation
from mpcteleop.avoidance.mpc import problem as mp
from mpcteleop.avoidance.mpc.assistance import closes_on
from mpcteleop.avoidance.mpc.model import build_model
from mpcteleop.presets import default_params

PARAMS = default_params()
MODEL = build_model(PARAMS.teleop, PARAMS.mpc.step_s)


def _problem(points: np.ndarray, guard: str = "any") -> mp.MpcProblem:
    t = np.linspace(-0.2, 0.0, 21)
    obs = Observation(
        t_s=0.0,
        x_s=np.zeros(3),
        xd_s=np.zeros(3),
        force_t_s=t,
        force=np.tile([-3.0, 0.0, 0.0], (t.size, 1)),
        points=points,
    )
    mpc = replace(PARAMS.mpc, soft_guard=guard)  # type: ignore[arg-type]
    return mp.build_problem(obs, MODEL, mpc, "points")


def _moves_to(x: float, y: float) -> np.ndarray:
    return np.array([[0.0, 0.0, 0.0], [x, y, 0.0]])


def test_a_move_closing_on_any_obstacle_within_r_is_refused_not_only_the_nearest() -> None:
    """Within r (0.30 m) of a point 0.20 m ahead and of one 0.27 m behind: under 'any' (the
    default), backing away from the nearest closes on the one behind (refused); sliding
    sideways or holding still closes on neither (kept); an obstacle beyond r may be
    approached, and one within r closed on down to soft_band_m inside r. The thesis
    preset's 'nearest' looks at the one ahead only."""
    r = PARAMS.mpc.radius_m
    assert PARAMS.mpc.soft_guard == "any" and PARAMS.mpc.soft_band_m == 0.025
    near = np.array([[0.20, 0.0], [-0.27, 0.0], [0.0, 1.0]])
    pr = _problem(near)
    d0 = mp.obstacle_distances(pr, np.zeros(2))
    assert pr.obstacles.shape[0] >= 2 and np.sort(d0)[1] < r  # both near points are in
    assert closes_on(pr, _moves_to(-0.05, 0.0))  # off the nearest, onto the one behind
    assert not closes_on(_problem(near, "nearest"), _moves_to(-0.05, 0.0))
    # Closing on it while staying within soft_band_m of r is kept: a robot inside r can
    # work its way out instead of being held there.
    edge = _problem(np.array([[0.20, 0.0], [-0.295, 0.0]]))
    assert not closes_on(edge, _moves_to(-0.01, 0.0))  # 0.285 m: inside the band
    assert closes_on(edge, _moves_to(-0.03, 0.0))  # 0.265 m: deeper
    for guard in ("any", "nearest"):
        pg = _problem(near, guard)
        assert closes_on(pg, _moves_to(0.05, 0.0))  # onto the nearest
        assert not closes_on(pg, _moves_to(0.0, 0.05))  # sideways: both recede
        assert not closes_on(pg, _moves_to(0.0, 0.0))
        far = _problem(np.array([[0.6, 0.0]]), guard)
        assert not closes_on(far, _moves_to(0.05, 0.0))  # beyond r: constraints rule


def test_obstacle_distances_are_the_exact_distances_for_points_and_segments() -> None:
    pts = _problem(np.array([[0.3, 0.4], [0.0, -0.5]]))
    got = np.sort(mp.obstacle_distances(pts, np.zeros(2)))
    np.testing.assert_allclose(got[:2], [0.5, 0.5])
    t = np.linspace(-0.2, 0.0, 21)
    obs = Observation(
        t_s=0.0, x_s=np.zeros(3), xd_s=np.zeros(3), force_t_s=t,
        force=np.zeros((t.size, 3)), segments=np.array([[0.4, -1.0, 0.4, 1.0]]),
    )  # fmt: skip
    seg = mp.build_problem(obs, MODEL, PARAMS.mpc, "segments")
    np.testing.assert_allclose(
        mp.obstacle_distances(seg, np.array([0.1, 5.0]))[0], np.hypot(0.3, 4.0)
    )


def test_the_nearest_point_of_a_wall_is_the_foot_of_the_perpendicular() -> None:
    """The 'nearest' guard's point (E17): on the nearest segment, at the least distance from
    the robot, and the robot-to-point direction is normal to the wall."""
    t = np.linspace(-0.2, 0.0, 21)
    walls = np.array([[0.3, -1.0, 0.5, 1.0], [-0.2, 2.0, 0.4, 2.0]])
    obs = Observation(
        t_s=0.0, x_s=np.zeros(3), xd_s=np.zeros(3), force_t_s=t,
        force=np.zeros((t.size, 3)), segments=walls,
    )  # fmt: skip
    seg = mp.build_problem(obs, MODEL, PARAMS.mpc, "segments")
    near = mp.nearest_point(seg)
    assert near is not None
    d = float(np.hypot(*near))
    assert d == pytest.approx(float(mp.obstacle_distances(seg, np.zeros(2)).min()), abs=1e-12)
    direction = walls[0, 2:] - walls[0, :2]
    assert float(near @ direction) == pytest.approx(0.0, abs=1e-12)  # normal to the wall
    cross = direction[0] * (near[1] - walls[0, 1]) - direction[1] * (near[0] - walls[0, 0])
    assert cross == pytest.approx(0.0, abs=1e-12)  # on the wall's line
