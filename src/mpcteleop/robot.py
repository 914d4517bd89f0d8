"""The slave: a P3-DX differential-drive robot with its onboard velocity controller.

The robot integrates the unicycle exactly over each tick (an arc of constant v and omega),
so the nonholonomic constraint (3.1) holds to rounding. Walls are solid: a translation that
would bring the circular footprint into a wall is cut at first contact and the forward
speed is zeroed (a differential drive cannot slide sideways); turning in place is always
free because the footprint is a circle about the rotation centre.

Contact is a blocked move, or a footprint that overlaps a wall (:data:`OVERLAP_TOL_M`): a
robot started inside a wall may move only so as not to go deeper, and so may drive out
through it, in contact all the way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._jit import jit
from .geometry import FloatArray, circle_overlaps, swept_circle_fraction
from .params import RobotParams

__all__ = ["OVERLAP_TOL_M", "Robot", "RobotState", "arc_step", "drive_tick"]

# Depth under the radius at which the footprint overlaps a wall [m]. A blocked move leaves
# the centre at the radius up to the rounding of the first-touch solve, a few ulp of the
# coordinates (1e-13 m at 1 km); 1 nm is far above that, so a robot resting against a
# wall is not in contact, and far below any overlap that matters (the margins are cm).
OVERLAP_TOL_M = 1e-9


@jit
def arc_step(pose: FloatArray, v: float, omega: float, dt_s: float) -> FloatArray:
    """Exact pose increment of the unicycle over ``dt_s`` at constant (v, omega), (3.1), (3.26).

    ``dx = v dt sinc(omega dt / 2) (cos, sin)(theta + omega dt / 2)``, the chord of the arc;
    it satisfies (3.1) at every instant and reduces to a straight line when omega = 0.

    Returns
    -------
    (3,) increment (dx [m], dy [m], dtheta [rad]).
    """
    half = 0.5 * omega * dt_s
    chord = v * dt_s * (math.sin(half) / half if abs(half) > 1e-12 else 1.0)
    heading = pose[2] + half
    return np.array([chord * math.cos(heading), chord * math.sin(heading), omega * dt_s])


@dataclass(slots=True)
class RobotState:
    """Pose (x [m], y [m], theta [rad], theta unwrapped), its rate, and the robot's speeds."""

    pose: FloatArray
    xd: FloatArray  # task velocity J_s(theta) (v, omega) of (3.26)
    v: float = 0.0
    omega: float = 0.0
    in_contact: bool = False


@jit
def drive_tick(
    pose: FloatArray,
    v: float,
    omega: float,
    v_des: float,
    omega_des: float,
    limits: FloatArray,
    radius: float,
    walls: FloatArray,
    dt: float,
    out: FloatArray,
) -> tuple[float, float, bool]:
    """One tick of the onboard controller and the motion, with contact.

    The speeds approach the clipped command at most at the acceleration limits; the pose
    moves along the exact arc (see :func:`arc_step`); a translation that would bring the
    footprint into a wall stops at first contact (:func:`swept_circle_fraction`) and zeroes
    the forward speed. ``limits`` is (max speed, max turn rate, accel, turn accel).

    Contact: the move was blocked, or the footprint at ``pose`` overlaps a wall by more
    than :data:`OVERLAP_TOL_M` (it started inside one; only the blocked move stops it).

    The new pose and task velocity (3.26) are written into ``out`` (6,).

    Returns
    -------
    v [m/s]; omega [rad/s]; contact
    """
    v_cmd = min(limits[0], max(-limits[0], v_des))
    w_cmd = min(limits[1], max(-limits[1], omega_des))
    dv, dw = limits[2] * dt, limits[3] * dt
    v = v + min(dv, max(-dv, v_cmd - v))
    omega = omega + min(dw, max(-dw, w_cmd - omega))
    step = arc_step(pose, v, omega, dt)
    fraction = swept_circle_fraction(pose[:2], step[:2], radius, walls)
    blocked = fraction < 1.0
    if blocked:
        v = 0.0
    contact = blocked or circle_overlaps(pose[:2], radius - OVERLAP_TOL_M, walls)
    out[0] = pose[0] + fraction * step[0]
    out[1] = pose[1] + fraction * step[1]
    out[2] = pose[2] + step[2]
    out[3] = v * math.cos(out[2])
    out[4] = v * math.sin(out[2])
    out[5] = omega
    return v, omega, contact


class Robot:
    """Block: onboard velocity controller (acceleration and speed limits) and contact."""

    def __init__(self, params: RobotParams, dt_s: float) -> None:
        self.params = params
        self.dt_s = dt_s
        self.limits = np.array(
            [
                params.max_speed_m_s,
                params.max_turn_rate_rad_s,
                params.accel_m_s2,
                params.turn_accel_rad_s2,
            ]
        )

    def initial_state(self, pose: FloatArray) -> RobotState:
        """The robot at rest at ``pose`` (3,) (x [m], y [m], theta [rad]), out of contact."""
        return RobotState(pose=np.asarray(pose, dtype=float).copy(), xd=np.zeros(3))

    def warmup(self) -> None:
        """Compile (or load) the kernels of :meth:`step`."""
        self.step(self.initial_state(np.zeros(3)), 0.0, 0.0, np.array([[1.0, -1.0, 1.0, 1.0]]))

    def step(
        self, state: RobotState, v_des: float, omega_des: float, walls: FloatArray
    ) -> RobotState:
        """Track the commanded (v, omega) within the limits, then move, stopping at walls.

        Parameters
        ----------
        v_des, omega_des : commanded speeds [m/s], [rad/s] (3.21)
        walls : (M, 4) wall segments near the robot [m]
        """
        out = np.empty(6)
        v, omega, contact = drive_tick(
            state.pose,
            state.v,
            state.omega,
            v_des,
            omega_des,
            self.limits,
            self.params.radius_m,
            walls,
            self.dt_s,
            out,
        )
        return RobotState(pose=out[0:3], xd=out[3:6], v=v, omega=omega, in_contact=contact)
