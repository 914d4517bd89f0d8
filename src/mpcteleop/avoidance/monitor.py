"""A collision monitor on the velocity command: the robot side's last line of defence.

The assistance corrects the operator through c_d, and the operator feels it as a force
bounded by the device (``mpc.force_threshold``, 5 N): a hand that pushes harder drives the
robot into what the assistance sees. The monitor stands between the teleoperation
controller and the robot's onboard loop, independent of the assistance, in the manner of
the *approach* model of Nav2's Collision Monitor (Macenski et al., ``nav2_collision_monitor``):
it projects the robot along the commanded motion, finds how far it can go before it would
touch an obstacle, and limits the speed so that it can stop before that. Its obstacles are
the assistance's own model (the points and segments of the last
:class:`~mpcteleop.avoidance.base.Observation`; in ``sensor`` placement the points are the
echoes), never the true walls.

The law
-------
Along the arc of the command (v, omega) (curvature ``k = omega / v``, the footprint's centre
moving forward or backward with the sign of v), :func:`free_arc_length` is the arc length s
before the footprint, inflated to ``radius_m`` (the placement radius plus
``monitor.margin_m``), first touches an obstacle; exact for points (discs) and segments
(capsules), see :func:`point_entry` and :func:`segment_entry`. The robot's onboard loop
(:func:`~mpcteleop.robot.drive_tick`) first moves its speed toward the command by at most
``a dt`` and then moves at the new speed for the tick ``dt``; from a speed v it stops within
``dt sum_i max(v - i a dt, 0) <= v^2 / (2 a) + v dt / 2 + a dt^2 / 8``, so the largest
speed it may take now and still stop within s is (:func:`stopping_speed`)

    v_max(s) = sqrt(2 a s) - a dt / 2,

a the braking deceleration (``monitor.deceleration_m_s2``, at most the onboard loop's
``robot.accel_m_s2``). The command's |v| is limited to ``v_max(s)``; omega passes unchanged:
the footprint is a circle about the rotation centre, so turning never collides and the
operator can always turn away. A limited v tightens the arc the robot drives (the same
omega at a lower v), so the bound is taken again on that arc and the lower one kept.

A motion that opens the distance is never limited: an obstacle already within the inflated
footprint counts only while the motion closes on it (reversing from a wall, sliding along
it, turning in place are free), as the contact of :func:`~mpcteleop.geometry.swept_circle_fraction`.

The kernels are pure; the plant ticks (:mod:`mpcteleop.sim.plant`) call
:func:`limit_speed` once a tick, after the controller and the holds, before the robot moves.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .._jit import jit
from ..geometry import FloatArray, point_segment_distance2_xy
from ..params import SystemParams
from .base import placement_radius_m

__all__ = [
    "LIMITED_TICKS",
    "LIMITING",
    "ONSETS",
    "MonitorLimits",
    "MonitorState",
    "free_arc_length",
    "limit_speed",
    "monitor_limits",
    "monitor_obstacles",
    "monitor_state",
    "needed_length",
    "point_entry",
    "segment_entry",
    "stopping_speed",
]

# Rows of MonitorState.counts.
LIMITING, LIMITED_TICKS, ONSETS = range(3)

_TOUCH_M = 1e-9  # within the inflated radius plus this: "touching", see limit_speed
_STRAIGHT_1_M = 1e-6  # |k| below this: a straight line (k s^2 / 2 < 1e-6 m over 1.4 m)
_TWO_PI = 2.0 * math.pi


class MonitorLimits(NamedTuple):
    """The constants of the monitor in a run (:func:`monitor_limits`).

    enabled : whether it acts at all; radius_m : the inflated footprint about the robot
    centre [m]; decel_m_s2 : the braking deceleration a [m/s^2]; max_speed_m_s : the robot's
    speed limit (the onboard loop clips the command to it) [m/s]; dt_s : the tick [s]
    """

    enabled: bool
    radius_m: float
    decel_m_s2: float
    max_speed_m_s: float
    dt_s: float


class MonitorState(NamedTuple):
    """What the monitor keeps between ticks, as arrays the kernel updates in place.

    clear : (3,) a lower bound on the distance from the inflated footprint to the nearest
        obstacle [m], kept to skip the search while the robot is far from everything (-inf
        forces a search: the loop sets it when it hands a new obstacle set), and the x, y of
        the robot centre it was last brought to [m]
    counts : (3,) int: limiting at the last tick (0/1), ticks limited, limiting onsets (the
        rows named by this module's constants)
    """

    clear: FloatArray
    counts: np.ndarray


def monitor_limits(params: SystemParams, active: bool) -> MonitorLimits:
    """The monitor's constants for a run; ``active``: the assistance has an obstacle model
    (the monitor acts only then, and when ``monitor.enabled``).

    The radius is the least that keeps the footprint off the model's points
    (:func:`~mpcteleop.avoidance.base.placement_radius_m`) plus ``monitor.margin_m``; the
    deceleration is at most the onboard loop's ``robot.accel_m_s2``, all it can brake at.
    """
    mp, rp = params.monitor, params.robot
    return MonitorLimits(
        enabled=bool(mp.enabled and active),
        radius_m=placement_radius_m(params) + mp.margin_m,
        decel_m_s2=min(mp.deceleration_m_s2, rp.accel_m_s2),
        max_speed_m_s=rp.max_speed_m_s,
        dt_s=params.sim.tick_s,
    )


def monitor_state() -> MonitorState:
    """A fresh state: nothing known about the clearance, nothing counted."""
    return MonitorState(clear=np.array([-np.inf, 0.0, 0.0]), counts=np.zeros(3, dtype=np.int64))


def monitor_obstacles(points: FloatArray, segments: FloatArray) -> FloatArray:
    """The obstacle model as one (M, 4) array of segments ``x1, y1, x2, y2`` [m]: the points
    (P, 2) as zero-length segments, then the segments (S, 4); rows with a non-finite
    coordinate are dropped."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    s = np.asarray(segments, dtype=float).reshape(-1, 4)
    out = np.vstack([np.hstack([p, p]), s])
    return np.ascontiguousarray(out[np.isfinite(out).all(axis=1)])


@jit
def stopping_speed(s_m: float, decel_m_s2: float, dt_s: float) -> float:
    """The largest speed from which the onboard loop stops within ``s_m`` [m/s] (module
    notes): ``max(sqrt(2 a s) - a dt / 2, 0)``.
    E32: the onboard loop of :func:`~mpcteleop.robot.drive_tick` braking on (3.1)."""
    if s_m <= 0.0:
        return 0.0
    return max(math.sqrt(2.0 * decel_m_s2 * s_m) - 0.5 * decel_m_s2 * dt_s, 0.0)


@jit
def needed_length(speed_m_s: float, decel_m_s2: float, dt_s: float) -> float:
    """The free length that :func:`stopping_speed` needs for ``speed_m_s`` [m] (its inverse).
    E32, the inverse of the braking law."""
    root = speed_m_s + 0.5 * decel_m_s2 * dt_s
    return root * root / (2.0 * decel_m_s2)


@jit
def point_entry(mx: float, my: float, k_1_m: float, radius_m: float) -> float:
    """Arc length at which a centre moving from the origin along +x on an arc of curvature
    ``k_1_m`` >= 0 (left turn; the centre of curvature at (0, 1/k)) first comes within
    ``radius_m`` of the point (mx, my) [m]; inf if it never does within one turn.

    The point must lie beyond ``radius_m`` of the origin. On the arc the distance to the point
    is ``radius_m`` where the angle about the centre of curvature C, measured from the start,
    is ``atan2(mx, rho - my) -+ Delta`` (rho = 1/k, D = |P - C|): ``cos Delta =
    (rho^2 + D^2 - R^2) / (2 rho D)``, written through ``D - rho`` so that it stays exact as
    rho grows; a straight line below :data:`_STRAIGHT_1_M`.
    E32: the unicycle's arc of (3.1), (3.26) against a disc.
    """
    r2 = radius_m * radius_m
    if k_1_m < _STRAIGHT_1_M:
        if abs(my) >= radius_m or mx <= 0.0:
            return math.inf
        return max(mx - math.sqrt(r2 - my * my), 0.0)
    rho = 1.0 / k_1_m
    dist = math.hypot(mx, my - rho)
    off = (mx * mx + my * my - 2.0 * my * rho) / (dist + rho)  # D - rho
    if off * off >= r2:
        return math.inf
    half = math.sqrt(min((r2 - off * off) / (4.0 * rho * dist), 1.0))  # sin(Delta / 2)
    delta = math.atan2(mx, rho - my) - 2.0 * math.asin(half)
    if delta < 0.0:
        delta += _TWO_PI
    return delta * rho


@jit
def segment_entry(
    ax: float, ay: float, bx: float, by: float, k_1_m: float, radius_m: float
) -> float:
    """As :func:`point_entry` for the segment A B: the first arc length at which the centre
    enters the capsule of radius ``radius_m`` about it [m]; inf if never within one turn.

    The capsule is the union of the discs about A and B and the band between the two lines
    parallel to A B at ``radius_m``; the first entry into it is the first entry into a disc
    or the first crossing of a parallel line within the band's length (entering the band
    across its ends means entering a disc first). On the arc ``(rho sin phi, rho (1 -
    cos phi))``, a line ``n . x = h`` is crossed where ``sin(phi - psi) = h k - n_y``, psi the
    angle of n.
    E32: the unicycle's arc of (3.1), (3.26) against a capsule.
    """
    best = min(point_entry(ax, ay, k_1_m, radius_m), point_entry(bx, by, k_1_m, radius_m))
    ex, ey = bx - ax, by - ay
    length2 = ex * ex + ey * ey
    if length2 <= 1e-18:
        return best
    length = math.sqrt(length2)
    nx, ny = -ey / length, ex / length
    for side in (-1.0, 1.0):
        h = nx * ax + ny * ay + side * radius_m  # the parallel line n . x = h
        if k_1_m < _STRAIGHT_1_M:
            if abs(nx) < 1e-15:
                continue
            cand_x = h / nx
            if cand_x < 0.0:
                continue
            along = ((cand_x - ax) * ex + (0.0 - ay) * ey) / length2
            if 0.0 <= along <= 1.0:
                best = min(best, cand_x)
            continue
        rho = 1.0 / k_1_m
        q = h * k_1_m - ny
        if abs(q) > 1.0:
            continue
        psi = math.atan2(ny, nx)
        base = math.asin(q)
        for phi in (psi + base, psi + math.pi - base):
            phi = phi % _TWO_PI
            px, py = rho * math.sin(phi), rho * (1.0 - math.cos(phi))
            along = ((px - ax) * ex + (py - ay) * ey) / length2
            if 0.0 <= along <= 1.0:
                best = min(best, phi * rho)
    return best


@jit
def free_arc_length(
    pose: FloatArray,
    v_m_s: float,
    omega_rad_s: float,
    radius_m: float,
    obstacles: FloatArray,
    horizon_m: float,
) -> float:
    """The free arc length of the command (v, omega) from ``pose`` (3,) [m], capped at
    ``horizon_m``: how far the footprint's centre can move along the arc before the circle
    of ``radius_m`` touches a segment of ``obstacles`` (M, 4) (zero-length: a point).

    An obstacle already within ``radius_m`` stops the motion (0) if the motion closes on
    it (its nearest point lies ahead of the centre), and is ignored otherwise; obstacles
    farther than ``radius_m + horizon_m`` cannot be reached and are skipped. v = 0 (turning
    in place) is free: ``horizon_m``.
    E32 along the arc of (3.1), (3.26).
    """
    if v_m_s == 0.0:
        return horizon_m
    c, s = math.cos(pose[2]), math.sin(pose[2])
    fwd = 1.0 if v_m_s > 0.0 else -1.0  # the motion frame: x along the motion ...
    k = omega_rad_s / v_m_s
    left = 1.0 if k >= 0.0 else -1.0  # ... and y mirrored so that the arc turns left
    k = abs(k)
    reach2 = (radius_m + horizon_m) ** 2
    touch2 = (radius_m + _TOUCH_M) ** 2
    best = horizon_m
    for j in range(obstacles.shape[0]):
        seg = obstacles[j]
        d2 = point_segment_distance2_xy(pose[0], pose[1], seg)
        if d2 >= reach2:
            continue
        ax, ay = _motion_frame(seg[0] - pose[0], seg[1] - pose[1], c, s, fwd, left)
        bx, by = _motion_frame(seg[2] - pose[0], seg[3] - pose[1], c, s, fwd, left)
        if d2 <= touch2:
            if _nearest_x(ax, ay, bx, by) > 0.0:  # ahead: the motion closes on it
                return 0.0
            continue
        best = min(best, segment_entry(ax, ay, bx, by, k, radius_m))
    return best


@jit
def _motion_frame(
    dx: float, dy: float, c: float, s: float, fwd: float, left: float
) -> tuple[float, float]:
    """A world offset (dx, dy) [m] in the robot frame (heading cos c, sin s), x flipped by
    ``fwd`` (reversing) and y by ``left`` (a right turn), as :func:`free_arc_length` uses.
    (3.26) rotated into the robot frame; E32."""
    return fwd * (c * dx + s * dy), left * (c * dy - s * dx)


@jit
def _nearest_x(ax: float, ay: float, bx: float, by: float) -> float:
    """x of the point of the segment A B nearest the origin [m].
    E10's clamped projection, on the x axis; E32."""
    ex, ey = bx - ax, by - ay
    length2 = ex * ex + ey * ey
    t = 0.0
    if length2 > 1e-18:
        t = min(1.0, max(0.0, -(ax * ex + ay * ey) / length2))
    return ax + t * ex


@jit
def limit_speed(
    pose: FloatArray,
    v_des: float,
    omega_des: float,
    obstacles: FloatArray,
    m: MonitorLimits,
    st: MonitorState,
) -> float:
    """The commanded forward speed [m/s] the monitor lets through at ``pose`` (3,) (module
    notes), for the command (``v_des`` [m/s], ``omega_des`` [rad/s]) and the obstacle
    segments (M, 4) [m]; counts the tick in ``st``. omega is never limited.

    The clearance bound of ``st`` shrinks by the distance the robot moved since the last
    call; while it leaves room to stop from the command's speed, no obstacle is examined.
    E32; (3.21) is the command it limits.
    """
    speed = min(abs(v_des), m.max_speed_m_s)
    out = v_des
    st.clear[0] -= math.hypot(pose[0] - st.clear[1], pose[1] - st.clear[2])
    st.clear[1], st.clear[2] = pose[0], pose[1]
    if m.enabled and speed > 0.0 and obstacles.shape[0] > 0:
        need = needed_length(speed, m.decel_m_s2, m.dt_s)
        if st.clear[0] < need:
            st.clear[0] = _clearance(pose, obstacles, m.radius_m)
        if st.clear[0] < need:
            free = free_arc_length(pose, v_des, omega_des, m.radius_m, obstacles, need)
            bound = stopping_speed(free, m.decel_m_s2, m.dt_s)
            if bound < speed:
                # The robot drives the tighter arc of the lower speed: bound it there too.
                sign = 1.0 if v_des > 0.0 else -1.0
                again = free_arc_length(pose, sign * bound, omega_des, m.radius_m, obstacles, need)
                bound = min(bound, stopping_speed(again, m.decel_m_s2, m.dt_s))
                out = sign * bound
    limiting = out != v_des
    if limiting:
        st.counts[LIMITED_TICKS] += 1
        if not st.counts[LIMITING]:
            st.counts[ONSETS] += 1
    st.counts[LIMITING] = limiting
    return out


@jit
def _clearance(pose: FloatArray, obstacles: FloatArray, radius_m: float) -> float:
    """Distance from the inflated footprint at ``pose`` to the nearest obstacle [m].
    The exact distance of (5.13), E10; E32."""
    least = math.inf
    for j in range(obstacles.shape[0]):
        least = min(least, point_segment_distance2_xy(pose[0], pose[1], obstacles[j]))
    return math.sqrt(least) - radius_m
