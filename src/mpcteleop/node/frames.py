"""Planar transforms between the frames of the node's sensors (TF, or static in the params).

Each transform places a ``child`` frame in its ``parent`` at (x, y, yaw); a sensor's frame
is resolved to the robot's ``base_frame`` by walking up the tree. The robot's own pose in
the odometry frame comes from odometry, never from TF, so a transform whose child is the
robot frame is not stored (``odom -> base_link`` on ``/tf`` says what odometry says).
A point in the odometry frame itself needs no transform.
"""

from __future__ import annotations

import math

import numpy as np

from ..geometry import FloatArray

__all__ = ["FrameTree", "compose"]

_MAX_DEPTH = 32  # a longer chain is a loop in the tree


def compose(
    a: tuple[float, float, float], b: tuple[float, float, float]
) -> tuple[float, float, float]:
    """The pose ``b`` given in frame ``a``, in ``a``'s parent: ``a * b`` (SE(2))."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return (a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], a[2] + b[2])


class FrameTree:
    """The sensors' frames relative to ``base_frame``.

    Parameters
    ----------
    base_frame : the robot frame every sensor is resolved to
    """

    def __init__(self, base_frame: str) -> None:
        self.base = base_frame
        self._parent: dict[str, tuple[str, tuple[float, float, float]]] = {}

    def set(self, parent: str, child: str, pose: tuple[float, float, float]) -> None:
        """Place ``child`` in ``parent`` at ``pose`` (x [m], y [m], yaw [rad])."""
        if child == self.base:
            return  # the robot's pose is odometry's
        self._parent[child] = (parent, pose)

    def in_base(self, frame: str) -> tuple[float, float, float] | None:
        """The pose of ``frame`` in the base frame, or None when it does not reach it."""
        pose = (0.0, 0.0, 0.0)
        for _ in range(_MAX_DEPTH):
            if frame == self.base:
                return pose
            link = self._parent.get(frame)
            if link is None:
                return None
            frame, step = link
            pose = compose(step, pose)
        return None

    @staticmethod
    def apply(pose: tuple[float, float, float], xy: FloatArray) -> FloatArray:
        """(P, 2) points [m] in a frame at ``pose`` (3,), in that frame's parent."""
        c, s = math.cos(pose[2]), math.sin(pose[2])
        p = np.asarray(xy, dtype=float).reshape(-1, 2)
        return np.column_stack(
            (pose[0] + c * p[:, 0] - s * p[:, 1], pose[1] + s * p[:, 0] + c * p[:, 1])
        )
