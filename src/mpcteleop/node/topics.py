"""The node's and the robot simulator's topic names (before remapping) and their types.

Inputs and outputs follow RosAria and the project's bags (:mod:`mpcteleop.ros.topics`):
the node reads the joystick on ``cmd_vel_teleop`` (relative: a namespace or a remap moves
it) and commands ``/RosAria/cmd_vel``. The simulator's contact events go on
``/robot_sim/contact`` (std_msgs/String, JSON ``{"t_s", "pose", "contacts"}``, latched);
``/robot_sim/sonar_enabled`` (std_msgs/Bool) silences the ring (false) or restores it, a
fault at run time for testing the node's guards.
"""

from __future__ import annotations

__all__ = ["INPUTS", "OUTPUTS", "SIM_TOPICS", "STATUS_LEVEL"]

INPUTS: dict[str, str] = {
    "teleop": "cmd_vel_teleop",  # geometry_msgs/Twist: the operator's joystick
    "wrench": "/haptic/operator_wrench",  # geometry_msgs/WrenchStamped: the hand force
    "odom": "/RosAria/pose",  # nav_msgs/Odometry
    "scan": "/scan",  # sensor_msgs/LaserScan
    "sonar": "/RosAria/sonar",  # sensor_msgs/PointCloud: the ring, one point a transducer
    "cloud": "/cloud",  # sensor_msgs/PointCloud2
    "range": "/range",  # sensor_msgs/Range
    "tf": "/tf",  # tf2_msgs/TFMessage
    "tf_static": "/tf_static",
}
OUTPUTS: dict[str, str] = {
    "cmd_vel": "/RosAria/cmd_vel",  # geometry_msgs/Twist
    "felt": "/haptic/felt_wrench",  # geometry_msgs/WrenchStamped [N, N, N m]
    "path": "/mpc/predicted_path",  # nav_msgs/Path
    "obstacles": "/mpc/obstacles",  # visualization_msgs/MarkerArray
    "status": "/mpc/status",  # diagnostic_msgs/DiagnosticArray, one per solve
    "diagnostics": "/diagnostics",  # diagnostic_msgs/DiagnosticArray, 1 Hz: the counters
}
SIM_TOPICS: dict[str, str] = {
    "cmd_vel": "/RosAria/cmd_vel",
    "pose": "/RosAria/pose",
    "sonar": "/RosAria/sonar",
    "scan": "/scan",
    "tf": "/tf",
    "tf_static": "/tf_static",
    "contact": "/robot_sim/contact",
    "sonar_enabled": "/robot_sim/sonar_enabled",  # std_msgs/Bool: false silences the ring
}
# /mpc/status levels as the exported bags': OK, WARN where a fallback acted, ERROR
STATUS_LEVEL: dict[int, int] = {0: 0, 1: 0, 2: 1, 3: 1, 4: 1, 5: 2}
