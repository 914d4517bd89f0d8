"""Baseline ``force-field``: repulsive range-to-force haptic feedback.

The conventional haptic aid the thesis reviews in chapter 2.3: obstacles produce repulsive
force fields that the operator feels through the master (Diolaiti and Melchiorri, 2002,
"Teleoperation of a mobile robot through haptic feedback", IEEE HAVE; Lee et al., 2005,
"Haptic teleoperation of a mobile robot: a user study", Presence 14(3)). The magnitude law is
Khatib's repulsive potential (Khatib, 1986, IJRR 5(1)): with d the clearance of an obstacle
point beyond the collision radius and d0 the influence distance,

    m(d) = min(m_max, k (1/d - 1/d0))  for d < d0,   0 otherwise.

Here the field is a velocity-type command c_d (3.6) in the plane, felt as
``f_c = a^-1 P(theta) c_d`` by (3.24) with W_xc = I (E3), exactly the channel the MPC uses,
so the comparison is fair. Only the heading component of c_d acts on the robot and is felt
(E18); a push across the heading is neither felt nor obeyed.

Combining many points
---------------------
The point memory (4.17) holds the same wall many times (30 sweeps), so summing one field per
point would scale the push with the number of sweeps. The field is instead

    c_d = -m_max_i * (sum_i m_i u_i) / (sum_i m_i),  theta component 0,

u_i the unit vector from the robot centre to point i: the strongest point sets the magnitude,
the magnitude-weighted mean direction sets the direction, so repeated points change nothing
and symmetric walls (a corridor) cancel across the heading.

Steering
--------
A push across the heading is lost on a differential drive (E18). On the two-axis masters
of Diolaiti and Melchiorri and of Lee et al., where one handle axis commands the turn rate,
the lateral part of the field steers the robot away; the same is done here with a rotational
component ``c_theta = k_s sign(u) (n . c_xy)``, n the left normal of the heading and u the
operator's forward command (reversing flips the sense), felt as a torque by (3.24).
``steer_gain_1_m = 0`` gives the pure planar field.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from ..geometry import FloatArray
from ..params import SystemParams
from .base import AssistCommand, Observation, ObstacleModel, Status
from .stop_zones import collision_radius, finite_points, max_command, operator_forward_command

__all__ = ["ForceField", "ForceFieldParams", "repulsion"]


@dataclass(frozen=True, slots=True, kw_only=True)
class ForceFieldParams:
    """Parameters of the repulsive field.

    Attributes
    ----------
    radius_m : collision radius about the robot centre [m] (the MPC's r, Table 6.1, E13)
    influence_m : d0, clearance beyond which a point exerts nothing [m]
    gain_m2_s : k of ``k (1/d - 1/d0)`` [m^2/s]
    max_command_m_s : m_max, bound on the planar |c_d| [m/s]; the felt force is at most
        m_max / a_x (20 N, the master's force limit, for 2 m/s; see ``stop_zones.max_command``)
    min_clearance_m : d is floored here so that 1/d stays finite [m]
    steer_gain_1_m : k_s, turn-rate command per lateral push [(rad/s)/(m/s)]
    max_turn_rad_s : bound on the rotational component of c_d [rad/s]
    """

    radius_m: float = 0.15
    influence_m: float = 0.8
    gain_m2_s: float = 0.08
    max_command_m_s: float = 2.0
    min_clearance_m: float = 0.01
    steer_gain_1_m: float = 2.0
    max_turn_rad_s: float = 1.5

    def __post_init__(self) -> None:
        for name in ("radius_m", "influence_m", "gain_m2_s", "max_command_m_s", "min_clearance_m"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ConfigError(f"{name} must be a positive finite number, got {v!r}")
        for name in ("steer_gain_1_m", "max_turn_rad_s"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ConfigError(f"{name} must be a non-negative finite number, got {v!r}")
        if self.min_clearance_m >= self.influence_m:
            raise ConfigError(
                f"min_clearance_m ({self.min_clearance_m}) must be below influence_m "
                f"({self.influence_m})"
            )


def repulsion(
    position: FloatArray, points: FloatArray, params: ForceFieldParams
) -> tuple[FloatArray, int]:
    """The repulsive planar command at ``position`` from ``points``; see the module notes.

    Parameters
    ----------
    position : (2,) robot centre [m]
    points : (P, 2) obstacle points [m]; non-finite rows are ignored
    params : the field

    Returns
    -------
    c_xy : (2,) repulsive velocity [m/s], ``|c_xy| <= max_command_m_s``
    n_active : number of points within the influence distance
    """
    p = finite_points(points)
    if p.shape[0] == 0:
        return np.zeros(2), 0
    delta = p - np.asarray(position, dtype=float)[:2]
    dist = np.hypot(delta[:, 0], delta[:, 1])
    clearance = np.maximum(dist - params.radius_m, params.min_clearance_m)
    near = clearance < params.influence_m
    n_active = int(np.count_nonzero(near))
    if n_active == 0:
        return np.zeros(2), 0
    mag = params.gain_m2_s * (1.0 / clearance[near] - 1.0 / params.influence_m)
    mag = np.minimum(mag, params.max_command_m_s)
    # A point at the centre has no direction: it is skipped (it cannot tell where to push).
    d_near = dist[near]
    has_dir = d_near > 1e-9
    if not np.any(has_dir):
        return np.zeros(2), n_active
    u = delta[near][has_dir] / d_near[has_dir, None]
    w = mag[has_dir]
    mean_dir = (w[:, None] * u).sum(axis=0) / w.sum()
    return np.asarray(-float(w.max()) * mean_dir), n_active


class ForceField:
    """The ``force-field`` assistance: a repulsive c_d from the sonar point memory.

    Parameters
    ----------
    params : the field
    """

    name = "force-field"
    obstacles: ObstacleModel = "points"

    def __init__(self, params: ForceFieldParams) -> None:
        self.params = params

    @classmethod
    def from_system(cls, params: SystemParams) -> ForceField:
        """The field with its defaults, the collision radius and force bound of ``params``."""
        return cls(
            ForceFieldParams(radius_m=collision_radius(params), max_command_m_s=max_command(params))
        )

    def reset(self) -> None:
        """Nothing to forget: the field depends on the observation alone."""
        return None

    def warmup(self) -> None:
        """Nothing to compile: the field is plain numpy."""
        return None  # plain numpy: nothing compiled

    def step(self, obs: Observation) -> AssistCommand:
        """The repulsive command at the observed pose; zero where no point is within d0."""
        t0 = time.perf_counter()
        if not np.all(np.isfinite(obs.x_s[:2])):
            return AssistCommand(c_d=np.zeros(3), status=Status.FAILED)
        p = self.params
        c_xy, n_active = repulsion(obs.x_s[:2], obs.points, p)
        th = float(obs.x_s[2])
        lateral = -math.sin(th) * float(c_xy[0]) + math.cos(th) * float(c_xy[1])
        u = operator_forward_command(obs, 1.0)  # only its sign matters
        sense = -1.0 if u < 0.0 else 1.0
        c_th = float(
            np.clip(p.steer_gain_1_m * sense * lateral, -p.max_turn_rad_s, p.max_turn_rad_s)
        )
        status = Status.OK if n_active else Status.INACTIVE
        return AssistCommand(
            c_d=np.array([c_xy[0], c_xy[1], c_th]),
            status=status,
            solve_ms=1e3 * (time.perf_counter() - t0),
            active_constraints=n_active,
        )
