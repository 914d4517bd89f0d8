"""The compiled plant ticks: hand, guard, controller, handle and robot, one tick or many.

Steps 3-6 of a tick of :mod:`.loop` (operate, teleoperate, integrate, record) are one
compiled kernel, :func:`run_ticks`. The loop calls it for one tick with the hand force the
operator gave (any operator, the clutch, injected faults), or for a stretch of ticks between
two events (a sweep, a solve, a re-plan of the operator) when the operator's force over that
stretch is a law of the handle and the robot (:class:`HandLaw`): a 60 s run is then a few
thousand kernel calls instead of 60,000 rounds of Python. Either way each tick runs the same
compiled code, so a stretch is bit for bit the ticks it replaces (``tests/test_plant.py``).

The kernels of the blocks do the physics: :func:`~mpcteleop.teleop.controller_tick` (3.13)-
(3.24), :func:`~mpcteleop.master.handle_tick`, :func:`~mpcteleop.robot.drive_tick`, the
hand :func:`~mpcteleop.sim.hand.law_force` and the guard
:func:`~mpcteleop.sim.watchdog.guard_hand`; this module is their wiring.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .._jit import jit
from ..avoidance.monitor import MonitorLimits, MonitorState, limit_speed, monitor_limits
from ..geometry import FloatArray
from ..master import Master, handle_tick
from ..params import SystemParams
from ..robot import Robot, RobotLimits, drive_tick, new_motion
from ..teleop import Gains, TeleopController, controller_tick, new_output
from .hand import LAW_GIVEN, LAW_INDEXING, HandLaw, law_force
from .watchdog import Clock, Hold, guard_hand

__all__ = ["PlantParams", "PlantState", "TickRows", "copy_state", "plant_params", "run_ticks"]

# Rows of PlantState.counts.
IN_CONTACT, CLUTCH, REJECTED_HAND, SILENT_TICKS, CONTACTS = range(5)
_HOLD_NONE, _HOLD_STALE = Hold.NONE, Hold.STALE_SONAR  # plain ints: numba reads no class
_HOLD_SILENT = Hold.SILENT_RING


class PlantState(NamedTuple):
    """Everything the plant ticks change, as arrays the kernel updates in place.

    pose, xd : (3,) robot pose [m, m, rad] and task velocity (3.26); speeds : (2,) (v, omega)
    handle, handle_rate : (3,) handle pose and velocity about the workspace centre;
    offset : (3,) indexing offset: the controller sees ``handle + offset``
        (:mod:`~mpcteleop.master`)
    filt : (3, 3) the controller's filter states (3.15)
    hand : (3,) the last hand sample the guard accepted; clock : its time, the time of the
        last sonar sweep and that of the last sweep that vouched for the space ahead
        (:class:`~.watchdog.Clock`)
    counts : (5,) int: in contact, clutch held, rejected hand samples, silent ticks, contact
        onsets (the rows named by this module's constants)
    """

    pose: FloatArray
    xd: FloatArray
    speeds: FloatArray
    handle: FloatArray
    handle_rate: FloatArray
    offset: FloatArray
    filt: FloatArray
    hand: FloatArray
    clock: Clock
    counts: np.ndarray


def copy_state(s: PlantState) -> PlantState:
    """A copy of ``s`` that shares no array with it (a scratch state for the warm-up)."""
    fields = {name: np.copy(v) for name, v in s._asdict().items() if name != "clock"}
    return PlantState(**fields, clock=Clock(*(np.copy(c) for c in s.clock)))


class PlantParams(NamedTuple):
    """The constants of the plant ticks, taken from the blocks once per run."""

    dt: float
    gains: Gains  # the controller's a, Lambda, k_p, Omega, Sigma
    k_h: float
    w_x: float
    w_c: float
    filter_g: float  # (3.15) discretised
    scaling: FloatArray  # (3,) k_p
    mass: FloatArray  # (3,) handle
    force_limit: FloatArray  # (3,) handle actuators
    workspace: FloatArray  # (3,) handle half-range
    decay: float  # the handle's velocity loop over one tick
    centring_rate: float  # the handle's return to the centre while indexing [1/s]
    limits: RobotLimits  # the robot's speed, turn rate and their accelerations
    radius: float  # robot footprint [m]
    hand_max: FloatArray  # (3,) the guard's plausible hand force
    hand_timeout_s: float  # the guard's hold of the last good sample
    sonar_timeout_s: float  # sensing older than this holds the robot (when it is needed)
    silent_ring_s: float  # no echo for longer than this holds its translation (inf: off)
    needs_sensing: bool
    monitor: MonitorLimits  # the collision monitor on the command (acts when enabled)


def plant_params(
    params: SystemParams,
    teleop: TeleopController,
    master: Master,
    robot: Robot,
    sonar_timeout_s: float,
    needs_sensing: bool,
) -> PlantParams:
    """The constants of the plant ticks of a run, from its blocks and parameters."""
    tp, mp, wp = params.teleop, params.master, params.watchdog
    return PlantParams(
        dt=params.sim.tick_s,
        gains=teleop.gains,
        k_h=tp.k_h,
        w_x=tp.w_x,
        w_c=tp.w_c,
        filter_g=teleop.gain,
        scaling=np.asarray(tp.scaling, dtype=float),
        mass=np.asarray(mp.mass, dtype=float),
        force_limit=np.asarray(mp.force_limit, dtype=float),
        workspace=np.asarray(mp.workspace, dtype=float),
        decay=master.decay,
        centring_rate=master.centring_rate,
        limits=robot.limits,
        radius=params.robot.radius_m,
        hand_max=np.asarray(wp.hand_force_max, dtype=float),
        hand_timeout_s=wp.operator_timeout_s,
        sonar_timeout_s=sonar_timeout_s,
        silent_ring_s=math.inf if wp.silent_ring_s is None else wp.silent_ring_s,
        needs_sensing=needs_sensing,
        monitor=monitor_limits(params, needs_sensing),
    )


class TickRows(NamedTuple):
    """The recorder's per-tick arrays (:mod:`.record`), written row by row."""

    t: FloatArray
    x_s: FloatArray
    xd_s: FloatArray
    x_m: FloatArray
    x_h: FloatArray
    f_m: FloatArray
    f_c: FloatArray
    c_d: FloatArray
    qd_s_des: FloatArray
    collision: np.ndarray
    clutch: np.ndarray
    hold: np.ndarray
    monitor: FloatArray  # the share of the commanded forward speed the monitor let through


@jit
def _law_ends(law: HandLaw, handle: FloatArray) -> bool:
    """Whether the hand changes its clutch now: a driving hand takes it with the handle at
    the index margin, an indexing hand lets it go with the handle centred."""
    beyond = within = 0
    for i in range(3):
        if abs(handle[i]) >= law.index_limit[i]:
            beyond += 1
        if abs(handle[i]) <= law.index_limit[i]:
            within += 1
    return within == 3 if law.kind == LAW_INDEXING else beyond > 0


@jit
def run_ticks(
    n0: int,
    count: int,
    row0: int,
    law: HandLaw,
    sample_missing: bool,
    clutch: bool,
    c_d: FloatArray,
    hold: int,
    walls: FloatArray,
    obstacles: FloatArray,
    mon: MonitorState,
    s: PlantState,
    p: PlantParams,
    rows: TickRows,
) -> int:
    """Run ticks ``n0`` ... ``n0 + count - 1``: steps 3-6 of :mod:`.loop`, recorded from row
    ``row0``; return the ticks run.

    The hand force is ``law``'s (:data:`LAW_GIVEN`: ``law.force`` as the sensor read it,
    NaN included; none at all when ``sample_missing``); it passes the guard
    (:func:`~.watchdog.guard_hand`) before anything uses it. ``clutch`` holds the clutch
    (indexing: the robot holds still, the handle returns to the centre); releasing it
    re-bases the offset so that ``X_s = k_p X_m`` again. ``hold`` is the loop's hold reason;
    stale sensing (:attr:`PlantParams.needs_sensing`) holds the robot too, and a ring
    silent for longer than ``silent_ring_s`` its translation (the circular footprint turns
    in place freely, so the operator may turn a wall into range). The command ``c_d``
    (3,), the walls near the robot (M, 4) and the assistance's obstacles near it (K, 4),
    which the collision monitor (:mod:`~mpcteleop.avoidance.monitor`, state ``mon``) keeps
    the robot from, hold for every tick.

    A stretch (``count`` > 1) stops early, before the tick at which the hand would take or
    let go the clutch (:func:`_law_ends`), so that the loop's operator does that tick.
    """
    filt_new = np.empty((3, 3))
    out = new_output()
    handle_new, rate_new = np.empty(3), np.empty(3)
    drive = new_motion()
    zero3: FloatArray = np.zeros(3)
    g = p.gains
    for k in range(count):
        if k > 0 and law.kind != LAW_GIVEN and _law_ends(law, s.handle):
            return k
        n = n0 + k
        t = n * p.dt
        i = row0 + k
        x_s, xd_s = s.pose.copy(), s.xd.copy()

        # 3. operate: the reading passes the guard before anything uses it
        f_m = guard_hand(
            law_force(law, x_s, s.handle, s.handle_rate),
            sample_missing,
            t,
            s.hand,
            s.clock,
            s.counts[REJECTED_HAND : SILENT_TICKS + 1],
            p.hand_max,
            p.hand_timeout_s,
        )
        held = hold
        if p.needs_sensing and t - s.clock.sweep_s[0] > p.sonar_timeout_s + 1e-12:
            held = _HOLD_STALE
        elif (
            p.needs_sensing
            and held == _HOLD_NONE
            and t - s.clock.echo_s[0] > p.silent_ring_s + 1e-12
        ):
            held = _HOLD_SILENT

        # 4. teleoperate
        x_m = s.handle + s.offset
        if clutch:
            xd_m_des = -p.centring_rate * s.handle
            v_des, w_des = 0.0, 0.0
            f_c = zero3
            s.filt[:, :] = 0.0
        else:
            if s.counts[CLUTCH]:
                s.offset[:] = x_s / p.scaling - s.handle
                x_m = s.handle + s.offset
            controller_tick(
                g, p.k_h, p.w_x, p.w_c, p.filter_g, s.filt, x_m, s.handle_rate, f_m, x_s, xd_s,
                c_d, filt_new, out,
            )  # fmt: skip
            s.filt[:, :] = filt_new
            xd_m_des = out.xd_m_des
            v_des, w_des = out.qd_s_des[0], out.qd_s_des[1]
            f_c = out.f_c
        s.counts[CLUTCH] = clutch
        if held == _HOLD_SILENT:
            v_des = 0.0  # the robot's own loop brakes; it may still turn in place
        elif held != _HOLD_NONE:
            v_des, w_des = 0.0, 0.0  # the robot's own loop brings it to a stop
        asked = v_des
        v_des = limit_speed(x_s, v_des, w_des, obstacles, p.monitor, mon)

        # 5. integrate
        handle_tick(
            s.handle, s.handle_rate, xd_m_des, f_m, p.mass, p.force_limit, p.workspace,
            p.decay, p.dt, handle_new, rate_new,
        )  # fmt: skip
        s.handle[:] = handle_new
        s.handle_rate[:] = rate_new
        was_in_contact = s.counts[IN_CONTACT]
        v, w, contact = drive_tick(
            s.pose, s.speeds[0], s.speeds[1], v_des, w_des, p.limits, p.radius, walls, p.dt,
            drive,
        )  # fmt: skip
        s.pose[:] = drive.pose
        s.xd[:] = drive.xd
        s.speeds[0], s.speeds[1] = v, w
        s.counts[IN_CONTACT] = contact
        if contact and not was_in_contact:
            s.counts[CONTACTS] += 1

        # 6. record
        rows.t[i] = t
        rows.x_s[i] = x_s
        rows.xd_s[i] = xd_s
        rows.x_m[i] = x_m
        rows.x_h[i] = handle_new
        rows.f_m[i] = f_m
        rows.f_c[i] = f_c
        rows.c_d[i] = c_d
        rows.qd_s_des[i, 0] = v_des
        rows.qd_s_des[i, 1] = w_des
        rows.collision[i] = contact
        rows.clutch[i] = clutch
        rows.hold[i] = held
        rows.monitor[i] = v_des / asked if asked != 0.0 else 1.0
    return count
