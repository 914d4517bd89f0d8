"""The loop's guards: stale and implausible data never reach the robot (E16).

What arrives from the hardware is checked before the controller uses it, with the limits
of :class:`~mpcteleop.params.WatchdogParams`:

- a hand-force sample that is not finite or beyond ``hand_force_max`` is rejected and
  counted (:func:`guard_hand`, run by the plant ticks of :mod:`.plant`); the last good
  sample is held for at most ``operator_timeout_s`` (a zero-order hold over a short gap,
  as a fieldbus does), then the force is zero (a released handle);
- an assistance that needs sensing and has had no sweep for ``sonar_timeout_periods``
  sonar periods cannot vouch for the robot, which is brought to a stop and held (``HOLD``,
  also by the plant ticks, with :attr:`Watchdog.sonar_timeout_s`); a sweep whose readings
  all failed to arrive (NaN, REP 117: a dead bank, a cable, a driver that stopped
  delivering) is no sweep, and counted (``empty_sweeps``);
- a command that is not finite is replaced by zero and counted (:meth:`Watchdog.command`);
- with ``silent_ring_s`` set, an assistance that needs sensing whose ring has reported no
  echo (+inf readings) for longer than that while one was due holds the robot's
  translation (``SILENT_RING``; turning in place stays free), and with
  ``suspect_beam_sweeps`` set single beams that stay silent where they should echo are
  counted (:class:`RingMonitor`).

Readings follow REP 117: a transducer that fired and heard nothing reports +inf, one whose
reading did not arrive NaN. A whole ring whose readings stop arriving is stale sensing,
however regularly its empty sweeps come: the stale-sonar guard holds it. A ring that keeps
reporting "no echo" is harder: a live transducer of the P3-DX ring echoes off any wall
within 1.7 m that it meets at under 60 degrees of incidence, and the 8 cones (+-90, +-50,
+-30, +-10 deg, 30 deg wide) span the front half, so a wall a careless operator drives at is
met by several of them near head-on; a deaf ring (a bank that fires and hears nothing)
reports free space, and the MPC drives into the wall. The hold must act before a robot
driven from rest reaches a wall 0.4 m from its footprint: at 3 m/s^2 the robot covers at
most 1.5 T^2 in T, and as much again braking at that rate, so T = 0.3 s stops it within
0.27 m; the stale-sonar guard's 3 periods (0.6 s) would not. Silence is no fault where no
echo is due: a live ring in a room wider than its 1.7 m range hears nothing, and holding
every silence held the robot in open space for good (18 goals of 40 train cases against
29). An echo is due of a beam where one of the ring's last echoes (they stay put in the
world) lies in its cone within ``expect_range_m`` (1 m): a ring that goes deaf before a wall
it heard is held once the wall is within 1 m of a transducer, 0.9 m of the footprint, and
stops within 0.3 m + 1/6 m at 1 m/s. What a deaf ring would meet that it never heard is not
covered: it reads as free space.

Hold reasons are recorded per tick in the trace (``hold``), with these codes.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from .._jit import jit
from ..geometry import FloatArray, wrap_angle
from ..params import SonarParams, WatchdogParams
from ..sonar import transducer_poses, world_points

__all__ = [
    "HOLD_NAMES",
    "Clock",
    "Hold",
    "RingMonitor",
    "Watchdog",
    "WatchdogState",
    "guard_hand",
    "new_clock",
]


class Hold:
    """Why the robot is held still at a tick (the trace's ``hold``)."""

    NONE = 0
    STALE_SONAR = 1  # no fresh sweep within the timeout
    ASSIST_ERROR = 2  # the assistance raised, or failed with no fallback of its own
    SILENT_RING = 3  # sweeps arrive, but no beam has echoed within silent_ring_s: no translation


HOLD_NAMES: dict[int, str] = {
    Hold.NONE: "none",
    Hold.STALE_SONAR: "stale_sonar",
    Hold.ASSIST_ERROR: "assist_error",
    Hold.SILENT_RING: "silent_ring",
}


class Clock(NamedTuple):
    """The times the guards judge freshness by, each a (1,) array updated in place [s].

    hand_s : the last hand sample the guard accepted (:func:`guard_hand`)
    sweep_s : the last sonar sweep whose readings arrived (the stale-sonar hold)
    echo_s : the last sweep that vouched for the space ahead: an echo, or a silence where
        none was due (:meth:`RingMonitor.sweep`; the silent-ring hold)
    """

    hand_s: FloatArray
    sweep_s: FloatArray
    echo_s: FloatArray


def new_clock(hand_s: float, sweep_s: float, echo_s: float) -> Clock:
    """A :class:`Clock` at these times [s] (``-inf``: never)."""
    return Clock(np.array([hand_s]), np.array([sweep_s]), np.array([echo_s]))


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
    clock: Clock,
    counts: np.ndarray,
    hand_max: FloatArray,
    timeout_s: float,
) -> FloatArray:
    """The hand force (3,) to use at ``t_s``, given the ``sample`` (3,) that arrived (none
    when ``missing``).

    A sample that is finite and within ``hand_max`` is accepted: it becomes ``hand`` (3,),
    the last good sample, at time ``clock.hand_s``. Otherwise (counted in ``counts[0]``, or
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
            clock.hand_s[0] = t_s
            return sample.copy()
        counts[0] += 1
    else:
        counts[1] += 1
    if t_s - clock.hand_s[0] <= timeout_s:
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


# The echoes a silent beam is checked against: those of the last 3 sweeps (0.4 s at 5 Hz,
# 0.4 m of travel at 1 m/s), so that what another beam saw is still where it was.
_MEMORY_SWEEPS = 3
# A beam's view has changed since it last fired when the robot moved 1 cm or turned 1 deg:
# a robot at rest sees the same specular miss again, which is no new evidence.
_MOVED_M = 0.01
_MOVED_RAD = math.radians(1.0)


class RingMonitor:
    """The liveness of the sonar ring, fed every sweep (:meth:`sweep`).

    It keeps the time of the last sweep that vouched for the space ahead (``echo_s`` of the
    plant state's :class:`Clock`, which the plant ticks hold the robot on, module notes: an
    echo, or a silence where none was due) and, with ``suspect_beam_sweeps`` set, counts
    suspect beams. A beam is *suspect* once it has been
    silent at ``suspect_beam_sweeps`` sweeps at which it should have echoed: the robot had
    moved since the beam last fired (a new view, not the same specular miss again) and an
    echo of another beam from the last 3 sweeps lies inside its cone (half-angle
    ``expect_cone_deg``) within ``expect_range_m`` of its transducer. A reflector that
    near inside the cone returns the ping unless met at a grazing incidence, which the
    robot's motion soon changes. An echo ends the suspicion. Time alone is no rule: on the
    generated worlds the +-10 deg beams of a live ring stay silent for up to 30 s on the
    move (looking down a corridor); this evidence reached 3 sweeps at most on a live ring,
    and a beam made dead was found in 7 (the +90 deg beam, which no cone overlaps) to 28
    (+50 deg) of the same 40 train cases (``mpc-points``, 5 sweeps).

    Parameters
    ----------
    params : the guards' limits
    sonar : the ring (transducer poses, placement)
    """

    def __init__(self, params: WatchdogParams, sonar: SonarParams) -> None:
        self.needed = params.suspect_beam_sweeps
        self._silent_rule = params.silent_ring_s is not None
        self._heard: deque[FloatArray] = deque(maxlen=_MEMORY_SWEEPS)  # echoes, world [m]
        self._units = units = transducer_poses(sonar.units)
        n = units.shape[0]
        self._cone = math.radians(params.expect_cone_deg)
        self._range_m = params.expect_range_m
        self._memory: deque[tuple[FloatArray, np.ndarray]] = deque(maxlen=_MEMORY_SWEEPS)
        self._seen = np.full((n, 3), np.nan)  # the pose at which each beam last fired
        self._misses = np.zeros(n, dtype=np.int64)  # silent sweeps where it should echo
        self._since = np.full(n, np.nan)  # the time it became suspect (NaN: it is not)
        self._onsets = np.zeros(n, dtype=np.int64)
        self._suspect_s = np.zeros(n)  # time suspect, ended episodes [s]
        self._last_t = 0.0

    def sweep(
        self, t_s: float, pose: FloatArray, ranges: FloatArray, fired: np.ndarray, clock: Clock
    ) -> None:
        """Take the sweep at ``t_s`` from ``pose`` (3,): ``ranges`` (N,) [m] of the
        transducers ``fired`` (N,), +inf for no echo and NaN for no reading (REP 117).

        An echo sets ``clock.echo_s`` to ``t_s``; with ``silent_ring_s`` set, so does a silent
        sweep (readings that report no echo) of which no echo was due: none of the echoes of
        the last 3 sweeps that held any lies in the cone of a beam within reach
        (:meth:`_due`). Readings that did not arrive vouch for nothing.
        """
        echo = np.isfinite(ranges)
        reported = bool(np.any(np.isinf(ranges) & np.asarray(fired, dtype=bool)))
        if not (self._silent_rule or self.needed is not None):
            if echo.any():
                clock.echo_s[0] = t_s
            return
        points = world_points(pose, ranges, self._units, "sensor")
        if echo.any():
            clock.echo_s[0] = t_s
            self._heard.append(points[echo])
        elif self._silent_rule and reported and not self._due(pose):
            clock.echo_s[0] = t_s  # the silence of free space
        if self.needed is None:
            return
        self._last_t = t_s
        self._memory.append((points, echo))
        for i in np.flatnonzero(fired).tolist():
            moved = self._moved(i, pose)
            self._seen[i] = pose
            if echo[i]:
                self._misses[i] = 0
                if not math.isnan(self._since[i]):
                    self._suspect_s[i] += t_s - self._since[i]
                    self._since[i] = math.nan
            elif moved and self._in_view(i, pose):
                self._misses[i] += 1
                if self._misses[i] >= self.needed and math.isnan(self._since[i]):
                    self._since[i] = t_s
                    self._onsets[i] += 1

    def _moved(self, i: int, pose: FloatArray) -> bool:
        last = self._seen[i]
        if math.isnan(last[0]):
            return False
        turned = abs(float(wrap_angle(pose[2] - last[2])))
        return math.hypot(pose[0] - last[0], pose[1] - last[1]) >= _MOVED_M or (
            turned >= _MOVED_RAD
        )

    def _in_cone(self, i: int, pose: FloatArray, q: FloatArray) -> bool:
        """Whether one of the points ``q`` (K, 2) lies in beam ``i``'s cone and reach."""
        ux, uy, heading = self._units[i]
        c, s = math.cos(pose[2]), math.sin(pose[2])
        dx = q[:, 0] - (pose[0] + c * ux - s * uy)
        dy = q[:, 1] - (pose[1] + s * ux + c * uy)
        bearing = wrap_angle(np.arctan2(dy, dx) - (pose[2] + heading))
        return bool(np.any((np.hypot(dx, dy) <= self._range_m) & (np.abs(bearing) <= self._cone)))

    def _in_view(self, i: int, pose: FloatArray) -> bool:
        """Whether a recent echo of another beam lies in beam ``i``'s cone and reach."""
        for points, echo in self._memory:
            others = echo.copy()
            others[i] = False
            if self._in_cone(i, pose, points[others]):
                return True
        return False

    def _due(self, pose: FloatArray) -> bool:
        """Whether the ring was due an echo at ``pose``: a recent echo in a beam's cone."""
        return any(
            self._in_cone(i, pose, q) for q in self._heard for i in range(self._units.shape[0])
        )

    def guards(self, hold: np.ndarray) -> dict[str, Any]:
        """The manifest's counts of the ring, given the trace's ``hold`` (per tick).

        ``silent_ring_ticks`` and ``silent_ring_holds``: ticks held for a silent ring and
        the holds begun; ``suspect_beams``: each beam that became suspect, with its index,
        heading [deg], onsets and the time it was suspect up to the last sweep [s].
        """
        held = np.asarray(hold) == Hold.SILENT_RING
        open_s = np.where(np.isnan(self._since), 0.0, self._last_t - self._since)
        total = self._suspect_s + open_s
        return {
            "silent_ring_ticks": int(held.sum()),
            "silent_ring_holds": int(np.sum(held[1:] & ~held[:-1]) + held[:1].sum()),
            "suspect_beams": [
                {
                    "beam": int(i),
                    "heading_deg": float(math.degrees(self._units[i, 2])),
                    "onsets": int(self._onsets[i]),
                    "suspect_s": float(total[i]),
                }
                for i in np.flatnonzero(self._onsets)
            ],
        }
