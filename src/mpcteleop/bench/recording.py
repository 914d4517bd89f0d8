"""Record MPC problems from closed-loop runs, for the solver benchmark.

A :class:`RecordingAssistance` wraps an assistance and keeps the observations of the solves
where obstacles entered the problem (the robot near walls); consecutive such solves form an
episode, as the solver meets them in the loop (each warm-started from the previous plan).
"""

from __future__ import annotations

from collections.abc import Sequence

from ..avoidance.base import Assistance, AssistCommand, Observation, ObstacleModel
from ..avoidance.registry import make_assist
from ..params import SystemParams
from ..sim.session import RunSpec, simulate

__all__ = ["RecordingAssistance", "record_closed_loop"]


class RecordingAssistance:
    """Delegates to ``inner`` and records the observations of solves with obstacles."""

    def __init__(self, inner: Assistance) -> None:
        self.inner = inner
        self.name = inner.name
        self.obstacles: ObstacleModel = inner.obstacles
        self.episodes: list[list[Observation]] = []
        self._current: list[Observation] = []

    def reset(self) -> None:
        """Close the episode in progress (kept in ``episodes``) and reset ``inner``."""
        self._close()
        self.inner.reset()

    def warmup(self) -> None:
        """Warm up ``inner``."""
        self.inner.warmup()

    def _close(self) -> None:
        if self._current:
            self.episodes.append(self._current)
        self._current = []

    def step(self, obs: Observation) -> AssistCommand:
        """The command of ``inner``; ``obs`` joins the current episode when obstacles constrained
        the problem, and a solve without any closes the episode."""
        cmd = self.inner.step(obs)
        if cmd.active_constraints > 0:
            self._current.append(obs)
        else:
            self._close()
        return cmd


def record_closed_loop(
    scenarios: Sequence[str], assist: str, params: SystemParams, seed: int = 1
) -> list[list[Observation]]:
    """Episodes of near-wall MPC problems met by ``assist`` driving each scenario."""
    episodes: list[list[Observation]] = []
    for name in scenarios:
        recorder = RecordingAssistance(make_assist(assist, params))
        spec = RunSpec(scenario=name, assist=assist, operator="path", seed=seed)
        simulate(spec, params, assist_override=recorder)
        recorder.reset()
        episodes.extend(recorder.episodes)
    return episodes
