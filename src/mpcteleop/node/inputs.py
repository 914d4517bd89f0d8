"""What reaches the node core and what it hands back: plain dataclasses, no ROS types.

The adapters (:mod:`.ros1`, :mod:`.ros2`) turn each message into one of the inputs below,
stamped with the node's own clock at arrival (``t_s``), and publish the outputs. Units are
SI; poses are planar (x [m], y [m], theta [rad]); frames are names as in the messages.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..geometry import FloatArray

__all__ = [
    "CloudIn",
    "NodeOutput",
    "OdomIn",
    "RangeIn",
    "ScanIn",
    "SolveReport",
    "TransformIn",
    "TwistIn",
    "WrenchIn",
]


@dataclass(frozen=True, slots=True)
class TwistIn:
    """The operator's joystick (``cmd_vel_teleop``): v [m/s], omega [rad/s]."""

    t_s: float
    v_m_s: float
    omega_rad_s: float


@dataclass(frozen=True, slots=True)
class WrenchIn:
    """The operator's hand force on a haptic handle: (f_x [N], f_y [N], tau_z [N m])."""

    t_s: float
    force: tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class OdomIn:
    """Odometry: the pose in the odometry frame and the body twist (v [m/s], omega [rad/s],
    REP 105: the twist is in the robot frame)."""

    t_s: float
    pose: tuple[float, float, float]
    v_m_s: float
    omega_rad_s: float


@dataclass(frozen=True, slots=True)
class ScanIn:
    """A 2D laser scan (sensor_msgs/LaserScan) in ``frame``; ranges [m] (REP 117: +inf no
    return, NaN no reading)."""

    t_s: float
    stream: str
    frame: str
    angle_min_rad: float
    angle_increment_rad: float
    range_min_m: float
    range_max_m: float
    ranges: FloatArray


@dataclass(frozen=True, slots=True)
class CloudIn:
    """Points (P, 2) [m] in ``frame`` (PointCloud, PointCloud2 flattened to the plane);
    non-finite rows are no echo. ``ring`` marks the robot's sonar ring (one point per
    transducer, in the order of ``params.sonar.units``), which feeds the obstacle model."""

    t_s: float
    stream: str
    frame: str
    xy: FloatArray
    ring: bool = False


@dataclass(frozen=True, slots=True)
class RangeIn:
    """One range reading (sensor_msgs/Range) along the x axis of ``frame`` [m]."""

    t_s: float
    stream: str
    frame: str
    range_m: float
    min_m: float
    max_m: float


@dataclass(frozen=True, slots=True)
class TransformIn:
    """``child`` placed in ``parent`` at (x [m], y [m], yaw [rad]) (one TF transform)."""

    t_s: float
    parent: str
    child: str
    pose: tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class SolveReport:
    """One assistance step: its status, timing and what it saw and planned (world frame)."""

    t_s: float
    status: int
    solve_ms: float
    active_constraints: int
    c_d: FloatArray  # (3,) [m/s, m/s, rad/s]
    predicted: FloatArray  # (k, 3) poses
    points: FloatArray  # (P, 2)
    segments: FloatArray  # (S, 4)


@dataclass(frozen=True, slots=True)
class NodeOutput:
    """What one :meth:`~.core.NodeCore.step` publishes.

    cmd : (v [m/s], omega [rad/s]) for ``cmd_vel``: checked and held to the robot's limits
    felt : (3,) the felt force f_c (3.24) [N, N, N m] for ``/haptic/felt_wrench``
    hold : why the command is held ('none', 'operator', 'odometry', 'assist_error',
        'stale_sensor'); a collision-monitor limit is not a hold
    solve : the assistance step of this call, if one ran
    """

    t_s: float
    cmd: tuple[float, float]
    felt: FloatArray
    hold: str
    monitor_share: float = 1.0
    solve: SolveReport | None = None
    stale_streams: tuple[str, ...] = field(default=())

    @staticmethod
    def zero_felt() -> FloatArray:
        """(3,) zeros: no force to render."""
        return np.zeros(3)
