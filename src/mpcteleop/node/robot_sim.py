"""The project's P3-DX in a world, in real time, for a live node to drive (transport-free).

:class:`RobotSim` advances the robot block (:class:`~mpcteleop.robot.Robot`: the onboard
loop's limits, the exact arc (3.1), walls that stop it) at ``physics_dt_s``, toward the last
``cmd_vel`` it was given (RosAria's own watchdog: a command older than
:data:`CMD_TIMEOUT_S` is zero); fires the sonar ring (:class:`~mpcteleop.sonar.SonarRing`)
every ``sim.sonar_period_ticks`` and, with a laser, a 180-beam scan over the front half at
:data:`LASER_PERIOD_S`. Contact onsets are events. The ROS adapters publish what it gives.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..geometry import FloatArray, ray_cast
from ..params import SystemParams
from ..robot import Robot, RobotState
from ..sim.world import World
from ..sonar import SonarRing, SonarState, transducer_poses

__all__ = ["CMD_TIMEOUT_S", "LASER_BEAMS", "LASER_PERIOD_S", "ContactEvent", "RobotSim"]

CMD_TIMEOUT_S = 0.6  # RosAria stops a robot whose cmd_vel is this old (its cmd_vel_timeout)
LASER_BEAMS = 180
LASER_PERIOD_S = 0.1  # a SICK LMS/Hokuyo scan rate
LASER_RANGE_M = 8.0
LASER_POSE = (0.16, 0.0, 0.0)  # the laser on the P3-DX's front plate, base_link [m, m, rad]
NO_ECHO_RANGE_M = 5.0  # ARIA reports silence as a reading at about 5 m


@dataclass(frozen=True, slots=True)
class ContactEvent:
    """The footprint met a wall: time [s], pose (3,), onsets so far."""

    t_s: float
    pose: tuple[float, float, float]
    contacts: int


class RobotSim:
    """The robot, its sensors and its world (module notes).

    Parameters
    ----------
    world : walls and a start pose
    params : the robot, the sonar ring, the sonar period
    seed : seeds the sonar noise
    physics_dt_s : the integration step [s]
    """

    def __init__(
        self, world: World, params: SystemParams, seed: int = 0, physics_dt_s: float = 0.002
    ) -> None:
        if world.start is None:
            raise ValueError(f"world {world.name!r} has no start pose")
        self.world, self.params, self.dt = world, params, physics_dt_s
        self.robot = Robot(params.robot, physics_dt_s)
        self.state: RobotState = self.robot.initial_state(np.asarray(world.start, dtype=float))
        self.ring = SonarRing(params.sonar)
        self.units = transducer_poses(params.sonar.units)
        self._ring_state: SonarState = self.ring.initial_state()
        self._rng = np.random.default_rng(seed)
        self.sonar_period_s = params.sim.sonar_period_ticks * params.sim.tick_s
        self.t_s = 0.0
        self._cmd = (0.0, 0.0)
        self._cmd_t = -math.inf
        self.contacts = 0
        self._in_contact = False
        self.robot.warmup()

    def command(self, t_s: float, v_m_s: float, omega_rad_s: float) -> None:
        """A ``cmd_vel`` at ``t_s`` (non-finite: ignored, as RosAria's range checks)."""
        if math.isfinite(v_m_s) and math.isfinite(omega_rad_s):
            self._cmd, self._cmd_t = (v_m_s, omega_rad_s), t_s

    def advance(self, until_s: float) -> list[ContactEvent]:
        """Integrate up to ``until_s`` [s]; the contact onsets on the way."""
        events = []
        walls = self.world.walls
        while self.t_s + self.dt <= until_s + 1e-12:
            v, w = self._cmd if self.t_s - self._cmd_t <= CMD_TIMEOUT_S else (0.0, 0.0)
            self.state = self.robot.step(self.state, v, w, walls)
            self.t_s += self.dt
            if self.state.in_contact and not self._in_contact:
                self.contacts += 1
                x, y, th = (float(c) for c in self.state.pose)
                events.append(ContactEvent(self.t_s, (x, y, th), self.contacts))
            self._in_contact = self.state.in_contact
        return events

    @property
    def pose(self) -> FloatArray:
        """(3,) x [m], y [m], theta [rad]."""
        return np.asarray(self.state.pose, dtype=float).copy()

    def sonar(self) -> FloatArray:
        """One sweep of the ring as RosAria reports it: (N, 2) echoes in base_link [m],
        silence as a reading at :data:`NO_ECHO_RANGE_M`."""
        self._ring_state, sweep = self.ring.sweep(
            self._ring_state, self.pose, self.world.walls, self._rng
        )
        r = np.where(np.isfinite(sweep.ranges), sweep.ranges, NO_ECHO_RANGE_M)
        u = self.units
        return np.column_stack((u[:, 0] + r * np.cos(u[:, 2]), u[:, 1] + r * np.sin(u[:, 2])))

    def laser(self) -> tuple[float, float, FloatArray]:
        """One scan: angle_min [rad], angle_increment [rad], ranges (180,) [m] (+inf: none),
        in the laser frame at :data:`LASER_POSE`."""
        x, y, th = (float(c) for c in self.pose)
        lx, ly, lth = LASER_POSE
        c, s = math.cos(th), math.sin(th)
        origin = np.array([[x + c * lx - s * ly, y + s * lx + c * ly]])
        inc = math.pi / (LASER_BEAMS - 1)
        angles = -0.5 * math.pi + inc * np.arange(LASER_BEAMS)
        ranges, _ = ray_cast(
            np.repeat(origin, LASER_BEAMS, axis=0), th + lth + angles, self.world.walls,
            LASER_RANGE_M,
        )  # fmt: skip
        return -0.5 * math.pi, inc, ranges
