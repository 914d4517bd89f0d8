"""Planar frame changes between ``odom`` (world) and ``base_link`` (robot)."""

from __future__ import annotations

import math

import numpy as np

from ..geometry import FloatArray, world_to_robot

__all__ = ["to_base", "to_world", "yaw_of"]


def to_base(pose: FloatArray, xy_world: FloatArray) -> FloatArray:
    """(P, 2) world points [m] in the frame of a robot at ``pose`` (3,)."""
    x, y, th = (float(v) for v in pose[:3])
    d = np.asarray(xy_world, dtype=float).reshape(-1, 2) - (x, y)
    return np.column_stack(world_to_robot(math.cos(th), math.sin(th), d[:, 0], d[:, 1]))


def to_world(pose: FloatArray, xy_base: FloatArray) -> FloatArray:
    """(P, 2) points [m] in the frame of a robot at ``pose`` (3,), in the world frame."""
    x, y, th = (float(v) for v in pose[:3])
    c, s = math.cos(th), math.sin(th)
    p = np.asarray(xy_base, dtype=float).reshape(-1, 2)
    # robot_to_world of geometry, inlined: the position is added before the -s term
    return np.column_stack((x + c * p[:, 0] - s * p[:, 1], y + s * p[:, 0] + c * p[:, 1]))


def yaw_of(qz: float, qw: float, qx: float = 0.0, qy: float = 0.0) -> float:
    """The heading [rad] of a quaternion (rotation about z; tilt is ignored)."""
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
