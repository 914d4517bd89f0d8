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
from typing import NamedTuple

import numpy as np

from ._jit import jit
from .geometry import FloatArray, circle_overlaps, swept_circle_fraction
from .params import RobotParams

__all__ = [
    "OVERLAP_TOL_M",
    "Motion",
    "Robot",
    "RobotLimits",
    "RobotState",
    "arc_step",
    "drive_tick",
    "new_motion",
]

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


class RobotLimits(NamedTuple):
    """The onboard controller's limits (:class:`~mpcteleop.params.RobotParams`), by name.

    max_speed_m_s : |v| at most [m/s]; max_turn_rate_rad_s : |omega| at most [rad/s]
    accel_m_s2 : |dv/dt| at most [m/s^2]; turn_accel_rad_s2 : |domega/dt| at most [rad/s^2]
    """

    max_speed_m_s: float
    max_turn_rate_rad_s: float
    accel_m_s2: float
    turn_accel_rad_s2: float

    @classmethod
    def of(cls, params: RobotParams) -> RobotLimits:
        """The limits of the robot ``params``."""
        return cls(
            max_speed_m_s=float(params.max_speed_m_s),
            max_turn_rate_rad_s=float(params.max_turn_rate_rad_s),
            accel_m_s2=float(params.accel_m_s2),
            turn_accel_rad_s2=float(params.turn_accel_rad_s2),
        )


class Motion(NamedTuple):
    """Where one tick of :func:`drive_tick` leaves the robot, as the arrays it writes into.

    pose : (3,) x [m], y [m], theta [rad] (unwrapped); xd : (3,) its task velocity
    J_s(theta) (v, omega) of (3.26) [m/s, m/s, rad/s]
    """

    pose: FloatArray
    xd: FloatArray


@jit
def new_motion() -> Motion:
    """An uninitialised :class:`Motion` (from Python or a kernel)."""
    return Motion(np.empty(3), np.empty(3))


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
    limits: RobotLimits,
    radius: float,
    walls: FloatArray,
    dt: float,
    out: Motion,
) -> tuple[float, float, bool]:
    """One tick of the onboard controller and the motion, with contact.

    The speeds approach the clipped command at most at the acceleration limits; the pose
    moves along the exact arc (see :func:`arc_step`); a translation that would bring the
    footprint into a wall stops at first contact (:func:`swept_circle_fraction`) and zeroes
    the forward speed, within ``limits``.

    Contact: the move was blocked, or the footprint at ``pose`` overlaps a wall by more
    than :data:`OVERLAP_TOL_M` (it started inside one; only the blocked move stops it).

    The new pose and task velocity (3.26) are written into ``out``.

    Returns
    -------
    v [m/s]; omega [rad/s]; contact
    """
    v_max, w_max = limits.max_speed_m_s, limits.max_turn_rate_rad_s
    v_cmd = min(v_max, max(-v_max, v_des))
    w_cmd = min(w_max, max(-w_max, omega_des))
    dv, dw = limits.accel_m_s2 * dt, limits.turn_accel_rad_s2 * dt
    v = v + min(dv, max(-dv, v_cmd - v))
    omega = omega + min(dw, max(-dw, w_cmd - omega))
    step = arc_step(pose, v, omega, dt)
    fraction = swept_circle_fraction(pose[:2], step[:2], radius, walls)
    blocked = fraction < 1.0
    if blocked:
        v = 0.0
    contact = blocked or circle_overlaps(pose[:2], radius - OVERLAP_TOL_M, walls)
    new, xd = out.pose, out.xd
    new[0] = pose[0] + fraction * step[0]
    new[1] = pose[1] + fraction * step[1]
    new[2] = pose[2] + step[2]
    xd[0] = v * math.cos(new[2])
    xd[1] = v * math.sin(new[2])
    xd[2] = omega
    return v, omega, contact


class Robot:
    """Block: onboard velocity controller (acceleration and speed limits) and contact."""

    def __init__(self, params: RobotParams, dt_s: float) -> None:
        self.params = params
        self.dt_s = dt_s
        self.limits = RobotLimits.of(params)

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
        out = new_motion()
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
        return RobotState(pose=out.pose, xd=out.xd, v=v, omega=omega, in_contact=contact)
