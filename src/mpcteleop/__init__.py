"""mpcteleop: model-predictive collision avoidance for teleoperated mobile robots.

A faithful simulation of the thesis "Model-predictive Collision Avoidance in Teleoperation of
Mobile Robots" (Salmanipour & Sirouspour, 2013): a human drives a P3-DX through a planar
haptic device under the Malysz-Sirouspour mixed teleoperation framework, and an MPC adds the
smallest corrective command that keeps the robot clear of obstacles seen by its sonars.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("mpcteleop")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
