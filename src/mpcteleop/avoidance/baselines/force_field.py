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

import numpy as np

from ...geometry import FloatArray, world_to_robot
from ...params import ForceFieldParams, SystemParams
from ..base import AssistCommand, Envelope, Observation, ObstacleModel, Status
from .stop_zones import finite_points, operator_forward_command

__all__ = ["ForceField", "ForceFieldParams", "repulsion"]


def repulsion(
    position: FloatArray, points: FloatArray, params: ForceFieldParams, envelope: Envelope
) -> tuple[FloatArray, int]:
    """The repulsive planar command at ``position`` from ``points``; see the module notes.

    Parameters
    ----------
    position : (2,) robot centre [m]
    points : (P, 2) obstacle points [m]; non-finite rows are ignored
    params : the field
    envelope : the collision radius and command bound of the system

    Returns
    -------
    c_xy : (2,) repulsive velocity [m/s], ``|c_xy| <= envelope.max_command_m_s``
    n_active : number of points within the influence distance
    """
    p = finite_points(points)
    if p.shape[0] == 0:
        return np.zeros(2), 0
    delta = p - np.asarray(position, dtype=float)[:2]
    dist = np.hypot(delta[:, 0], delta[:, 1])
    clearance = np.maximum(dist - envelope.radius_m, params.min_clearance_m)
    near = clearance < params.influence_m
    n_active = int(np.count_nonzero(near))
    if n_active == 0:
        return np.zeros(2), 0
    mag = params.gain_m2_s * (1.0 / clearance[near] - 1.0 / params.influence_m)
    mag = np.minimum(mag, envelope.max_command_m_s)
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
    envelope : the collision radius and command bound of the system
    """

    name = "force-field"
    obstacles: ObstacleModel = "points"

    def __init__(self, params: ForceFieldParams, envelope: Envelope) -> None:
        self.params = params
        self.envelope = envelope

    @classmethod
    def from_system(cls, params: SystemParams) -> ForceField:
        """The field of ``params.force_field`` with the system's envelope."""
        return cls(params.force_field, Envelope.of(params))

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
        c_xy, n_active = repulsion(obs.x_s[:2], obs.points, p, self.envelope)
        th = float(obs.x_s[2])
        _, lateral = world_to_robot(math.cos(th), math.sin(th), float(c_xy[0]), float(c_xy[1]))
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
