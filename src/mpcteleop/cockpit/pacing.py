"""The wall clock the cockpit's loop keeps: simulated time never runs ahead of real time.

Tick n is due at wall time ``t0 + n dt``; the loop runs every due tick, then sleeps until
the next one. When it cannot keep up (a slow solve, a busy machine) it runs the late ticks
back to back to catch up, but never more than ``max_lag_s`` behind: older debt is written
off, so the simulation runs slower than real time instead of racing to catch up, and the
real-time factor (simulated over wall time, over the last second) says so.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable

import numpy as np

__all__ = ["Pacer"]


class Pacer:
    """Paces ticks of ``tick_s`` to ``clock`` (seconds, monotonic; injectable for tests)."""

    def __init__(
        self,
        tick_s: float,
        clock: Callable[[], float] = time.perf_counter,
        max_lag_s: float = 0.1,
        window_s: float = 1.0,
    ) -> None:
        self.tick_s, self._clock, self.max_lag_s, self.window_s = tick_s, clock, max_lag_s, window_s
        self._t0 = clock()
        self._done = 0  # ticks run since the start
        self._paused_at: float | None = None
        self._history: deque[tuple[float, int]] = deque()  # (wall, ticks done)
        self.lateness_s: deque[float] = deque(maxlen=20000)  # of each tick run [s]
        self.written_off_s = 0.0  # debt dropped: how far behind real time the run fell [s]

    def due(self) -> int:
        """How many ticks are due now (0 while paused); writes off debt beyond ``max_lag_s``."""
        if self._paused_at is not None:
            return 0
        now = self._clock()
        lag = now - (self._t0 + self._done * self.tick_s)
        if lag > self.max_lag_s:
            self._t0 += lag - self.max_lag_s
            self.written_off_s += lag - self.max_lag_s
        return max(0, math.floor((now - self._t0) / self.tick_s) + 1 - self._done)

    def ticked(self) -> None:
        """One tick was run: record how late it ran."""
        now = self._clock()
        self.lateness_s.append(now - (self._t0 + self._done * self.tick_s))
        self._done += 1
        self._history.append((now, self._done))
        while self._history and now - self._history[0][0] > self.window_s:
            self._history.popleft()

    def seconds_to_next(self) -> float:
        """Wall time until the next tick is due [s] (0 if due now)."""
        return max(0.0, self._t0 + self._done * self.tick_s - self._clock())

    def pause(self) -> None:
        """Stop the clock: :meth:`due` gives 0 until :meth:`resume` (pausing again does nothing)."""
        if self._paused_at is None:
            self._paused_at = self._clock()

    def resume(self) -> None:
        """Go on from where the pause began: the paused time is not owed."""
        if self._paused_at is not None:
            self._t0 += self._clock() - self._paused_at
            self._paused_at = None
            self._history.clear()

    @property
    def paused(self) -> bool:
        """Whether the pacer is between :meth:`pause` and :meth:`resume`."""
        return self._paused_at is not None

    def realtime_factor(self) -> float:
        """Simulated over wall time across the last ``window_s`` (1.0 on time; NaN until half
        a window of ticks was seen, so that the first ticks after a reset do not alarm)."""
        if len(self._history) < 2:
            return math.nan
        (w0, n0), (w1, n1) = self._history[0], self._history[-1]
        span = w1 - w0
        return (n1 - n0) * self.tick_s / span if span >= 0.5 * self.window_s else math.nan

    def lateness_p99_ms(self) -> float:
        """99th percentile of the recent ticks' lateness [ms]."""
        if not self.lateness_s:
            return math.nan
        return float(np.percentile(np.fromiter(self.lateness_s, float), 99) * 1e3)
