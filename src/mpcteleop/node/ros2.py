"""The ROS 2 adapter over Cyclone DDS: not in this build yet.

The transport-free core (:mod:`.core`), its loop (:mod:`.loop`) and the simulator
(:mod:`.robot_sim`) are what it will wrap, as :mod:`.ros1` does over rospy; until then
``--transport ros2`` is refused with a message (exit 2), never a traceback.
"""

from __future__ import annotations

import threading

from ..errors import ConfigError
from ..params import SystemParams
from .core import NodeCore
from .robot_sim import RobotSim

__all__ = ["dds", "run_node", "run_robot_sim"]


def dds() -> None:
    """Refuse: the ROS 2 transport is not built yet.

    Raises
    ------
    ConfigError
        Always, naming the option and the transport that works.
    """
    raise ConfigError("--transport ros2: not available in this build yet; use --transport ros1")


def run_node(core: NodeCore, remaps: list[str], stop: threading.Event) -> None:
    """See :func:`dds`."""
    dds()


def run_robot_sim(
    sim: RobotSim, params: SystemParams, laser: bool, remaps: list[str], stop: threading.Event
) -> None:
    """See :func:`dds`."""
    dds()
