"""The node's edge: every message is checked before the core uses it (E16).

A message that is not finite, or is beyond what the hardware can mean (a joystick asking
for 50 m/s, odometry that jumps a kilometre, a scan whose angles are not numbers), is
rejected and counted by kind (:class:`Rejections`); it never reaches the blocks, and the
node runs on. Warnings are rate-limited per kind (at most one per ``warn_interval_s``,
carrying the count since the last), so a sensor that floods NaN does not flood the log.
Readings inside a valid message that carry no echo (REP 117: +inf, NaN) are not faults.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable

import numpy as np

from .._input import implausible_pose
from ..params import SystemParams
from .inputs import CloudIn, OdomIn, RangeIn, ScanIn, TransformIn, TwistIn, WrenchIn
from .params import NodeParams

__all__ = ["MAX_POINTS", "Rejections", "check_message"]

MAX_POINTS = 100_000  # points or beams in one message beyond this: not a planar sensor

Message = TwistIn | WrenchIn | OdomIn | ScanIn | CloudIn | RangeIn | TransformIn


class Rejections:
    """Counts of rejected messages by kind, and rate-limited warnings about them.

    Parameters
    ----------
    interval_s : least time between two warnings of one kind [s]
    warn : where a warning goes (the adapter's logger); None: nowhere
    """

    def __init__(self, interval_s: float, warn: Callable[[str], None] | None = None) -> None:
        self.counts: Counter[str] = Counter()
        self._interval_s = interval_s
        self._warn = warn
        self._last: dict[str, float] = {}
        self._since: Counter[str] = Counter()
        self.warnings = 0  # warnings given

    def reject(self, kind: str, why: str, t_s: float) -> None:
        """Count one rejected message of ``kind`` at ``t_s`` [s]; warn unless one was given
        within the interval."""
        self.counts[kind] += 1
        self._since[kind] += 1
        last = self._last.get(kind, -math.inf)
        if t_s - last >= self._interval_s:
            n = self._since.pop(kind)
            self._last[kind] = t_s
            self.warnings += 1
            if self._warn is not None:
                more = f" ({n} rejected since the last warning)" if n > 1 else ""
                self._warn(f"rejected {kind}: {why}{more}")


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


def check_message(msg: Message, params: SystemParams, node: NodeParams) -> str | None:
    """Why ``msg`` must be rejected, or None if the core may use it."""
    if not math.isfinite(msg.t_s):
        return f"arrival time {msg.t_s!r} is not finite"
    if isinstance(msg, TwistIn):
        if not _finite(msg.v_m_s, msg.omega_rad_s):
            return f"twist ({msg.v_m_s!r}, {msg.omega_rad_s!r}) is not finite"
        if abs(msg.v_m_s) > node.max_operator_speed_m_s:
            return f"v = {msg.v_m_s:g} m/s is beyond {node.max_operator_speed_m_s:g} m/s"
        if abs(msg.omega_rad_s) > node.max_operator_turn_rad_s:
            return (
                f"omega = {msg.omega_rad_s:g} rad/s is beyond "
                f"{node.max_operator_turn_rad_s:g} rad/s"
            )
        return None
    if isinstance(msg, WrenchIn):
        limit = params.watchdog.hand_force_max
        if not all(abs(f) <= m for f, m in zip(msg.force, limit, strict=True)):  # NaN fails
            return f"hand force {list(msg.force)} is beyond watchdog.hand_force_max {list(limit)}"
        return None
    if isinstance(msg, OdomIn):
        problem = implausible_pose(*msg.pose)
        if problem is not None:
            return f"pose {list(msg.pose)}: {problem}"
        if not _finite(msg.v_m_s, msg.omega_rad_s):
            return f"twist ({msg.v_m_s!r}, {msg.omega_rad_s!r}) is not finite"
        if abs(msg.v_m_s) > node.max_odom_speed_m_s:
            return f"v = {msg.v_m_s:g} m/s is beyond {node.max_odom_speed_m_s:g} m/s"
        return None
    if isinstance(msg, TransformIn):
        if not (msg.parent and msg.child) or msg.parent == msg.child:
            return f"transform {msg.parent!r} -> {msg.child!r} names no two frames"
        if not _finite(*msg.pose) or max(abs(msg.pose[0]), abs(msg.pose[1])) > 1e4:
            return f"transform {msg.parent!r} -> {msg.child!r} at {list(msg.pose)}"
        return None
    if not msg.frame:
        return "no frame_id"
    if isinstance(msg, ScanIn):
        n = int(np.size(msg.ranges))
        if n > MAX_POINTS:
            return f"{n} beams"
        if not _finite(msg.angle_min_rad, msg.angle_increment_rad, msg.range_min_m):
            return "angle_min, angle_increment or range_min is not finite"
        if n > 1 and not 0.0 < abs(msg.angle_increment_rad) * (n - 1) <= 2.0 * math.pi + 1e-6:
            return f"{n} beams at {msg.angle_increment_rad!r} rad span no plausible scan"
        if not (0.0 <= msg.range_min_m < msg.range_max_m):  # NaN range_max fails
            return f"range_min {msg.range_min_m!r} m, range_max {msg.range_max_m!r} m"
        return None
    if isinstance(msg, CloudIn):
        xy = np.asarray(msg.xy)
        if xy.ndim != 2 or xy.shape[1] != 2 or xy.shape[0] > MAX_POINTS:
            return f"points of shape {xy.shape}"
        if np.isinf(xy).any():
            return "a point at infinity"
        return None
    # RangeIn
    if not _finite(msg.min_m) or not (0.0 <= msg.min_m < msg.max_m):  # NaN max fails
        return f"min_range {msg.min_m!r} m, max_range {msg.max_m!r} m"
    if msg.range_m < 0.0:
        return f"range {msg.range_m!r} m"
    return None
