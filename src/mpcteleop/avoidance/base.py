"""The one interface every assistance method implements, so the loop never knows which runs.

The loop calls ``assist.step(obs)`` once per solve period with an :class:`Observation` and
holds the returned ``c_d`` (a zero-order hold) until the next call. An assistance declares
which obstacle model it needs (``obstacles``): the loop then feeds it the point memory
(4.17), the segment stack (Table 5.3), or nothing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Literal, Protocol

import numpy as np

from ..geometry import FloatArray
from ..params import SystemParams
from ..sonar import transducer_poses
from .mpc.unseen import field_of_view_half_rad

__all__ = [
    "STATUS_NAMES",
    "AssistCommand",
    "Assistance",
    "Envelope",
    "NoAssistance",
    "Observation",
    "Status",
    "collision_radius_m",
    "placement_radius_m",
]

ObstacleModel = Literal["none", "points", "segments"]


class Status(IntEnum):
    """Outcome codes of one assistance step, stored as ``mpc_status`` in the trace (ints)."""

    OK = 0  # solved, every constraint met
    INACTIVE = 1  # nothing in reach: the free-space answer, no solve needed
    SOFT = 2  # solved with some soft-constraint slack (an infeasible problem, E16)
    FAILED = 3  # the solver failed; the fallback command was applied (E16)
    LATE = 4  # the solve took longer than its period; the fallback command was applied
    ERROR = 5  # the step raised; the loop held the robot (see sim.watchdog)


STATUS_NAMES: dict[int, str] = {int(s): s.name.lower() for s in Status}  # as in metrics


@dataclass(frozen=True, slots=True)
class Observation:
    """What an assistance sees at a solve instant.

    Attributes
    ----------
    t_s : time of the data [s]
    x_s : (3,) slave pose (x [m], y [m], theta [rad]) from odometry
    xd_s : (3,) slave task velocity [m/s, m/s, rad/s]
    force_t_s : (K,) times of the recent hand-force samples [s], increasing, last = t_s
    force : (K, 3) the recent hand forces f_m [N, N, N m] (for the forecast (4.7))
    points : (P, 2) obstacle points in the world frame [m] (point memory (4.17))
    segments : (S, 4) obstacle segments ``x1, y1, x2, y2`` in the world frame [m]
    """

    t_s: float
    x_s: FloatArray
    xd_s: FloatArray
    force_t_s: FloatArray
    force: FloatArray
    points: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    segments: FloatArray = field(default_factory=lambda: np.zeros((0, 4)))


@dataclass(frozen=True, slots=True)
class AssistCommand:
    """The answer of one assistance step; always finite and bounded (E16).

    Attributes
    ----------
    c_d : (3,) autonomous velocity command [m/s, m/s, rad/s] (3.6)
    status : a :class:`Status` code
    solve_ms : wall time of the step [ms]
    active_constraints : number of obstacle constraints in the problem after culling
    predicted : (k, 3) predicted slave poses over the horizon (empty if none)
    """

    c_d: FloatArray
    status: int = Status.INACTIVE
    solve_ms: float = 0.0
    active_constraints: int = 0
    predicted: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))


class Assistance(Protocol):
    """An assistance method: collision avoidance or a baseline.

    One may also define ``observe(obs) -> Observation``: the observation with the obstacles
    of its own model added (an MPC's arc over the unseen rear, E21); the loop's collision
    monitor then keeps the robot from those too.
    """

    name: str
    obstacles: ObstacleModel

    def reset(self) -> None:
        """Forget everything learned in a previous run (warm starts, histories)."""

    def warmup(self) -> None:
        """Compile (or load from the cache) every kernel :meth:`step` calls, leaving the
        state as it was: the loop calls it before its clock starts."""

    def step(self, obs: Observation) -> AssistCommand:
        """The command to hold until the next call."""
        ...


class NoAssistance:
    """The ``none`` assistance: c_d = 0, the plain teleoperation of chapter 3."""

    name = "none"
    obstacles: ObstacleModel = "none"

    def reset(self) -> None:
        """Nothing to forget: the plain teleoperation keeps no state."""
        return None

    def warmup(self) -> None:
        """Nothing to compile."""
        return None  # nothing compiled

    def step(self, obs: Observation) -> AssistCommand:
        """c_d = 0 (3.6) with status INACTIVE, whatever ``obs`` holds."""
        return AssistCommand(c_d=np.zeros(3))


def placement_radius_m(params: SystemParams) -> float:
    """The least collision radius about obstacle points that keeps the footprint clear [m].

    In ``sensor`` placement the points are the echoes themselves: the footprint radius. In
    the thesis's placement (4.15) a point sits at centre + range, displaced from the echo
    by the transducer's offset s from the centre (E13), so by the triangle inequality a
    radius of ``footprint + max |s|`` is needed to keep the footprint off the echo from every
    later pose; the thesis's r = 0.15 m relies on the displacement pointing at the robot,
    which fails at convex corners and wall ends (E22).
    """
    footprint = float(params.robot.radius_m)
    if params.sonar.mode == "sensor":
        return footprint
    offsets = [math.hypot(x, y) for x, y, _ in params.sonar.units]
    return footprint + max(offsets)


@dataclass(frozen=True, slots=True)
class Envelope:
    """What every assistance keeps to, derived from the system, not tuned per method.

    The one place the collision radius and the field of view are derived from the
    parameters: the MPC (:class:`~.mpc.assistance.MpcAssistance`), the baselines and the
    solver benchmark (:mod:`mpcteleop.bench.solver`) all take them from here.

    Attributes
    ----------
    radius_m : collision radius about the robot centre [m] (:func:`collision_radius_m`)
    fov_half_rad : half-angle of the sonar ring's field of view about the heading [rad]
        (:func:`~.mpc.unseen.field_of_view_half_rad`: every transducer heading +- half the
        beam width); beyond it lies the unseen sector (E21)
    max_command_m_s : bound on the planar |c_d| [m/s]: the master's force limit through a,
        by (3.24), ``a_x * master.force_limit[0]`` (2 m/s for 20 N), the largest command
        whose felt force the device can render along the heading
    """

    radius_m: float
    fov_half_rad: float
    max_command_m_s: float

    @classmethod
    def of(cls, params: SystemParams) -> Envelope:
        """The envelope of ``params``."""
        sonar = params.sonar
        return cls(
            radius_m=collision_radius_m(params),
            fov_half_rad=field_of_view_half_rad(
                transducer_poses(sonar.units), math.radians(sonar.beam_width_deg)
            ),
            max_command_m_s=float(params.teleop.admittance[0] * params.master.force_limit[0]),
        )


def collision_radius_m(params: SystemParams) -> float:
    """The collision radius every assistance keeps from obstacle points [m].

    ``mpc.radius_m`` (r of Table 6.1), raised to the footprint radius in ``sensor``
    placement, where r is measured from true echo points and a smaller one is unsafe by
    construction (E22). In the thesis's placement it is r as the thesis states it.
    """
    r = float(params.mpc.radius_m)
    if params.sonar.mode == "sensor":
        return max(r, float(params.robot.radius_m))
    return r
