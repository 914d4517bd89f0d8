"""Simulated operators: the careless push, the replayed series, the path follower."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from mpcteleop.avoidance.base import NoAssistance
from mpcteleop.errors import FormatError
from mpcteleop.params import OperatorParams, SystemParams
from mpcteleop.sim.hand import delay_push, path_memory
from mpcteleop.sim.loop import run
from mpcteleop.sim.operators import (
    CarelessOperator,
    OperatorView,
    PathOperator,
    ReplayOperator,
    read_force_csv,
)
from mpcteleop.sim.world import World


def _view(t: float = 0.0, x_s: np.ndarray | None = None) -> OperatorView:
    return OperatorView(
        t_s=t,
        x_h=np.zeros(3),
        xd_h=np.zeros(3),
        x_s=np.zeros(3) if x_s is None else x_s,
        offset=np.zeros(3),
        scaling=np.array([15.0, 15.0, 2.0]),
        workspace=np.array([0.1, 0.1, 1.0]),
        centred=lambda: True,
    )


def test_careless_push_is_constant_along_the_start_heading() -> None:
    p = OperatorParams()
    op = CarelessOperator(p, start_heading=math.radians(30.0))
    f = op.step(_view()).force
    np.testing.assert_allclose(
        f[:2], p.push[0] * np.array([math.cos(0.5236), math.sin(0.5236)]), atol=1e-4
    )
    np.testing.assert_allclose(op.step(_view(5.0, np.array([3.0, 1.0, 2.0]))).force, f)


def test_replay_interpolates_and_stops(tmp_path: Path) -> None:
    f = tmp_path / "force.csv"
    f.write_text("t,f_x,f_y,tau\n0,0,0,0\n1,2,4,0.2\n")
    t, force = read_force_csv(f)
    op = ReplayOperator(t, force)
    np.testing.assert_allclose(op.step(_view(0.5)).force, [1.0, 2.0, 0.1])
    np.testing.assert_allclose(op.step(_view(1.5)).force, 0.0)


@pytest.mark.parametrize(
    ("text", "line"),
    [
        ("t,f_x,f_y,tau\n0,0,0\n", 2),
        ("t,f_x,f_y,tau\n0,0,0,0\n0,1,1,1\n", 3),
        ("t,f_x,f_y,tau\n0,a,0,0\n", 2),
    ],
)
def test_replay_csv_errors_name_the_line(tmp_path: Path, text: str, line: int) -> None:
    f = tmp_path / "bad.csv"
    f.write_text(text)
    with pytest.raises(FormatError, match=f"bad.csv:{line}:"):
        read_force_csv(f)


def test_path_operator_follows_its_path_in_free_space() -> None:
    params = SystemParams()
    path = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 2.0]])
    world = World(name="free", walls=np.zeros((0, 4)), start=np.array([0.0, 0.0, 0.0]), path=path)
    op = PathOperator(params.operator, path, params.sim.tick_s, params.sim.operator_period_ticks)
    trace = run(world, params, NoAssistance(), op, 25.0, 0)
    xy = trace["x_s"][:, :2]
    assert op.done
    assert np.hypot(*(xy[-1] - path[-1])) < 0.3
    # It follows the path: the robot never strays far from the polyline.
    from mpcteleop.geometry import point_segment_distance

    segs = np.hstack([path[:-1], path[1:]])
    assert point_segment_distance(xy, segs).min(axis=1).max() < 0.5
    assert trace["clutch"].any()  # a 5 m route needs indexing with a 1.5 m reach


def test_delay_line_gives_out_the_pose_of_delay_ticks_ago() -> None:
    """The operator sees the robot ``D`` ticks late: after push m it gets push max(0, m - D)."""
    rng = np.random.default_rng(4)
    for delay in (0, 1, 7, 150):
        memory = path_memory(delay)
        poses = rng.random((3 * delay + 5, 3))
        for m, pose in enumerate(poses):
            np.testing.assert_array_equal(delay_push(memory, pose), poses[max(0, m - delay)])
