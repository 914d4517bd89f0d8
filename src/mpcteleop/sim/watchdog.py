"""The loop's guards: stale and implausible data never reach the robot (E16).

The :class:`Watchdog` block checks what arrives from the hardware before the controller
uses it, with the limits of :class:`~mpcteleop.params.WatchdogParams`:

- a hand-force sample that is not finite or beyond ``hand_force_max`` is rejected and
  counted; the last good sample is held for at most ``operator_timeout_s`` (a zero-order
  hold over a short gap, as a fieldbus does), then the force is zero (a released handle);
- an assistance that needs sensing and has had no sweep for ``sonar_timeout_periods``
  sonar periods cannot vouch for the robot, which is brought to a stop and held (``HOLD``);
- a command that is not finite is replaced by zero and counted.

Hold reasons are recorded per tick in the trace (``hold``), with these codes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..geometry import FloatArray
from ..params import WatchdogParams

__all__ = ["HOLD_NAMES", "Hold", "Watchdog", "WatchdogState"]


class Hold:
    """Why the robot is held still at a tick (the trace's ``hold``)."""

    NONE = 0
    STALE_SONAR = 1  # no fresh sweep within the timeout
    ASSIST_ERROR = 2  # the assistance raised, or failed with no fallback of its own


HOLD_NAMES: dict[int, str] = {
    Hold.NONE: "none",
    Hold.STALE_SONAR: "stale_sonar",
    Hold.ASSIST_ERROR: "assist_error",
}


@dataclass(slots=True)
class WatchdogState:
    """What the watchdog remembers: the last good hand sample and the counters."""

    last_sweep_s: float = 0.0
    hand: FloatArray = field(default_factory=lambda: np.zeros(3))
    hand_t_s: float = -np.inf
    rejected_hand: int = 0
    rejected_command: int = 0
    silent_ticks: int = 0


class Watchdog:
    """Guards of the loop (module notes); ``sonar_period_s`` is the sweep period [s]."""

    def __init__(self, params: WatchdogParams, sonar_period_s: float) -> None:
        self.params = params
        self.sonar_timeout_s = params.sonar_timeout_periods * sonar_period_s
        self._max_list = [float(v) for v in params.hand_force_max]

    def hand(self, state: WatchdogState, t_s: float, sample: FloatArray | None) -> FloatArray:
        """The hand force to use at ``t_s`` given the sample that arrived (None: none)."""
        if sample is not None:
            # Per tick: plain floats, as numpy's reductions cost tens of us on 3-vectors; a
            # NaN fails every comparison, so it is rejected too.
            fx, fy, tau = sample.tolist()
            mx, my, mt = self._max_list
            if abs(fx) <= mx and abs(fy) <= my and abs(tau) <= mt:
                state.hand, state.hand_t_s = sample, t_s
                return sample
            state.rejected_hand += 1
        else:
            state.silent_ticks += 1
        if t_s - state.hand_t_s <= self.params.operator_timeout_s:
            return state.hand
        return np.zeros(3)

    def sweep_arrived(self, state: WatchdogState, t_s: float) -> None:
        """Note a delivered sonar sweep."""
        state.last_sweep_s = t_s

    def sensing_stale(self, state: WatchdogState, t_s: float) -> bool:
        """Whether the sonar data is older than the timeout."""
        return t_s - state.last_sweep_s > self.sonar_timeout_s + 1e-12

    def command(self, state: WatchdogState, c_d: FloatArray) -> FloatArray:
        """``c_d`` if finite, else zero (counted)."""
        if bool(np.all(np.isfinite(c_d))):
            return c_d
        state.rejected_command += 1
        return np.zeros(3)
