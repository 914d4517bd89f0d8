"""The loop's guards: stale and implausible data never reach the robot (E16).

What arrives from the hardware is checked before the controller uses it, with the limits
of :class:`~mpcteleop.params.WatchdogParams`:

- a hand-force sample that is not finite or beyond ``hand_force_max`` is rejected and
  counted (:func:`guard_hand`, run by the plant ticks of :mod:`.plant`); the last good
  sample is held for at most ``operator_timeout_s`` (a zero-order hold over a short gap,
  as a fieldbus does), then the force is zero (a released handle);
- an assistance that needs sensing and has had no sweep for ``sonar_timeout_periods``
  sonar periods cannot vouch for the robot, which is brought to a stop and held (``HOLD``,
  also by the plant ticks, with :attr:`Watchdog.sonar_timeout_s`);
- a command that is not finite is replaced by zero and counted (:meth:`Watchdog.command`).

Hold reasons are recorded per tick in the trace (``hold``), with these codes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._jit import jit
from ..geometry import FloatArray
from ..params import WatchdogParams

__all__ = ["HOLD_NAMES", "Hold", "Watchdog", "WatchdogState", "guard_hand"]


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
    """What the watchdog remembers of the commands (the hand guard's state lives with the
    plant ticks, :class:`~.plant.PlantState`, which run :func:`guard_hand`)."""

    rejected_command: int = 0


@jit
def guard_hand(
    sample: FloatArray,
    missing: bool,
    t_s: float,
    hand: FloatArray,
    clock: FloatArray,
    counts: np.ndarray,
    hand_max: FloatArray,
    timeout_s: float,
) -> FloatArray:
    """The hand force (3,) to use at ``t_s``, given the ``sample`` (3,) that arrived (none
    when ``missing``).

    A sample that is finite and within ``hand_max`` is accepted: it becomes ``hand`` (3,),
    the last good sample, at time ``clock[0]``. Otherwise (counted in ``counts[0]``, or
    ``counts[1]`` when missing) the last good sample holds for ``timeout_s``, then the force
    is zero. A NaN fails every comparison, so it is rejected too.
    """
    if not missing:
        if (
            abs(sample[0]) <= hand_max[0]
            and abs(sample[1]) <= hand_max[1]
            and (abs(sample[2]) <= hand_max[2])
        ):
            hand[:] = sample
            clock[0] = t_s
            return sample.copy()
        counts[0] += 1
    else:
        counts[1] += 1
    if t_s - clock[0] <= timeout_s:
        return hand.copy()
    return np.zeros(3)


class Watchdog:
    """Guards of the loop (module notes); ``sonar_period_s`` is the sweep period [s]."""

    def __init__(self, params: WatchdogParams, sonar_period_s: float) -> None:
        self.params = params
        self.sonar_timeout_s = params.sonar_timeout_periods * sonar_period_s

    def command(self, state: WatchdogState, c_d: FloatArray) -> FloatArray:
        """``c_d`` if finite, else zero (counted)."""
        if bool(np.all(np.isfinite(c_d))):
            return c_d
        state.rejected_command += 1
        return np.zeros(3)
