"""The state of a running simulation at one tick, for viewers (the cockpit, live exporters).

A :class:`Snapshot` is a copy: it stays valid while the simulation goes on, and can be
handed to another thread. Poses are world frame (x [m], y [m], theta [rad]).
"""

from __future__ import annotations

from dataclasses import dataclass

from ..geometry import FloatArray

__all__ = ["Snapshot"]


@dataclass(frozen=True, slots=True)
class Snapshot:
    """What the simulation shows after ``tick`` ticks (at time ``t_s``).

    Attributes
    ----------
    tick : ticks run so far; t_s : their simulated time ``tick * dt`` [s]
    x_s, xd_s : (3,) robot pose and velocity
    x_h : (3,) handle pose about the workspace centre [m, m, rad]
    f_m, f_c : (3,) hand force and felt force (3.24) of the last tick [N, N, N m]
    c_d : (3,) the autonomous command applied at the last tick
    clutch : indexing held at the last tick
    hold : why the robot is held still (:class:`~mpcteleop.sim.watchdog.Hold` code)
    in_contact : the footprint touches a wall; contacts : contact onsets so far
    sweep : sweeps so far (changes when ``sonar_*`` do)
    sonar_range : (U,) last sweep's ranges [m], +inf for no echo, NaN for no reading
    sonar_points : (U, 2) last sweep's echoes in the world frame [m], NaN for none
    solves : assistance steps so far (changes when the fields below do)
    points : (P, 2) obstacle points the last assistance step used [m]
    segments : (L, 4) obstacle segments ``x1, y1, x2, y2`` it used [m]
    predicted : (k, 3) the assistance's predicted robot poses, NaN-padded
    status : its status (:class:`~mpcteleop.avoidance.base.Status`); solve_ms : wall time
    monitor : the share of the commanded forward speed the collision monitor let through at
        the last tick (below 1: limiting; :mod:`mpcteleop.avoidance.monitor`)
    active_constraints : the obstacle constraints of the last assistance step after culling
    """

    tick: int
    t_s: float
    x_s: FloatArray
    xd_s: FloatArray
    x_h: FloatArray
    f_m: FloatArray
    f_c: FloatArray
    c_d: FloatArray
    clutch: bool
    hold: int
    in_contact: bool
    contacts: int
    sweep: int
    sonar_range: FloatArray
    sonar_points: FloatArray
    solves: int
    points: FloatArray
    segments: FloatArray
    predicted: FloatArray
    status: int
    solve_ms: float
    monitor: float = 1.0
    active_constraints: int = 0
