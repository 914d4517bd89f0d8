"""Unexplained echoes are obstacles to mpc-lines until a segment explains them."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from mpcteleop.avoidance.registry import make_assist
from mpcteleop.config import preset
from mpcteleop.geometry import point_segment_distance, split_point_rows
from mpcteleop.mapping.adapters import SegmentsModel
from mpcteleop.params import ConfigError, SystemParams
from mpcteleop.sim.loop import run
from mpcteleop.sim.operators import CarelessOperator
from mpcteleop.sim.world import World
from mpcteleop.sonar import transducer_poses, world_points

POSE = np.zeros(3)


def _model(echo_points: bool, **mapper: object) -> tuple[SegmentsModel, SystemParams]:
    """The default preset's segment model, uncarved, with the whole point memory (4.17) at
    any range and a 0.1 m tolerance unless ``mapper`` says otherwise."""
    p = preset("default")
    plain: dict[str, object] = {"echo_sweeps": None, "echo_near_m": None, "echo_explained_m": 0.1}
    fields = plain | {"echo_points": echo_points, "carve": False} | mapper
    p = replace(p, mapper=replace(p.mapper, **fields))  # type: ignore[arg-type]
    return SegmentsModel(p), p


def _sweep(params: SystemParams, ranges: np.ndarray) -> np.ndarray:
    units = transducer_poses(params.sonar.units)
    return world_points(POSE, ranges, units, params.sonar.mode)


def test_a_first_sweep_is_handed_out_as_points_before_any_segment_exists() -> None:
    model, p = _model(True)
    ranges = np.array([np.nan, 0.6, 0.5, 0.45, 0.45, np.nan, np.nan, np.nan])
    sweep = _sweep(p, ranges)
    model.push(sweep, POSE)
    assert model.stored().shape[0] == 0  # far fewer than n_thr votes: no segment
    got = model.segments()
    echoes = sweep[np.isfinite(sweep[:, 0])]
    assert got.shape == (4, 4)
    np.testing.assert_array_equal(got[:, :2], got[:, 2:])  # zero length: points (E10)
    np.testing.assert_array_equal(got[:, :2], echoes)
    off, _ = _model(False)
    off.push(sweep, POSE)
    assert off.segments().shape == (0, 4)


def test_echoes_a_segment_explains_are_not_repeated() -> None:
    model, p = _model(True, echo_explained_m=0.1)
    wall = np.array([[1.0, -2.0, 1.0, 2.0]])
    model.stored = lambda: wall.copy()  # type: ignore[method-assign]
    on_wall = np.array([[1.03, -0.5], [0.98, 0.0], [1.09, 0.4]])
    off_wall = np.array([[0.85, 0.2], [1.6, 3.0]])
    sweep = np.full((len(p.sonar.units), 2), np.nan)
    sweep[:5] = np.vstack([on_wall, off_wall])
    model.push(sweep, POSE)
    got = model.segments()
    np.testing.assert_array_equal(got[:1], wall)
    np.testing.assert_array_equal(got[1:, :2], off_wall)


def test_the_echo_memory_forgets_after_n_sample_sweeps() -> None:
    model, p = _model(True)
    ranges = np.full(len(p.sonar.units), 0.8)
    model.push(_sweep(p, ranges), POSE)
    silent = np.full((len(p.sonar.units), 2), np.nan)
    for _ in range(p.mapper.n_sample - 1):
        model.push(silent, POSE)
    assert model.segments().shape[0] == len(p.sonar.units)  # still in the memory (4.17)
    model.push(silent, POSE)
    assert model.segments().shape[0] == 0


def test_echo_sweeps_keeps_the_latest_sweeps_and_echo_near_m_the_echoes_near_the_robot() -> None:
    """echo_sweeps = 2: a sweep's echoes are handed out for two sweeps, not n_sample; with
    echo_near_m = 0.7 only the echoes within 0.7 m of the robot's latest pose are."""
    model, p = _model(True, echo_sweeps=2)
    ranges = np.full(len(p.sonar.units), 0.8)
    silent = np.full((len(p.sonar.units), 2), np.nan)
    model.push(_sweep(p, ranges), POSE)
    model.push(silent, POSE)
    assert model.segments().shape[0] == len(p.sonar.units)
    model.push(silent, POSE)
    assert model.segments().shape[0] == 0
    near, _ = _model(True, echo_near_m=0.7)
    sweep = _sweep(p, np.linspace(0.2, 0.9, len(p.sonar.units)))
    near.push(sweep, POSE)
    d = np.hypot(sweep[:, 0], sweep[:, 1])
    assert 0 < (d <= 0.7).sum() < d.size
    np.testing.assert_array_equal(near.segments()[:, :2], sweep[d <= 0.7])
    moved = np.array([1.0, 0.0, 0.0])  # the robot's latest pose, not the sweep's, decides
    near.push(silent, moved)
    d_moved = np.hypot(sweep[:, 0] - 1.0, sweep[:, 1])
    np.testing.assert_array_equal(near.segments()[:, :2], sweep[d_moved <= 0.7])
    with pytest.raises(ConfigError, match="echo_sweeps"):
        replace(p.mapper, echo_sweeps=p.mapper.n_sample + 1)
    with pytest.raises(ConfigError, match="echo_near_m"):
        replace(p.mapper, echo_near_m=0.0)


def _box_ahead(params: SystemParams) -> bool:
    """Whether mpc-lines lets a careless 5 N push drive the robot into a box whose corner
    is 0.45 m ahead and 0.1 m to the side of the start: seen from the first sweep, by too
    few echoes for Table 5.3 to store a segment before the robot gets there."""
    x0, y0, x1, y1 = 0.45, 0.1, 0.85, 0.6
    walls = np.array([[x0, y0, x1, y0], [x1, y0, x1, y1], [x1, y1, x0, y1], [x0, y1, x0, y0]])
    world = World(name="box-ahead", walls=walls, start=np.zeros(3))
    op = CarelessOperator(replace(params.operator, push=(5.0, 0.0, 0.0)), 0.0)
    trace = run(world, params, make_assist("mpc-lines", params), op, 4.0, 3)
    return bool(trace["collision"].any())


@pytest.mark.parametrize("echo_points", [True, False])
def test_a_box_seen_by_a_few_echoes_is_avoided_only_with_echo_points(echo_points: bool) -> None:
    p = preset("default")
    p = replace(p, mapper=replace(p.mapper, echo_points=echo_points))
    assert _box_ahead(p) is not echo_points


def test_zero_length_segments_are_drawn_and_exported_as_points() -> None:
    segs = np.array([[0.0, 0.0, 1.0, 0.0], [0.5, 0.5, 0.5, 0.5], [2.0, 1.0, 2.0, 1.5]])
    points, rest = split_point_rows(segs)
    np.testing.assert_array_equal(points, [[0.5, 0.5]])
    np.testing.assert_array_equal(rest, segs[[0, 2]])
    # The MPC's distance to the zero-length row is the point distance (E10).
    probe = np.array([[0.5, 1.5]])
    assert point_segment_distance(probe, segs[1:2])[0, 0] == pytest.approx(1.0)
