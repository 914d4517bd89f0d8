"""Baseline ``stop-zones``: slowdown and stop zones on the commanded velocity.

A velocity filter in the manner of the ROS 2 Nav2 Collision Monitor (Macenski et al., the
``nav2_collision_monitor`` package): zones fixed to the robot trigger when at least
``min_points`` obstacle points fall inside them, and the most aggressive zone wins:

- **stop**: a box ahead of the robot, ``stop_distance_m`` beyond the collision radius: the
  forward motion is cancelled;
- **slowdown**: a longer box ahead: the forward velocity is scaled by ``slowdown_ratio``;
- **approach**: the robot's current arc (forward speed, turn rate) is simulated ahead in
  steps of ``simulation_time_step_s``; if the collision radius would touch a point within
  ``time_before_collision_s`` = M, the forward velocity is scaled so that the collision is
  again M ahead (scale = t_collision / M).

Only the forward motion is filtered: the footprint is a circle about the rotation centre, so
turning never collides, and the front sonars see nothing behind (the operator may always
back off). The filter acts through c_d, the only channel the framework gives an assistance,
and the operator feels it by (3.24).

How c_d changes the velocity (the model this module and :mod:`.cbf` share)
--------------------------------------------------------------------------
With P(theta) the projection on the heading h, (3.16)-(3.21) give ``P_uxx = w_x/(w_x+w_c) P``
and ``P_uxc = w_c/(w_x+w_c) P`` (E2). The robot's commanded forward speed changes at once by
``w_c/(w_x+w_c) (h . c_d)`` (one half with W_xc = I), and in steady state (equal master and
slave velocities, zero tracking error, any Sigma) the forward speed is

    v = (omega_x a_x (h . f_m) + omega_c (h . c_d)) / (1 - omega_x (1 - Omega_x)),

``omega_x = w_x/(w_x+w_c)``, ``omega_c = w_c/(w_x+w_c)``: 5/6 (a_x h.f_m + h.c_d) with the
Table 6.1 defaults. The operator's forward command is u = a_x (h . f_m) [m/s], the admittance
term of (3.14); scaling the resulting velocity by s in [0, 1] therefore takes
``h . c_d = -(1 - s) (g_f / g_c) u``, and c_d = 0 across the heading (it would change nothing,
E18) and in rotation.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ...geometry import FloatArray, world_to_robot
from ...params import StopZonesParams, SystemParams, TeleopParams
from ..base import AssistCommand, Envelope, Observation, ObstacleModel, Status

__all__ = [
    "SpeedResponse",
    "StopZones",
    "finite_points",
    "operator_forward_command",
    "time_to_collision",
]


def finite_points(points: FloatArray) -> FloatArray:
    """The rows of ``points`` (P, 2) [m] with finite coordinates, as a float (Q, 2) array."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    return np.ascontiguousarray(p[np.isfinite(p).all(axis=1)])


@dataclass(frozen=True, slots=True)
class SpeedResponse:
    """Steady-state forward-speed response ``v = g_f u + g_c (h . c_d)`` (see module notes).

    Attributes
    ----------
    g_f : gain of the operator's forward command u = a_x (h . f_m) [-]
    g_c : gain of the heading component of c_d [-]
    instant : immediate gain of h . c_d on the commanded speed, ``w_c / (w_x + w_c)`` [-]
    admittance_x : a_x [(m/s)/N]
    """

    g_f: float
    g_c: float
    instant: float
    admittance_x: float

    @classmethod
    def from_teleop(cls, p: TeleopParams) -> SpeedResponse:
        """The gains for the teleoperation parameters ``p`` (5/6, 5/6, 1/2 for Table 6.1)."""
        om_x = p.w_x / (p.w_x + p.w_c)
        om_c = p.w_c / (p.w_x + p.w_c)
        den = 1.0 - om_x * (1.0 - p.omega[0])
        return cls(g_f=om_x / den, g_c=om_c / den, instant=om_c, admittance_x=p.admittance[0])


def operator_forward_command(obs: Observation, admittance_x: float) -> float:
    """u = a_x (h . f_m) of the latest hand-force sample [m/s]; 0 before the first sample."""
    f = np.asarray(obs.force, dtype=float).reshape(-1, 3)
    if f.shape[0] == 0 or not np.all(np.isfinite(f[-1, :2])):
        return 0.0
    th = float(obs.x_s[2])
    return admittance_x * (math.cos(th) * float(f[-1, 0]) + math.sin(th) * float(f[-1, 1]))


