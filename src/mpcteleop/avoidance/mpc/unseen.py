"""No data, no go: virtual obstacles over the sector no sonar looks at (E21).

The P3-DX's eight sonars face forward (headings -90 to +90 degrees, Fig. 4.3): the sector
behind them is never sensed, and under position teleoperation (3.8) an operator whose robot
was turned away from the path drives it backward into it. The ``occupied`` policy of
:class:`~mpcteleop.params.MpcParams` treats that sector as an obstacle: an arc about the
robot's centre at the solve instant, fixed in the world for the horizon, at a distance
``radius + margin`` from the centre. A plan can then turn in place (the footprint is a
circle about the rotation centre) and move anywhere the sonars look, but back into unseen
space by at most ``margin``. E30: the assistance keeps the arc's centre where the robot
backed away from until the robot is level with it again
(:meth:`~.assistance.MpcAssistance.rear_centre`); an arc centred on each solve's pose
would allow a margin per solve, no bound at all at a 50 Hz re-solve.

The arc is given as points (for the point constraint (4.18)) or as chords (for the segment
constraint (5.18)); chords are pushed out so that their nearest points, their midpoints,
keep the same distance.
"""

from __future__ import annotations

import math

import numpy as np

from ..._jit import jit
from ...geometry import FloatArray

__all__ = ["field_of_view_half_rad", "place", "unseen_obstacles", "unseen_template"]

_POINT_SPACING_M = 0.04  # along the arc: a circle of radius r cannot slip between points
_CHORD_RAD = math.radians(20.0)  # angle each chord spans about the centre


def field_of_view_half_rad(units: FloatArray, beam_width_rad: float) -> float:
    """Half-angle of the sonar ring's field of view about the heading [rad].

    ``units`` (N, 3) transducer x, y [m], heading [rad] in the robot frame; the view spans
    every heading ± half the beam width. The ring is assumed symmetric about the heading.
    """
    headings = np.abs(np.asarray(units, dtype=float).reshape(-1, 3)[:, 2])
    return float(min(math.pi, headings.max() + 0.5 * beam_width_rad))


def unseen_obstacles(
    pose: FloatArray, kind: str, distance_m: float, fov_half_rad: float
) -> FloatArray:
    """Virtual obstacles over the unseen sector behind ``pose``, for (4.18) / (5.18); E21.

    Parameters
    ----------
    pose : (3,) robot x [m], y [m], theta [rad] at the solve instant
    kind : 'points' -> (P, 2) points on the arc; 'segments' -> (S, 4) chords x1, y1, x2, y2
    distance_m : least distance of the obstacles from the centre (radius + margin) [m]
    fov_half_rad : half-angle of the seen sector [rad]; pi (everything seen) gives none

    Returns
    -------
    The obstacles in the world frame; empty when nothing is unseen.
    """
    return place(unseen_template(kind, distance_m, fov_half_rad), pose)


def unseen_template(kind: str, distance_m: float, fov_half_rad: float) -> FloatArray:
    """The obstacles of :func:`unseen_obstacles` for a robot at the origin facing +x.

    The shape depends only on the parameters, so an assistance builds it once and
    :func:`place` moves it to each solve's pose.
    """
    span = 2.0 * (math.pi - fov_half_rad)
    if span <= 1e-9:
        return np.zeros((0, 2 if kind == "points" else 4))
    start = fov_half_rad  # the sector runs counter-clockwise from the view's left edge
    if kind == "points":
        n = max(2, math.ceil(span * distance_m / _POINT_SPACING_M) + 1)
        a = start + np.linspace(0.0, span, n)
        return np.column_stack([distance_m * np.cos(a), distance_m * np.sin(a)])
    n = max(1, math.ceil(span / _CHORD_RAD))
    half = 0.5 * span / n
    rho = distance_m / math.cos(half)  # the chord's midpoint keeps distance_m
    a = start + np.linspace(0.0, span, n + 1)
    ends = np.column_stack([rho * np.cos(a), rho * np.sin(a)])
    return np.hstack([ends[:-1], ends[1:]])


def place(template: FloatArray, pose: FloatArray) -> FloatArray:
    """Robot-frame points (P, 2) or segments (S, 4) moved to ``pose`` (3,) [m, m, rad]."""
    c, s = math.cos(float(pose[2])), math.sin(float(pose[2]))
    t = np.ascontiguousarray(template, dtype=float)
    out = np.empty_like(t)
    _place_kernel(t.reshape(-1, 2), float(pose[0]), float(pose[1]), c, s, out.reshape(-1, 2))
    return out


@jit
def _place_kernel(
    xy: FloatArray, x: float, y: float, c: float, s: float, out: FloatArray
) -> None:  # fmt: skip
    """``out = (x, y) + R(theta) xy`` row by row [m]: the unseen arc (E21) moved to the pose
    (robot_to_world with the position added first, so that the rounding is place's)."""
    for r in range(xy.shape[0]):
        out[r, 0] = x + c * xy[r, 0] - s * xy[r, 1]
        out[r, 1] = y + s * xy[r, 0] + c * xy[r, 1]
