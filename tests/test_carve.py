"""Free-space carving (E25): a beam's inner cone up to its echo holds no wall."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from mpcteleop.config import preset
from mpcteleop.mapping.adapters import SegmentsModel
from mpcteleop.mapping.carve import carve_segments
from mpcteleop.sonar import SonarRing, transducer_poses, world_points

HALF, INC, TOL = math.radians(5.0), math.radians(60.0), 0.05
ORIGIN, AXIS = np.zeros((1, 2)), np.array([[1.0, 0.0]])


def _length(segs: np.ndarray) -> float:
    return float(np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1]).sum())


def test_a_wall_the_beam_saw_through_loses_exactly_the_inner_cone() -> None:
    wall = np.array([[1.0, -1.0, 1.0, 1.0]])  # across the beam, 1 m ahead
    out = carve_segments(wall, ORIGIN, AXIS, np.array([1.5]), HALF, INC, TOL)
    half = math.tan(HALF)  # the cone's half-width where it crosses the wall
    np.testing.assert_allclose(out, [[1.0, -1.0, 1.0, -half], [1.0, half, 1.0, 1.0]], atol=1e-12)


def test_the_wall_that_echoed_is_kept() -> None:
    wall = np.array([[1.0, -1.0, 1.0, 1.0]])
    # The echo came from the wall itself, with range noise under the tolerance.
    for r in (1.0, 1.0 + 0.8 * TOL):
        np.testing.assert_array_equal(
            carve_segments(wall, ORIGIN, AXIS, np.array([r]), HALF, INC, TOL), wall
        )


def test_silence_says_nothing_past_the_incidence_limit() -> None:
    # A wall nearly along the beam (incidence ~ 84 degrees) reflects the pulse away: the beam
    # seeing beyond it is no evidence against it.
    glancing = np.array([[0.5, -0.05, 2.0, 0.1]])
    out = carve_segments(glancing, ORIGIN, AXIS, np.array([3.0]), HALF, INC, TOL)
    np.testing.assert_array_equal(out, glancing)
    # Turned to face the beam, the same wall is cut.
    facing = np.array([[1.0, -0.5, 1.2, 0.5]])
    assert _length(carve_segments(facing, ORIGIN, AXIS, np.array([3.0]), HALF, INC, TOL)) < (
        _length(facing) - 0.1
    )


def test_a_beam_without_an_echo_is_no_evidence() -> None:
    wall = np.array([[1.0, -1.0, 1.0, 1.0]])  # a dropout must not open a real wall
    out = carve_segments(wall, ORIGIN, AXIS, np.array([np.nan]), HALF, INC, TOL)
    np.testing.assert_array_equal(out, wall)


def test_short_remnants_between_cuts_are_dropped() -> None:
    wall = np.array([[1.0, -0.15, 1.0, 0.15]])  # a 0.3 m phantom, 1 m ahead
    axes = np.array([[math.cos(a), math.sin(a)] for a in (-0.1, 0.1)])
    out = carve_segments(wall, np.zeros((2, 2)), axes, np.array([2.0, 2.0]), HALF, INC, TOL)
    # Cuts of about +-8.8 cm about y = +-10 cm leave 2.6 cm in the middle: dropped.
    assert out.shape == (0, 4)
    one = carve_segments(wall, np.zeros((1, 2)), axes[:1], np.array([2.0]), HALF, INC, TOL)
    assert one.shape == (1, 4) and -0.02 < one[0, 1] < 0.0 and one[0, 3] == 0.15  # one cut


def test_the_simulated_ring_never_carves_the_walls_it_sees() -> None:
    """The property that keeps carving safe: echoes of real walls never cut real walls.

    A room with a pillar, swept by the simulated ring (noise, dropouts, the incidence
    limit, echoes placed from the transducers) from 200 random poses."""
    sonar = replace(preset("default").sonar, mode="sensor")
    ring, rng = SonarRing(sonar), np.random.default_rng(3)
    units = transducer_poses(sonar.units)
    walls = np.array([
        [0.0, 0.0, 4.0, 0.0], [4.0, 0.0, 4.0, 3.0], [4.0, 3.0, 0.0, 3.0], [0.0, 3.0, 0.0, 0.0],
        [2.0, 1.2, 2.4, 1.2], [2.4, 1.2, 2.4, 1.6], [2.4, 1.6, 2.0, 1.6], [2.0, 1.6, 2.0, 1.2],
    ])  # fmt: skip
    state = ring.initial_state()
    origins, axes, ranges = [], [], []
    while len(ranges) < 200:
        pose = np.array([rng.uniform(0.4, 3.6), rng.uniform(0.4, 2.6), rng.uniform(-3.1, 3.1)])
        if 1.6 < pose[0] < 2.8 and 0.8 < pose[1] < 2.0:
            continue  # inside or against the pillar
        state, sweep = ring.sweep(state, pose, walls, rng)
        heading = pose[2] + units[:, 2]
        origins.append(world_points(pose, np.zeros(len(units)), units, "sensor"))
        axes.append(np.column_stack([np.cos(heading), np.sin(heading)]))
        ranges.append(np.where(np.isfinite(sweep.points[:, 0]), sweep.ranges, np.nan))
    o, u, r = np.vstack(origins), np.vstack(axes), np.concatenate(ranges)
    assert np.isfinite(r).sum() > 500  # the evidence is there
    out = carve_segments(walls, o, u, r, HALF, INC, TOL)
    # No wall is split, and none loses more than a few millimetres at a corner: the
    # simulated beam is 7 rays, and a corner between two of them goes unseen.
    assert out.shape == walls.shape
    np.testing.assert_allclose(out, walls, atol=0.01)
    # The same beams do carve a phantom chord across the room.
    chord = np.array([[0.5, 0.5, 3.5, 2.5]])
    assert _length(carve_segments(chord, o, u, r, HALF, INC, TOL)) < 0.5 * _length(chord)


def test_the_adapter_hands_out_carved_segments_and_keeps_the_stack() -> None:
    params = preset("default")
    assert params.mapper.carve
    params = replace(params, mapper=replace(params.mapper, extractor="thesis", echo_points=False))
    model = SegmentsModel(params)
    phantom = np.array([[1.0, -1.0, 1.0, 1.0]])
    model.stored = lambda: phantom.copy()  # type: ignore[method-assign]
    assert model.segments().shape == (1, 4)  # no evidence yet
    # The robot at the origin facing +x: its front beams echo 1.5 m away, past the phantom.
    pose = np.zeros(3)
    units = transducer_poses(params.sonar.units)
    ranges = np.full(len(units), 1.5)
    model.push(world_points(pose, ranges, units, params.sonar.mode), pose)
    assert _length(model.segments()) < _length(phantom) - 0.05
    off = SegmentsModel(replace(params, mapper=replace(params.mapper, carve=False)))
    off.stored = lambda: phantom.copy()  # type: ignore[method-assign]
    off.push(world_points(pose, ranges, units, params.sonar.mode), pose)
    np.testing.assert_array_equal(off.segments(), phantom)


def test_segments_out_of_the_beams_reach_are_skipped_not_lost() -> None:
    """The bounding-box shortcut changes nothing: the same pieces as clearing every segment.

    The reference adds one beam far away, looking away from every segment, with a range
    that puts every segment inside the beams' reach: it cuts nothing, but no segment is
    skipped."""
    rng = np.random.default_rng(7)
    segs = np.hstack([rng.uniform(-6, 6, (60, 2)), rng.uniform(-6, 6, (60, 2))])
    o = rng.uniform(-1, 1, (40, 2))
    a = rng.uniform(-np.pi, np.pi, 40)
    u, r = np.column_stack([np.cos(a), np.sin(a)]), rng.uniform(0.3, 1.7, 40)
    got = carve_segments(segs, o, u, r, HALF, INC, TOL)
    far_o = np.vstack([o, [100.0, 100.0]])
    far_u, far_r = np.vstack([u, [1.0, 0.0]]), np.append(r, 300.0)
    want = carve_segments(segs, far_o, far_u, far_r, HALF, INC, TOL)

    def rows(x: np.ndarray) -> np.ndarray:
        return x[np.lexsort(x.T[::-1])]

    np.testing.assert_array_equal(rows(got), rows(want))
    assert _length(got) < _length(segs)  # the beams cut some segments
    lo, hi = o.min(axis=0) - r.max(), o.max(axis=0) + r.max()
    outside = np.any(
        (np.minimum(segs[:, :2], segs[:, 2:]) > hi) | (np.maximum(segs[:, :2], segs[:, 2:]) < lo),
        axis=1,
    )
    assert outside.sum() >= 10  # and the shortcut skips others
