"""The topics of an exported run: names as RosAria publishes them, standard types, frames.

Frames follow REP 103/105: ``odom`` is the world (the odometry origin), ``base_link`` the
robot, ``sonar_N`` transducer N (its x axis along the beam), from the sonar poses of the
parameters (the ARIA robot file's ``SonarUnit`` lines). Time is the trace's: a stamp is
``round(t / 1 ns)`` of the tick's ``t = n dt``.
"""

from __future__ import annotations

__all__ = [
    "BASE_FRAME",
    "HANDLE_FRAME",
    "LATCHED",
    "ODOM_FRAME",
    "POSE_RATE_HZ",
    "TOPICS",
    "range_topic",
    "sonar_frame",
]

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
    "/RosAria/cmd_vel": "geometry_msgs/msg/Twist",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/tf_static": "tf2_msgs/msg/TFMessage",
    "/haptic/operator_wrench": "geometry_msgs/msg/WrenchStamped",
    "/haptic/felt_wrench": "geometry_msgs/msg/WrenchStamped",
    "/haptic/handle_pose": "geometry_msgs/msg/PoseStamped",
    "/mpc/predicted_path": "nav_msgs/msg/Path",
    "/mpc/obstacles": "visualization_msgs/msg/MarkerArray",
    "/mpc/status": "diagnostic_msgs/msg/DiagnosticArray",
    "/map_walls": "visualization_msgs/msg/MarkerArray",
}
RANGE_TYPE = "sensor_msgs/msg/Range"
MANIFEST_TOPIC = "/mpcteleop/manifest"  # ROS 1 bags only: they have no metadata block
MANIFEST_TYPE = "std_msgs/msg/String"
MANIFEST_KEY = "mpcteleop.manifest"  # the key in rosbag2's metadata custom_data

# Published once and kept for late subscribers (transient local / latched).
LATCHED = frozenset({"/tf_static", "/map_walls", MANIFEST_TOPIC})


def sonar_frame(i: int) -> str:
    """The frame of transducer ``i`` (0-based, the order of the robot file)."""
    return f"sonar_{i}"


def range_topic(i: int) -> str:
    """RosAria's per-transducer range topic."""
    return f"/RosAria/sonar_range/{i}"
