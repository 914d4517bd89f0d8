"""Field-level conversions both adapters share (no ROS imports): planar quaternions and
the x, y of a PointCloud2's packed bytes."""

from __future__ import annotations

import math

import numpy as np

from ..geometry import FloatArray
from ..ros.frames import yaw_of

__all__ = ["FLOAT32", "FLOAT64", "cloud2_xy", "yaw_of", "yaw_quaternion"]

FLOAT32, FLOAT64 = 7, 8  # sensor_msgs/PointField datatypes


def yaw_quaternion(theta_rad: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of the rotation by ``theta_rad`` about z."""
    return (0.0, 0.0, math.sin(0.5 * theta_rad), math.cos(0.5 * theta_rad))


def cloud2_xy(
    data: bytes, n_points: int, point_step: int, fields: dict[str, tuple[int, int]], big: bool
) -> FloatArray | str:
    """(P, 2) x, y [m] of a PointCloud2's ``data``, or why they cannot be read.

    ``fields`` maps a field name to (offset [bytes], datatype); x and y must be FLOAT32 or
    FLOAT64 and lie inside the point.
    """
    cols = []
    for name in ("x", "y"):
        if name not in fields:
            return f"no field {name!r}"
        offset, kind = fields[name]
        size = {FLOAT32: 4, FLOAT64: 8}.get(kind)
        if size is None:
            return f"field {name!r} of datatype {kind} (FLOAT32 or FLOAT64 expected)"
        if offset < 0 or offset + size > point_step:
            return f"field {name!r} at offset {offset} outside a {point_step}-byte point"
        cols.append((offset, np.dtype(f"{'>' if big else '<'}f{size}")))
    if n_points < 0 or point_step <= 0 or len(data) < n_points * point_step:
        return f"{len(data)} bytes for {n_points} points of {point_step} bytes"
    buf = np.frombuffer(data, dtype=np.uint8, count=n_points * point_step)
    rows = buf.reshape(n_points, point_step)
    out = np.empty((n_points, 2))
    for j, (offset, dt) in enumerate(cols):
        raw = np.ascontiguousarray(rows[:, offset : offset + dt.itemsize])
        out[:, j] = raw.view(dt).reshape(-1)
    return out
