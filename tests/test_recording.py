"""Recording MPC problems from a closed-loop run near a wall."""

from __future__ import annotations

import numpy as np

from mpcteleop.avoidance.base import AssistCommand, Observation, Status
from mpcteleop.bench.recording import RecordingAssistance


class _Fake:
    name = "fake"
    obstacles = "segments"

    def __init__(self, active: list[int]) -> None:
        self.active = active
        self.i = 0

    def reset(self) -> None:
        self.i = 0

    def warmup(self) -> None:
        return None

    def step(self, obs: Observation) -> AssistCommand:
        n = self.active[self.i]
        self.i += 1
        return AssistCommand(c_d=np.zeros(3), status=Status.OK, active_constraints=n)


def _obs(t: float) -> Observation:
    return Observation(
        t_s=t, x_s=np.zeros(3), xd_s=np.zeros(3), force_t_s=np.zeros(1), force=np.zeros((1, 3))
    )


def test_consecutive_solves_with_obstacles_form_episodes() -> None:
    rec = RecordingAssistance(_Fake([0, 2, 3, 0, 0, 1, 1, 1]))
    for i in range(8):
        rec.step(_obs(0.2 * i))
    rec.reset()
    times = [[round(o.t_s / 0.2) for o in ep] for ep in rec.episodes]
    assert times == [[1, 2], [5, 6, 7]]