def time_to_collision(
    pose: FloatArray,
    v_m_s: float,
    omega_rad_s: float,
    points: FloatArray,
    radius_m: float,
    horizon_s: float,
    step_s: float,
) -> float:
    """First time [s] at which a circle of ``radius_m`` on the robot's arc touches a point.

    The arc is the unicycle at constant (v, omega), sampled every ``step_s`` up to
    ``horizon_s`` (Nav2's approach model). Returns ``inf`` if nothing is touched, and 0 if
    a point is already inside the circle.

    Parameters
    ----------
    pose : (3,) x [m], y [m], theta [rad]
    points : (P, 2) obstacle points [m]
    """
    p = finite_points(points)
    if p.shape[0] == 0:
        return math.inf
    n = max(1, math.ceil(horizon_s / step_s))
    t = np.arange(n + 1) * step_s
    th = float(pose[2]) + omega_rad_s * t
    if abs(omega_rad_s) > 1e-9:
        x = pose[0] + v_m_s / omega_rad_s * (np.sin(th) - math.sin(float(pose[2])))
        y = pose[1] - v_m_s / omega_rad_s * (np.cos(th) - math.cos(float(pose[2])))
    else:
        x = pose[0] + v_m_s * t * math.cos(float(pose[2]))
        y = pose[1] + v_m_s * t * math.sin(float(pose[2]))
    d2 = (x[:, None] - p[None, :, 0]) ** 2 + (y[:, None] - p[None, :, 1]) ** 2
    hit = np.flatnonzero(d2.min(axis=1) <= radius_m * radius_m)
    return float(t[hit[0]]) if hit.size else math.inf


class StopZones:
    """The ``stop-zones`` assistance: Nav2-style stop, slowdown and approach zones.

    Parameters
    ----------
    params : the zones
    response : the speed response of the teleoperation controller (module notes)
    envelope : the collision radius and command bound of the system

    Notes
    -----
    Each step computes the forward-speed scale s = min over the triggered zones (1 when
    none), and returns ``c_d = -(1 - s) (g_f / g_c) u h`` where u > 0 is the operator's
    forward command; with u <= 0 (backing off) it returns 0. The approach model predicts
    with ``max(v_measured, g_f u)``, the larger of the current speed and the speed the
    operator asks for, so that slowing down does not by itself release the zone.
    """

    name = "stop-zones"
    obstacles: ObstacleModel = "points"

    def __init__(
        self, params: StopZonesParams, response: SpeedResponse, envelope: Envelope
    ) -> None:
        self.params = params
        self.response = response
        self.envelope = envelope

    @classmethod
    def from_system(cls, params: SystemParams) -> StopZones:
        """The zones of ``params.stop_zones`` with the system's gains and envelope."""
        return cls(params.stop_zones, SpeedResponse.from_teleop(params.teleop), Envelope.of(params))

    def reset(self) -> None:
        """Nothing to forget: the zones depend on the observation alone."""
        return None

    def warmup(self) -> None:
        """Nothing to compile: the zones are plain numpy."""
        return None  # plain numpy: nothing compiled

    def scale(self, obs: Observation, u_m_s: float) -> tuple[float, int]:
        """Forward-speed scale s in [0, 1] and the number of points inside the zones."""
        p, radius = self.params, self.envelope.radius_m
        pts = finite_points(obs.points)
        if pts.shape[0] == 0:
            return 1.0, 0
        x, y, th = (float(v) for v in obs.x_s[:3])
        c, s = math.cos(th), math.sin(th)
        ahead, side = world_to_robot(c, s, pts[:, 0] - x, pts[:, 1] - y)
        in_lane = (np.abs(side) <= radius + p.side_margin_m) & (ahead >= 0.0)
        n_stop = int(np.count_nonzero(in_lane & (ahead <= radius + p.stop_distance_m)))
        n_slow = int(np.count_nonzero(in_lane & (ahead <= radius + p.slowdown_distance_m)))
        scale = 1.0
        if n_slow >= p.min_points:
            scale = p.slowdown_ratio
        if n_stop >= p.min_points:
            return 0.0, n_slow
        v_meas = c * float(obs.xd_s[0]) + s * float(obs.xd_s[1])
        v_pred = max(v_meas, self.response.g_f * u_m_s, 0.0)
        if v_pred > 1e-6:
            t_hit = time_to_collision(
                obs.x_s,
                v_pred,
                float(obs.xd_s[2]),
                pts,
                radius,
                p.time_before_collision_s,
                p.simulation_time_step_s,
            )
            if t_hit < p.time_before_collision_s:
                scale = min(scale, t_hit / p.time_before_collision_s)
        return scale, n_slow

    def step(self, obs: Observation) -> AssistCommand:
        """The command of the zones for the observation ``obs``; see the class notes."""
        t0 = time.perf_counter()
        r = self.response
        u = operator_forward_command(obs, r.admittance_x)
        state_ok = bool(np.all(np.isfinite(obs.x_s)) and np.all(np.isfinite(obs.xd_s)))
        if not (math.isfinite(u) and state_ok):
            return AssistCommand(c_d=np.zeros(3), status=Status.FAILED)
        scale, n_zone = self.scale(obs, u)
        if u <= 0.0 or scale >= 1.0:
            return AssistCommand(
                c_d=np.zeros(3),
                status=Status.INACTIVE,
                solve_ms=1e3 * (time.perf_counter() - t0),
                active_constraints=n_zone,
            )
        c_h = max(-(1.0 - scale) * (r.g_f / r.g_c) * u, -self.envelope.max_command_m_s)
        th = float(obs.x_s[2])
        c_d = np.array([c_h * math.cos(th), c_h * math.sin(th), 0.0])
        return AssistCommand(
            c_d=c_d,
            status=Status.OK,
            solve_ms=1e3 * (time.perf_counter() - t0),
            active_constraints=n_zone,
        )
