"""The sonar ring: known answers of the beam model, invariants, schedule and statistics."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Literal

import numpy as np
import pytest
from scipy import stats

from mpcteleop.params import P3DX_FRONT_SONARS, SonarParams
from mpcteleop.sonar import SonarRing, SonarSweep, transducer_poses, world_points


def exact(params: SonarParams) -> SonarParams:
    """The same ring without noise or dropouts."""
    return replace(params, noise_std_m=0.0, dropout_prob=0.0)


def specular(params: SonarParams) -> SonarParams:
    """The exact ring with wall ends silent: the specular model alone."""
    return replace(exact(params), edge_range_m=0.0)


# One transducer on the robot's axis, 0.1 m ahead of the centre, looking forward.
AXIS_UNIT = ((0.1, 0.0, 0.0),)


def sweep_once(params: SonarParams, pose: object, walls: object, seed: int = 0) -> SonarSweep:
    ring = SonarRing(params)
    _, out = ring.sweep(ring.initial_state(), np.asarray(pose), np.asarray(walls), _rng(seed))
    return out


def _rng(seed: int) -> np.random.Generator:
    return np.random.default_rng(seed)


def wall_through(
    point: tuple[float, float], normal_rad: float, half_len: float = 10.0
) -> list[float]:
    """A wall segment through ``point`` with unit normal at angle ``normal_rad``."""
    tx, ty = -math.sin(normal_rad), math.cos(normal_rad)
    px, py = point
    return [px - half_len * tx, py - half_len * ty, px + half_len * tx, py + half_len * ty]


def polygon_room(radius: float, n: int = 64) -> np.ndarray:
    a = np.linspace(0.0, 2.0 * math.pi, n + 1)
    x, y = radius * np.cos(a), radius * np.sin(a)
    return np.stack([x[:-1], y[:-1], x[1:], y[1:]], axis=1)


def rigid(points: np.ndarray, angle: float, shift: np.ndarray) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.asarray(points @ np.array([[c, s], [-s, c]]) + shift)


# --- known answers ------------------------------------------------------------------------


def test_facing_wall_p3dx_centre_beams() -> None:
    d = 1.0  # wall x = d in front of the robot at the origin
    out = sweep_once(exact(SonarParams()), [0.0, 0.0, 0.0], [[d, -3.0, d, 3.0]])
    # Units 3 and 4 sit at x = 0.166 m, +-10 deg: their cones contain the wall normal.
    assert out.ranges[3] == pytest.approx(d - 0.166, abs=1e-12)
    assert out.ranges[4] == pytest.approx(d - 0.166, abs=1e-12)
    # Thesis mode (4.15): every echo lies at range S_j along alpha_j from the robot centre.
    heading = np.radians([u[2] for u in P3DX_FRONT_SONARS])
    ok = np.isfinite(out.ranges)
    assert ok.sum() >= 4
    np.testing.assert_allclose(out.points[ok, 0], out.ranges[ok] * np.cos(heading[ok]))
    np.testing.assert_allclose(out.points[ok, 1], out.ranges[ok] * np.sin(heading[ok]))
    assert np.all(np.isnan(out.points[~ok]))


@pytest.mark.parametrize("theta", [0.0, 0.7, -2.5])
def test_facing_wall_points_by_mode(theta: float) -> None:
    d, y_off = 1.3, 0.05
    units = ((0.1, y_off, 0.0),)
    c, s = math.cos(theta), math.sin(theta)
    centre = np.array([0.4, -0.2])
    # The wall is perpendicular to the robot heading, at distance d from its centre.
    wall = wall_through((centre[0] + d * c, centre[1] + d * s), theta)
    pose = [centre[0], centre[1], theta]
    sensor = sweep_once(exact(SonarParams(units=units, mode="sensor")), pose, [wall])
    thesis = sweep_once(exact(SonarParams(units=units, mode="thesis")), pose, [wall])
    assert sensor.ranges[0] == pytest.approx(d - 0.1, abs=1e-12)
    assert thesis.ranges[0] == sensor.ranges[0]
    # Sensor mode: on the wall line, at the transducer's lateral offset.
    along = (sensor.points[0] - centre) @ np.array([c, s])
    across = (sensor.points[0] - centre) @ np.array([-s, c])
    assert along == pytest.approx(d, abs=1e-12)
    assert across == pytest.approx(y_off, abs=1e-12)
    # Thesis mode: robot centre + range along the beam (E13), 0.1 m short of the wall.
    np.testing.assert_allclose(thesis.points[0], centre + (d - 0.1) * np.array([c, s]), atol=1e-12)


def test_max_range_is_measured_from_the_transducer() -> None:
    params = exact(SonarParams(units=AXIS_UNIT))
    inside = sweep_once(params, [0, 0, 0], [[0.1 + 1.69, -2, 0.1 + 1.69, 2]])
    beyond = sweep_once(params, [0, 0, 0], [[0.1 + 1.71, -2, 0.1 + 1.71, 2]])
    assert inside.ranges[0] == pytest.approx(1.69)
    assert np.isposinf(beyond.ranges[0])
    assert np.all(np.isnan(beyond.points))
    assert beyond.fired[0]


def test_no_walls_no_echo() -> None:
    out = sweep_once(SonarParams(), [1.0, 2.0, 0.3], np.zeros((0, 4)))
    assert out.fired.all()
    assert np.isposinf(out.ranges).all()
    assert out.echoes().shape == (0, 2)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_specular_miss_follows_the_cone_edge(sign: float) -> None:
    # Cone +-15 deg, 7 rays 5 deg apart, max incidence 60 deg. A wall whose normal makes an
    # angle phi with the beam axis meets the ray at beta with incidence |phi - beta|, at
    # range D cos(phi) / cos(phi - beta) for a wall D ahead of the transducer on the axis.
    params = exact(SonarParams(units=AXIS_UNIT, max_incidence_deg=60.0))
    D = 1.0
    # phi = 72: only the edge ray (beta = 15, incidence 57 deg) returns; beta = 10 is at 62.
    phi = sign * math.radians(72.0)
    out = sweep_once(params, [0, 0, 0], [wall_through((0.1 + D, 0.0), phi)])
    expected = D * math.cos(phi) / math.cos(math.radians(72.0 - 15.0))
    assert out.ranges[0] == pytest.approx(expected, abs=1e-12)
    # phi = 80: the least incidence in the cone is 65 deg, so the whole beam misses.
    phi = sign * math.radians(80.0)
    out = sweep_once(params, [0, 0, 0], [wall_through((0.1 + D, 0.0), phi)])
    assert np.isposinf(out.ranges[0])


def test_nearest_returning_ray_wins_over_nearer_specular_hits() -> None:
    # A far head-on wall (1.0 m from the transducer) and a near wall that the rays at
    # -15..-5 deg strike first, all at incidences above 60 deg.
    params = specular(SonarParams(units=AXIS_UNIT, max_incidence_deg=60.0))
    far = [1.1, -2.0, 1.1, 2.0]

    def ray_point(beta_deg: float, r: float) -> list[float]:
        b = math.radians(beta_deg)
        return [0.1 + r * math.cos(b), r * math.sin(b)]

    near = ray_point(-17.0, 0.4) + ray_point(-2.5, 0.9)
    out = sweep_once(params, [0, 0, 0], [far, near])
    assert out.ranges[0] == pytest.approx(1.0, abs=1e-12)


def test_specular_wall_occludes_what_is_behind() -> None:
    # Max incidence 40 deg; a long wall with normal at 65 deg to the axis meets every ray of
    # the +-15 deg cone at 50..80 deg: no echo, and the head-on wall behind stays hidden.
    params = specular(SonarParams(units=AXIS_UNIT, max_incidence_deg=40.0))
    occluder = wall_through((0.6, 0.0), math.radians(65.0), half_len=3.0)
    behind = [1.5, -3.0, 1.5, 3.0]
    assert sweep_once(params, [0, 0, 0], [behind]).ranges[0] == pytest.approx(1.4)
    assert np.isposinf(sweep_once(params, [0, 0, 0], [occluder, behind]).ranges[0])


def test_world_points_kernel() -> None:
    units = transducer_poses(P3DX_FRONT_SONARS)
    pose = np.array([0.3, -1.0, 2.0])
    ranges = np.linspace(0.2, 1.6, 8)
    ranges[2] = np.nan
    thesis = world_points(pose, ranges, units, "thesis")
    sensor = world_points(pose, ranges, units, "sensor")
    c, s = math.cos(pose[2]), math.sin(pose[2])
    rotated = units[:, :2] @ np.array([[c, s], [-s, c]])
    np.testing.assert_allclose(sensor - thesis, np.where(np.isnan(thesis), np.nan, rotated))
    np.testing.assert_allclose(np.hypot(*(thesis - pose[:2]).T), ranges)
    assert np.isnan(thesis[2]).all() and np.isnan(sensor[2]).all()
    with pytest.raises(ValueError):
        world_points(pose, ranges[:3], units, "thesis")


# --- invariants ---------------------------------------------------------------------------


def clutter() -> tuple[np.ndarray, np.ndarray]:
    walls = np.vstack(
        [
            polygon_room(1.4, 12),
            [[0.5, 0.4, 0.9, -0.1], [-0.3, 0.8, 0.2, 0.9], [0.7, -0.6, 0.6, -0.9]],
        ]
    )
    return walls, np.array([0.1, -0.05, 0.4])


@pytest.mark.parametrize("mode", ["thesis", "sensor"])
def test_rigid_motion_equivariance(mode: Literal["thesis", "sensor"]) -> None:
    params = SonarParams(mode=mode, noise_std_m=0.01, dropout_prob=0.1)
    walls, pose = clutter()
    ref = sweep_once(params, pose, walls, seed=7)
    assert np.isfinite(ref.ranges).sum() >= 5
    for angle, shift in [(1.1, np.array([3.0, -2.0])), (-2.9, np.array([-40.0, 12.5]))]:
        moved_walls = np.hstack(
            [rigid(walls[:, :2], angle, shift), rigid(walls[:, 2:], angle, shift)]
        )
        moved_pose = np.concatenate([rigid(pose[None, :2], angle, shift)[0], [pose[2] + angle]])
        out = sweep_once(params, moved_pose, moved_walls, seed=7)
        np.testing.assert_allclose(out.ranges, ref.ranges, atol=1e-9)
        np.testing.assert_allclose(out.points, rigid(ref.points, angle, shift), atol=1e-9)


def test_yaw_plus_two_pi_changes_nothing() -> None:
    walls, pose = clutter()
    params = SonarParams(mode="sensor")
    ref = sweep_once(params, pose, walls, seed=3)
    for k in (-1, 1, 3):
        out = sweep_once(params, pose + np.array([0.0, 0.0, 2.0 * math.pi * k]), walls, seed=3)
        np.testing.assert_allclose(out.ranges, ref.ranges, atol=1e-9)
        np.testing.assert_allclose(out.points, ref.points, atol=1e-9)


def test_walls_beyond_reach_change_nothing() -> None:
    walls, pose = clutter()
    far = polygon_room(5.0, 16)
    params = exact(SonarParams())
    a = sweep_once(params, pose, walls)
    b = sweep_once(params, pose, np.vstack([walls, far]))
    np.testing.assert_array_equal(a.ranges, b.ranges)


# --- determinism and schedule -------------------------------------------------------------


def test_same_seed_same_sweeps() -> None:
    walls, pose = clutter()
    params = SonarParams(noise_std_m=0.05, dropout_prob=0.3)
    runs = []
    for seed in (11, 11, 12):
        rng = _rng(seed)
        ring = SonarRing(params)
        state = ring.initial_state()
        rows = []
        for _ in range(5):
            state, out = ring.sweep(state, pose, walls, rng)
            rows.append(out.ranges)
        runs.append(np.array(rows))
    np.testing.assert_array_equal(runs[0], runs[1])
    assert not np.array_equal(runs[0], runs[2], equal_nan=True)


def test_sequential_fires_each_transducer_once_per_cycle() -> None:
    walls, pose = clutter()
    seq = SonarRing(exact(SonarParams(schedule="sequential")))
    everything = sweep_once(exact(SonarParams()), pose, walls)
    state = seq.initial_state()
    rng = _rng(0)
    fired = []
    for call in range(16):
        state, out = seq.sweep(state, pose, walls, rng)
        assert out.fired.sum() == 1
        k = int(np.flatnonzero(out.fired)[0])
        assert k == call % 8
        assert np.isnan(np.delete(out.ranges, k)).all()
        np.testing.assert_array_equal(out.ranges[k], everything.ranges[k])
        fired.append(k)
    assert sorted(fired[:8]) == list(range(8)) and fired[8:] == fired[:8]
    assert state == seq.initial_state()


def test_all_schedule_keeps_its_state_and_rejects_bad_input() -> None:
    ring = SonarRing(SonarParams())
    state = ring.initial_state()
    new_state, out = ring.sweep(state, [0, 0, 0], np.zeros((0, 4)), _rng(0))
    assert new_state == state and out.fired.all()
    with pytest.raises(ValueError):
        out.ranges[0] = 1.0  # the sweep's arrays are read-only
    with pytest.raises(ValueError):
        ring.sweep(state, [0, 0, np.nan], np.zeros((0, 4)), _rng(0))
    with pytest.raises(ValueError):
        ring.sweep(type(state)(next_unit=8), [0, 0, 0], np.zeros((0, 4)), _rng(0))


# --- statistics ---------------------------------------------------------------------------


def room_sweeps(params: SonarParams, n_sweeps: int, seed: int) -> np.ndarray:
    """Ranges (n_sweeps, 8) in a round room of radius 1 m: every beam sees a wall."""
    ring = SonarRing(params)
    walls = polygon_room(1.0)
    state, rng = ring.initial_state(), _rng(seed)
    rows = []
    for _ in range(n_sweeps):
        state, out = ring.sweep(state, [0.05, 0.0, 0.2], walls, rng)
        rows.append(out.ranges)
    return np.array(rows)


@pytest.mark.parametrize("p", [0.02, 0.1])
def test_dropout_rate(p: float) -> None:
    assert np.isfinite(room_sweeps(exact(SonarParams()), 1, 0)).all()
    ranges = room_sweeps(SonarParams(noise_std_m=0.0, dropout_prob=p), 1000, 5)
    n = ranges.size
    rate = np.isposinf(ranges).mean()
    assert abs(rate - p) < 4.5 * math.sqrt(p * (1 - p) / n)


def test_noise_std() -> None:
    sigma = 0.02
    truth = room_sweeps(exact(SonarParams()), 1, 0)[0]
    ranges = room_sweeps(SonarParams(noise_std_m=sigma, dropout_prob=0.0), 500, 9)
    residual = (ranges - truth).ravel()
    n = residual.size
    statistic = float(np.sum(residual**2) / sigma**2)  # chi-square with n degrees of freedom
    alpha = 1e-6
    assert stats.chi2.ppf(alpha / 2, n) < statistic < stats.chi2.ppf(1 - alpha / 2, n)
    assert abs(residual.mean()) < 5.0 * sigma / math.sqrt(n)


# -- wall ends (edge diffraction) ---------------------------------------------------------

EDGES = exact(SonarParams(units=AXIS_UNIT, edge_range_m=1.0))


def _edge_on(end_x: float, end_y: float = 0.0) -> list[list[float]]:
    """A wall starting at (end_x, end_y) and running straight away along +x: the axis
    beam meets it edge-on (incidence 90 degrees)."""
    return [[end_x, end_y, end_x + 3.0, end_y]]


def test_a_jamb_met_edge_on_is_silent_as_a_wall_and_heard_as_an_edge() -> None:
    walls = _edge_on(0.8, 0.05)
    silent = sweep_once(specular(EDGES), [0.0, 0.0, 0.0], walls)
    heard = sweep_once(EDGES, [0.0, 0.0, 0.0], walls)
    assert np.isposinf(silent.ranges[0])
    assert heard.ranges[0] == pytest.approx(math.hypot(0.8 - 0.1, 0.05), abs=1e-12)


@pytest.mark.parametrize(
    ("end", "pose_theta", "why"),
    [
        ((1.2, 0.0), 0.0, "beyond edge_range_m from the transducer"),
        ((0.6, 0.6), 0.0, "45 degrees off the axis, outside the 15 degree half-cone"),
        ((0.7, 0.0), math.pi, "behind the transducer"),
    ],
)
def test_an_edge_out_of_range_or_cone_is_not_heard(
    end: tuple[float, float], pose_theta: float, why: str
) -> None:
    out = sweep_once(EDGES, [0.0, 0.0, pose_theta], _edge_on(*end))
    assert np.isposinf(out.ranges[0]), why


def test_an_edge_behind_a_wall_is_hidden() -> None:
    # A wall end at 0.8 m, behind a wall struck at 80 degrees of incidence (silent itself).
    screen = wall_through((0.5, 0.0), math.radians(80.0), half_len=1.0)  # its ends: far off
    walls = [*_edge_on(0.8), screen]
    assert np.isposinf(sweep_once(specular(EDGES), [0, 0, 0], [screen]).ranges[0])
    assert np.isposinf(sweep_once(EDGES, [0.0, 0.0, 0.0], walls).ranges[0])
    assert sweep_once(EDGES, [0.0, 0.0, 0.0], walls[:1]).ranges[0] == pytest.approx(0.7)


def test_a_joint_of_a_straight_wall_is_no_edge_but_a_corner_is() -> None:
    # Two collinear pieces met at (0.8, 0): one straight wall, silent edge-on.
    straight = [[0.8, 0.0, 2.0, 0.0], [-1.0, 0.0, 0.8, 0.0]]
    grazed = sweep_once(EDGES, [0.0, -0.05, math.radians(3.0)], straight)
    assert np.isposinf(grazed.ranges[0])
    # The same joint turned into a corner by bending the second piece by 30 degrees.
    bend = [0.8, 0.0, 0.8 - math.cos(math.radians(30)), math.sin(math.radians(30))]
    corner = sweep_once(EDGES, [0.0, -0.05, math.radians(3.0)], [straight[0], bend])
    assert np.isfinite(corner.ranges[0])
