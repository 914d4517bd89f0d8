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
from typing import Any

import numpy as np

from ..sim.snapshot import Snapshot

__all__ = ["PaceMeter", "Pacer", "paced_timing"]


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
        self._t0 = self._start = clock()
        self._paused_s = 0.0  # wall time spent paused, resumed since [s]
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
            paused = self._clock() - self._paused_at
            self._t0 += paused
            self._paused_s += paused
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

    def running_s(self) -> float:
        """Wall time since the start, the pauses not counted [s]: the paced loop's time."""
        now = self._clock()
        paused = self._paused_s + (0.0 if self._paused_at is None else now - self._paused_at)
        return now - self._start - paused

    def lateness_p99_ms(self) -> float:
        """99th percentile of the recent ticks' lateness [ms]."""
        if not self.lateness_s:
            return math.nan
        return float(np.percentile(np.fromiter(self.lateness_s, float), 99) * 1e3)


def paced_timing(manifest: dict[str, Any], simulated_s: float, wall_s: float) -> dict[str, Any]:
    """The manifest's timing keys of a run paced to the wall clock.

    ``realtime_factor`` is the pace achieved, ``simulated_s / wall_s`` (1.0 on time, below
    when the loop fell behind); ``paced_wall_time_s`` that wall time [s]; the loop's compute
    speed (simulated time over the time spent computing ticks, what an unpaced run reports
    as ``realtime_factor``) moves to ``compute_realtime_factor``.
    """
    return {
        "realtime_factor": simulated_s / wall_s if wall_s > 0 else math.inf,
        "paced_wall_time_s": wall_s,
        "compute_realtime_factor": manifest.get("realtime_factor"),
    }


class PaceMeter:
    """Wraps a run's observer (a live view that paces the run) and times the paced loop:
    the simulated and the wall time from the first snapshot shown to the last."""

    def __init__(
        self, observer: Callable[[Snapshot], None], clock: Callable[[], float] = time.perf_counter
    ) -> None:
        self._observer, self._clock = observer, clock
        self._first: tuple[float, float] | None = None  # (simulated [s], wall [s])
        self._last: tuple[float, float] | None = None

    def __call__(self, snap: Snapshot) -> None:
        """Show ``snap`` to the observer (which may sleep to pace the run), then note it."""
        self._observer(snap)
        mark = (float(snap.t_s), self._clock())
        if self._first is None:
            self._first = mark
        self._last = mark

    def timing(self, manifest: dict[str, Any]) -> dict[str, Any]:
        """:func:`paced_timing` of the snapshots shown (none: the manifest's own values)."""
        if self._first is None or self._last is None or self._last == self._first:
            return {}
        (t0, w0), (t1, w1) = self._first, self._last
        return paced_timing(manifest, t1 - t0, w1 - w0)
