"""The topics of an exported run: names as RosAria publishes them, standard types, frames.

Frames follow REP 103/105: ``map`` is the map of the walls (the world: ``map -> odom`` is
the identity, the simulated odometry does not drift), ``odom`` the odometry origin,
``base_link`` the robot, ``sonar_N`` transducer N (its x axis along the beam), from the
sonar poses of the parameters (the ARIA robot file's ``SonarUnit`` lines). Time is the
trace's, from an origin: a stamp is ``origin + round(t / 1 ns)`` of the tick's ``t = n dt``
(:func:`stamp_origin_ns`).
"""

from __future__ import annotations

from typing import Literal

from ..errors import ConfigError

__all__ = [
    "BASE_FRAME",
    "EPOCH_BASE_S",
    "HANDLE_FRAME",
    "LATCHED",
    "MAP_FRAME",
    "ODOM_FRAME",
    "POSE_RATE_HZ",
    "STAMP_ORIGINS",
    "TOPICS",
    "StampOrigin",
    "range_topic",
    "sonar_frame",
    "stamp_origin_ns",
]

MAP_FRAME = "map"
ODOM_FRAME = "odom"
BASE_FRAME = "base_link"
HANDLE_FRAME = "haptic_workspace"  # the master handle's workspace, centred

# Ticks are 1 kHz; the pose, TF, command, felt force and handle are published at RosAria's
# usual 100 Hz (a 1 kHz /tf makes a bag ten times larger for no view it improves). The hand
# force goes out every tick: the MPC's force forecast (4.7) fits a line to it, and a replay
# must see the samples the loop saw to give the same answer.
POSE_RATE_HZ = 100.0

TOPICS: dict[str, str] = {
    "/RosAria/pose": "nav_msgs/msg/Odometry",
    "/RosAria/sonar": "sensor_msgs/msg/PointCloud",
    "/RosAria/sonar_pointcloud2": "sensor_msgs/msg/PointCloud2",
    "/RosAria/cmd_vel": "geometry_msgs/msg/Twist",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/tf_static": "tf2_msgs/msg/TFMessage",
    "/haptic/operator_wrench": "geometry_msgs/msg/WrenchStamped",
    "/haptic/felt_wrench": "geometry_msgs/msg/WrenchStamped",
    "/haptic/handle_pose": "geometry_msgs/msg/PoseStamped",
    "/haptic/clutch": "std_msgs/msg/Bool",
    "/mpc/predicted_path": "nav_msgs/msg/Path",
    "/mpc/obstacles": "visualization_msgs/msg/MarkerArray",
    "/mpc/status": "diagnostic_msgs/msg/DiagnosticArray",
    "/map_walls": "visualization_msgs/msg/MarkerArray",
    "/map": "nav_msgs/msg/OccupancyGrid",
}
RANGE_TYPE = "sensor_msgs/msg/Range"
MANIFEST_TOPIC = "/mpcteleop/manifest"  # ROS 1 bags only: they have no metadata block
MANIFEST_TYPE = "std_msgs/msg/String"
MANIFEST_KEY = "mpcteleop.manifest"  # the key in rosbag2's metadata custom_data

# Published once and kept for late subscribers (transient local / latched).
LATCHED = frozenset({"/tf_static", "/map_walls", "/map", MANIFEST_TOPIC})

StampOrigin = Literal["epoch", "zero"]
STAMP_ORIGINS: tuple[StampOrigin, ...] = ("epoch", "zero")
EPOCH_BASE_S = 1_704_067_200  # 2024-01-01T00:00:00Z
# Seeds are unbounded; ROS 2 stamps hold the seconds in an int32 (up to 2038-01-19). Seeds
# wrap after 1e8 s (3.2 years): every origin lies in 2024-2027, a day-long run included.
_SEED_PERIOD_S = 100_000_000


def stamp_origin_ns(origin: StampOrigin, seed: int) -> int:
    """The stamp [ns] of the trace's t = 0 in a bag.

    ``zero``: 0 (stamps are the trace's time; ROS reads a zero stamp as unset). ``epoch``:
    2024-01-01T00:00:00Z plus ``seed mod 1e8`` seconds: a fixed date, never the wall clock,
    so that one run always gives the same bag bytes, and runs of different seeds (up to
    1e8) different dates.

    Raises
    ------
    ConfigError
        An unknown ``origin`` (named as ``--stamp-origin``).
    """
    if origin == "zero":
        return 0
    if origin != "epoch":
        raise ConfigError(f"--stamp-origin {origin!r}: use one of {', '.join(STAMP_ORIGINS)}")
    return (EPOCH_BASE_S + int(seed) % _SEED_PERIOD_S) * 1_000_000_000


def sonar_frame(i: int) -> str:
    """The frame of transducer ``i`` (0-based, the order of the robot file)."""
    return f"sonar_{i}"


def range_topic(i: int) -> str:
    """RosAria's per-transducer range topic."""
    return f"/RosAria/sonar_range/{i}"
