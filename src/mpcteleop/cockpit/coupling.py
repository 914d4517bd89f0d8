"""The virtual haptic handle: a spring-damper between the page's cursor and the master handle.

The person has no haptic device, so the hand is simulated by a *virtual coupling*: the hand
force on the handle is

    f_m = clip(K (cursor - x_h) - B xd_h, -limit, limit)          [N, N, N m]

with the cursor and the handle pose ``x_h`` about the workspace centre. The master's
admittance loop moves the handle under f_m and under the felt force f_c (3.24), so when the
assistance pushes back the handle lags behind the cursor, or is pushed away from it: the
page draws both and the arrow between them, and that gap is what the person "feels".

Gains (:meth:`CouplingGains.from_params`): ``limit`` is the device's rating
(``operator.force_limit``, Table 6.1: 5 N, 5 N, 1 N m); ``K = limit / (workspace / 2)``, so the
spring saturates at the rating when the cursor is half a workspace from the handle
(100 N/m, 100 N/m, 1.9 N m/rad with the thesis master); ``B = 0.02 s * K`` damps the
handle's own velocity (2 N s/m ...). With the teleoperation admittance a (0.1 m/s per N)
the handle then follows the cursor in free space as a first-order lag of time constant
``(1 + a B) / (a K)`` = 0.1 s: fast enough to feel direct, slow enough that the 1 kHz
loop, not the page's 50 Hz cursor, sets the dynamics.

Stale input (no message for ``stale_after_s`` = 0.25 s, the tab hidden, or no driver) zeroes
the force and holds the clutch, so the robot is brought to a stop and held; the clutch's
re-basing on release means the robot does not jump when input resumes. Space on the page
holds the clutch for indexing, as the thesis's operator does.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..geometry import FloatArray
from ..params import SystemParams
from ..sim.operators import OperatorAction, OperatorView

__all__ = ["STALE_AFTER_S", "CouplingGains", "CouplingOperator", "coupling_force"]

STALE_AFTER_S = 0.25  # input older than this is stale: force zeroed, robot held
_SATURATION_SHARE = 0.5  # of the workspace: cursor-handle distance at which K reaches the limit
_DAMPING_TIME_S = 0.02  # B = K * this


@dataclass(frozen=True, slots=True)
class CouplingGains:
    """Stiffness K, damping B and force limit of the coupling, per axis (x, y, theta).

    Attributes
    ----------
    stiffness : (3,) [N/m, N/m, N m/rad]
    damping : (3,) [N s/m, N s/m, N m s/rad], on the handle velocity
    limit : (3,) [N, N, N m], the device's rating
    """

    stiffness: tuple[float, float, float]
    damping: tuple[float, float, float]
    limit: tuple[float, float, float]

    @classmethod
    def from_params(cls, params: SystemParams) -> CouplingGains:
        """The gains of the module notes for ``params`` (rating and workspace)."""
        limit = tuple(float(v) for v in params.operator.force_limit)
        ws = params.master.workspace
        k = tuple(lim / (_SATURATION_SHARE * w) for lim, w in zip(limit, ws, strict=True))
        b = tuple(_DAMPING_TIME_S * v for v in k)
        return cls(stiffness=k, damping=b, limit=limit)  # type: ignore[arg-type]


def coupling_force(
    gains: CouplingGains, cursor: FloatArray, x_h: FloatArray, xd_h: FloatArray
) -> FloatArray:
    """``clip(K (cursor - x_h) - B xd_h, -limit, limit)`` (3,) [N, N, N m]; zero if not finite.

    Parameters
    ----------
    cursor, x_h : (3,) cursor and handle pose about the workspace centre [m, m, rad]
    xd_h : (3,) handle velocity [m/s, m/s, rad/s]
    """
    out = np.zeros(3)
    for i in range(3):
        f = gains.stiffness[i] * (float(cursor[i]) - float(x_h[i])) - gains.damping[i] * float(
            xd_h[i]
        )
        lim = gains.limit[i]
        out[i] = min(lim, max(-lim, f)) if math.isfinite(f) else 0.0
    return out


@dataclass(frozen=True, slots=True)
class _Input:
    cursor: tuple[float, float, float]
    clutch: bool
    hidden: bool
    seq: int
    received_s: float


class CouplingOperator:
    """An :class:`~mpcteleop.sim.operators.Operator` driven by the page through the coupling.

    :meth:`set_input` is called from the server's thread, :meth:`step` from the loop's: the
    latest input is one immutable record swapped under a lock.

    Parameters
    ----------
    gains : the coupling (module notes)
    stale_after_s : input age at which the hand lets go [s]
    clock : wall clock [s] (monotonic); injectable for tests
    """

    name = "cockpit"

    def __init__(
        self,
        gains: CouplingGains,
        stale_after_s: float = STALE_AFTER_S,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.gains = gains
        self.stale_after_s = stale_after_s
        self._clock = clock
        self._lock = threading.Lock()
        self._input: _Input | None = None
        self.stale = True  # as of the last step
        self.applied_seq = -1  # the input seq the last step used

    def set_input(
        self, cursor: tuple[float, float, float], clutch: bool, hidden: bool, seq: int
    ) -> None:
        """The driver's latest cursor [m, m, rad], clutch, tab visibility and message number."""
        record = _Input(cursor, clutch, hidden, seq, self._clock())
        with self._lock:
            self._input = record

    def release(self) -> None:
        """No driver any more: the hand lets go at once, and the frames' ``ack`` starts
        again at the next step (the next driver numbers its inputs from 1)."""
        with self._lock:
            self._input = None

    @property
    def cursor(self) -> tuple[float, float, float] | None:
        """The driver's latest cursor, if any."""
        with self._lock:
            return None if self._input is None else self._input.cursor

    def warmup(self) -> None:
        """Nothing to compile: the coupling is plain Python."""
        return None  # nothing compiled

    def step(self, view: OperatorView) -> OperatorAction:
        """The coupling force on the handle at ``view``; zero force with the clutch held while
        the driver holds the clutch or the input is stale, hidden or absent (the robot held)."""
        with self._lock:
            inp = self._input
        now = self._clock()
        if inp is None or inp.hidden or now - inp.received_s > self.stale_after_s:
            self.stale = True
            if inp is None:  # no driver: no input of a page that left is acknowledged
                self.applied_seq = -1
            return OperatorAction(force=np.zeros(3), clutch=True)
        self.stale = False
        self.applied_seq = inp.seq
        if inp.clutch:
            return OperatorAction(force=np.zeros(3), clutch=True)
        return OperatorAction(
            force=coupling_force(self.gains, np.asarray(inp.cursor), view.x_h, view.xd_h)
        )
