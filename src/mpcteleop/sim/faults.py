"""Faults injected into the loop (the ``[faults]`` parameter group), to exercise the guards.

A :class:`FaultInjector` sits between the simulated hardware and the rest of the loop: it
can stop the sonar stream, drop echoes, turn the hand-force reading into NaN for a moment,
silence the hand-force stream, and report assistance steps as failed. It draws from its own
random stream (seeded from the run seed), so a run with faults off is bit for bit the run
without an injector, and turning one fault on does not change the others' draws.
"""

from __future__ import annotations

import math

import numpy as np

from ..geometry import FloatArray
from ..params import FaultParams

__all__ = ["FaultInjector"]


class FaultInjector:
    """Applies the faults of ``params``; stateless apart from its random stream."""

    def __init__(self, params: FaultParams, seed: int) -> None:
        self.params = params
        self._rng = np.random.default_rng([seed, 0xFA17])
        self._hand_faults = params.operator_silent_s is not None or (
            params.operator_nan_s is not None
        )

    def sonar_alive(self, t_s: float) -> bool:
        """Whether a sweep due at ``t_s`` is delivered."""
        stop = self.params.sonar_stop_s
        return stop is None or t_s < stop

    def drop_echoes(self, ranges: FloatArray, points: FloatArray) -> tuple[FloatArray, FloatArray]:
        """The sweep with each reading lost with ``sonar_dropout_prob`` (NaN: no reading, REP
        117; the point goes too)."""
        p = self.params.sonar_dropout_prob
        if p <= 0.0:
            return ranges, points
        lost: np.ndarray = np.asarray(self._rng.random(ranges.shape[0]) < p)
        return np.where(lost, np.nan, ranges), np.where(lost[:, None], np.nan, points)

    def hand_reading(self, t_s: float, force: FloatArray) -> FloatArray | None:
        """What the F/T sensor delivers at ``t_s``: the force, NaN, or None (no sample)."""
        if not self._hand_faults:
            return force
        silent = self.params.operator_silent_s
        if silent is not None and t_s >= silent:
            return None
        nan_t = self.params.operator_nan_s
        if nan_t is not None and nan_t <= t_s < nan_t + self.params.nan_duration_s:
            return np.full(3, np.nan)
        return force

    def hand_clean_ticks(self, n: int, dt_s: float) -> int:
        """How many ticks from tick ``n`` on (ticks at ``m dt_s``) the hand reading is the
        force unchanged: 0 inside a fault, else the ticks to the next fault's start."""
        if not self._hand_faults:
            return 1 << 62
        if self.hand_reading(n * dt_s, _PROBE) is not _PROBE:
            return 0
        starts = (self.params.operator_silent_s, self.params.operator_nan_s)
        ahead = [m - n for b in starts if b is not None and (m := _first_tick_at(b, dt_s)) > n]
        return min(ahead, default=1 << 62)  # a start passed is a fault over (NaN)

    def solver_fails(self) -> bool:
        """Whether this assistance step is reported failed."""
        p = self.params.solver_fail_prob
        return p > 0.0 and bool(self._rng.random() < p)


_PROBE = np.zeros(3)


def _first_tick_at(t_s: float, dt_s: float) -> int:
    """The first tick m with ``m dt_s >= t_s`` (as the loop computes tick times)."""
    m = max(0, math.ceil(t_s / dt_s) - 1)
    while m * dt_s < t_s:
        m += 1
    return m
