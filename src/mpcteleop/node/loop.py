"""The node's clock: messages in, :meth:`~.core.NodeCore.step` on time, outputs out.

Transport-free. An adapter's callbacks (any thread) :meth:`NodeLoop.put` each converted
message; :meth:`NodeLoop.run` (one thread) hands them to the core and steps it when one
arrives (so a reading reaches ``cmd_vel`` at once, not at the next tick) and at least every
``node.control_period_s`` of the monotonic clock, and hands each output to the
:class:`Outlet`. The core is never entered from two threads.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any, Protocol

from .core import NodeCore
from .guards import Message
from .inputs import NodeOutput, SolveReport

__all__ = ["DIAGNOSTICS_PERIOD_S", "NodeLoop", "Outlet"]

DIAGNOSTICS_PERIOD_S = 1.0  # /diagnostics, as diagnostic_aggregator expects (1 Hz)


class Outlet(Protocol):
    """What an adapter publishes; stamps are the wall clock [ns]."""

    def command(self, v_m_s: float, omega_rad_s: float) -> None:
        """``cmd_vel``."""

    def felt(self, stamp_ns: int, out: NodeOutput) -> None:
        """``/haptic/felt_wrench``."""

    def solve(self, stamp_ns: int, report: SolveReport) -> None:
        """``/mpc/predicted_path``, ``/mpc/obstacles``, ``/mpc/status``."""

    def diagnostics(self, stamp_ns: int, out: NodeOutput, counters: dict[str, Any]) -> None:
        """``/diagnostics``."""


class NodeLoop:
    """Runs a :class:`~.core.NodeCore` against an :class:`Outlet` (module notes).

    ``clock`` is the node's clock [s] (monotonic); ``on_output`` (optional) sees each output
    with the clock at its publication, for the latency benchmark.
    """

    def __init__(
        self,
        core: NodeCore,
        outlet: Outlet,
        clock: Callable[[], float] = time.monotonic,
        on_output: Callable[[NodeOutput, float], None] | None = None,
    ) -> None:
        self.core, self.outlet, self.clock = core, outlet, clock
        self._inbox: deque[Message] = deque()
        self._wake = threading.Event()
        self._on_output = on_output
        self.steps = 0

    def put(self, msg: Message) -> None:
        """Queue one converted message (thread-safe) and wake the loop."""
        self._inbox.append(msg)
        self._wake.set()

    def run(self, stop: threading.Event) -> None:
        """Step until ``stop`` is set."""
        period = self.core.node.control_period_s
        next_tick = self.clock()
        next_diag = next_tick
        while not stop.is_set():
            self._wake.wait(timeout=max(0.0, next_tick - self.clock()))
            self._wake.clear()
            inbox = self._inbox
            while inbox:
                self.core.take(inbox.popleft())
            now = self.clock()
            out = self.core.step(now)
            self.steps += 1
            stamp = time.time_ns()
            self.outlet.command(*out.cmd)
            self.outlet.felt(stamp, out)
            if out.solve is not None:
                self.outlet.solve(stamp, out.solve)
            if self._on_output is not None:
                self._on_output(out, self.clock())
            if now >= next_diag:
                self.outlet.diagnostics(stamp, out, self.core.counters())
                next_diag = now + DIAGNOSTICS_PERIOD_S
            if now >= next_tick:
                next_tick = max(next_tick + period, now + 0.5 * period)
