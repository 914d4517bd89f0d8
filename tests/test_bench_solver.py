"""The solver benchmark solves the loop's problems: the system's collision radius and field
of view (:class:`~mpcteleop.avoidance.base.Envelope`), the unseen arc included (E21, E30)."""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
import pytest

from mpcteleop.avoidance.base import Envelope, Observation
from mpcteleop.avoidance.mpc.problem import MpcProblem
from mpcteleop.avoidance.registry import make_assist
from mpcteleop.bench import solver as bench
from mpcteleop.presets import variant

PARAMS = variant("default")  # sensor placement (r raised to 0.30 m), the unseen arc occupied
WALL = np.array([[0.7, -1.0, 0.7, 1.0]])  # ahead of the robot, across its heading [m]


def _observations() -> list[Observation]:
    """Two solves 0.2 s apart, driving at the wall at 0.3 m/s with a 3 N push."""
    out = []
    for j in range(2):
        t = 0.2 * j
        hist = t + np.linspace(-0.2, 0.0, 21)
        x = 0.06 * j
        echoes = np.column_stack([np.full(5, 0.7), np.linspace(-0.4, 0.4, 5)])
        out.append(
            Observation(
                t_s=t,
                x_s=np.array([x, 0.0, 0.0]),
                xd_s=np.array([0.3, 0.0, 0.0]),
                force_t_s=hist,
                force=np.tile([3.0, 0.0, 0.0], (hist.size, 1)),
                points=echoes,
                segments=WALL,
            )
        )
    return out


def _same(a: MpcProblem, b: MpcProblem) -> None:
    assert a.params == b.params and a.prm == b.prm and a.kind == b.kind
    assert (a.n_obstacles, a.reach_m) == (b.n_obstacles, b.reach_m)
    for name in ("x0", "f_hat", "f_con", "obstacles", "obstacle_d0", "w", "Q", "F"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


@pytest.mark.parametrize("kind", ["segments", "points"])
def test_the_bench_solves_the_loops_problems(
    kind: Literal["points", "segments"], monkeypatch: pytest.MonkeyPatch
) -> None:
    """The problems the bench times equal, array for array, those the loop's assistance
    solves for the same observations; the radius is the envelope's and the unseen arc is
    in them: obstacles behind the robot, where no echo is, at r + margin from it."""
    observations = _observations()
    loop = make_assist("mpc-points" if kind == "points" else "mpc-lines", PARAMS)
    loop_problems: list[MpcProblem] = []
    inner = loop.solve  # type: ignore[attr-defined]
    monkeypatch.setattr(loop, "solve", lambda p, s: loop_problems.append(p) or inner(p, s))
    for obs in observations:
        loop.step(obs)

    bench_problems: list[MpcProblem] = []
    timed = bench.BenchAssistance.solve

    def spy(self: bench.BenchAssistance, p: MpcProblem, s: np.ndarray) -> object:
        bench_problems.append(p)
        return timed(self, p, s)

    monkeypatch.setattr(bench.BenchAssistance, "solve", spy)
    bench.run_solver_bench(
        sets=(), solvers=("sqp",), recorded=[observations], recorded_kind=kind, params=PARAMS
    )
    timed_problems = bench_problems[-len(observations) :]  # after the warm-up's solve
    assert len(loop_problems) == len(observations)
    env = Envelope.of(PARAMS)
    assert env.radius_m == pytest.approx(0.30) and env.fov_half_rad == pytest.approx(
        math.radians(105.0)
    )  # the P3-DX ring: headings up to 90 deg, 30 deg beams
    for got, want, obs in zip(timed_problems, loop_problems, observations, strict=True):
        _same(got, want)
        assert got.prm.radius_m == env.radius_m
        cols = 2 if kind == "points" else 4
        seen = (obs.points if kind == "points" else obs.segments).size // cols
        assert got.n_obstacles > seen  # the arc joined the observation's obstacles
        ends = got.obstacles.reshape(-1, 2) - obs.x_s[:2]
        behind = ends[ends[:, 0] < 0.0]  # the observation has nothing behind the robot
        distance = np.hypot(behind[:, 0], behind[:, 1])
        assert behind.size > 0
        assert distance.min() >= env.radius_m + PARAMS.mpc.unseen_margin_m - 1e-9
