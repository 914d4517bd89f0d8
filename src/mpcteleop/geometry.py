"""Planar geometry kernels: poses, point-segment distances, ray casting, swept-circle contact.

Pure functions on arrays, SI units. Segments are ``(M, 4)`` arrays of ``x1, y1, x2, y2`` [m]
in the world frame; points are ``(N, 2)``. Angles are counter-clockwise [rad] (REP 103).

The clamped projection of a point on a segment lives here once: compiled for scalar
kernels (:func:`segment_projection_xy`) and vectorised for numpy callers
(:func:`segment_projection`), with the same arithmetic. So does the change between the world
frame and the frame of a robot at heading theta (:func:`world_to_robot`,
:func:`robot_to_world`).
"""

from __future__ import annotations

import math
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from ._jit import jit, jitable

__all__ = [
    "FloatArray",
    "circle_overlaps",
    "point_segment_distance",
    "point_segment_distance2_xy",
    "point_segment_distance_thesis",
    "ray_cast",
    "robot_to_world",
    "segment_parameter",
    "segment_projection",
    "segment_projection_xy",
    "segments_near",
    "smooth_step",
    "split_point_rows",
    "swept_circle_fraction",
    "world_to_robot",
    "wrap_angle",
]

FloatArray = NDArray[np.floating[Any]]
_V = TypeVar("_V", float, FloatArray)  # a scalar, or an array of them

_DEGENERATE_M2 = 1e-18  # squared length under which a segment is a point


def split_point_rows(segments: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Segments (S, 4) split into the zero-length ones, as points (P, 2), and the rest (Q, 4).

    The segment constraint (5.18) treats a zero-length segment as a point (E10), so an
    obstacle model may hand points out as segments; a drawing shows them as points.
    """
    s = np.asarray(segments, dtype=float).reshape(-1, 4)
    point = (s[:, 0] - s[:, 2]) ** 2 + (s[:, 1] - s[:, 3]) ** 2 <= _DEGENERATE_M2
    return s[point, :2], s[~point]


def wrap_angle(angle: float | FloatArray) -> FloatArray:
    """Wrap angles to [-pi, pi) [rad]."""
    return np.asarray((np.asarray(angle) + math.pi) % (2.0 * math.pi) - math.pi, dtype=float)


@jitable
def world_to_robot(c: float | _V, s: float | _V, x: _V, y: _V) -> tuple[_V, _V]:
    """A world-frame vector (x, y) in the frame of a robot at heading theta: ``R(theta)^T (x, y)``.

    c, s : cos theta, sin theta; floats or arrays that broadcast with x, y (also in kernels).
    """
    return c * x + s * y, -s * x + c * y


@jitable
def robot_to_world(c: float | _V, s: float | _V, x: _V, y: _V) -> tuple[_V, _V]:
    """A robot-frame vector (x, y) of a robot at heading theta in the world frame:
    ``R(theta) (x, y)``; c, s as in :func:`world_to_robot`."""
    return c * x - s * y, s * x + c * y


def _projection_terms(
    points: FloatArray, ends_1: FloatArray, ends_2: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
    """r of (5.12) (E10; 0 on a zero-length segment), ``p - P2`` and ``P1 - P2`` by component.

    points, ends_1 (P1), ends_2 (P2) : arrays (..., 2) [m] that broadcast.
    """
    p, a, b = (np.asarray(v, dtype=float) for v in (points, ends_1, ends_2))
    ex, ey = a[..., 0] - b[..., 0], a[..., 1] - b[..., 1]
    dx, dy = p[..., 0] - b[..., 0], p[..., 1] - b[..., 1]
    length2 = ex * ex + ey * ey
    ok = length2 > _DEGENERATE_M2
    r = np.where(ok, (dx * ex + dy * ey) / np.where(ok, length2, 1.0), 0.0)
    return r, dx, dy, ex, ey


def segment_parameter(points: FloatArray, segments: FloatArray) -> FloatArray:
    """Projection parameter r of each point on each segment's line, (5.12); see E10.

    Implements the dot-product form ``r = ((P - P2) . (P1 - P2)) / |P1 - P2|^2`` of
    Appendix A, which holds for vertical and horizontal segments alike (E10): r = 1 at P1,
    r = 0 at P2. A zero-length segment gives r = 0 (the point P2).

    Parameters
    ----------
    points : (N, 2) [m]
    segments : (M, 4) [m], rows ``x1, y1, x2, y2``

    Returns
    -------
    (N, M) array of r [-].
    """
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    s = np.asarray(segments, dtype=float).reshape(-1, 4)
    return _projection_terms(p[:, None, :], s[None, :, 0:2], s[None, :, 2:4])[0]


def segment_projection(
    points: FloatArray, ends_1: FloatArray, ends_2: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Clamped projection of points on segments, (5.12) with r clamped to [0, 1]; E10.

    The vectorised :func:`segment_projection_xy`, with the same arithmetic (the same bits for
    finite input; a NaN r stays NaN here, the kernel clamps it to 0): the closest point
    of segment P1 P2 to p is ``P2 + r (P1 - P2)``, and ``(ox, oy) = (p - P2) - r (P1 - P2)``
    the offset from it to p, whose norm is the distance (5.13)-(5.16).

    Parameters
    ----------
    points, ends_1 (P1), ends_2 (P2) : arrays (..., 2) [m] that broadcast to one shape S

    Returns
    -------
    r, ox, oy : arrays of shape S [-, m, m]
    """
    r, dx, dy, ex, ey = _projection_terms(points, ends_1, ends_2)
    r = np.clip(r, 0.0, 1.0)
    return r, dx - r * ex, dy - r * ey


@jit
def segment_projection_xy(
    px: float, py: float, x1: float, y1: float, x2: float, y2: float
) -> tuple[float, float, float]:
    """Clamped projection of the point p on the segment P1 P2, (5.12) with r clamped to [0, 1].

    ``r = ((p - P2) . (P1 - P2)) / |P1 - P2|^2`` (E10: r = 1 at P1, r = 0 at P2, and 0 on a
    zero-length segment); the closest point is ``P2 + r (P1 - P2)``. The compiled scalar form
    of :func:`segment_projection`, for kernels.

    Returns
    -------
    r [-]; ox, oy : ``(p - P2) - r (P1 - P2)``, the offset from the closest point to p [m],
    whose norm is the distance (5.13)-(5.16)
    """
    ex, ey = x1 - x2, y1 - y2
    dx, dy = px - x2, py - y2
    length2 = ex * ex + ey * ey
    r = 0.0
    if length2 > _DEGENERATE_M2:
        r = min(1.0, max(0.0, (dx * ex + dy * ey) / length2))
    return r, dx - r * ex, dy - r * ey


def point_segment_distance(points: FloatArray, segments: FloatArray) -> FloatArray:
    """Exact Euclidean distance from points to segments, (5.13)-(5.16) with r clamped to [0, 1].

    This is the project's default collision distance (E17): continuously differentiable
    wherever it is positive. Degenerate segments are treated as points (E10).

    Parameters
    ----------
    points : (N, 2) [m]
    segments : (M, 4) [m]

    Returns
    -------
    (N, M) array of distances [m].
    """
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    s = np.asarray(segments, dtype=float).reshape(-1, 4)
    _, ox, oy = segment_projection(p[:, None, :], s[None, :, 0:2], s[None, :, 2:4])
    return np.asarray(np.hypot(ox, oy))


def smooth_step(r: FloatArray, sharpness: float = 100.0) -> FloatArray:
    """Smooth step of (5.19): ``u(r) = 0.5 + atan(sharpness * r) / pi``."""
    return np.asarray(0.5 + np.arctan(sharpness * np.asarray(r)) / math.pi)


def point_segment_distance_thesis(
    points: FloatArray, segments: FloatArray, sharpness: float = 100.0
) -> FloatArray:
    """The thesis's smoothed point-segment distance, (5.14)-(5.17) blended by (5.19).

    ``d = d1 u(r - 1) + d2 u(-r) + dn (u(r) - u(r - 1))`` with P1 = LE, P2 = RE, and the line
    coefficients of (5.17) (E9). Not conservative on long walls (E17): kept as the selectable
    ``thesis`` option of the segment constraint.

    Returns
    -------
    (N, M) array [m].
    """
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    s = np.asarray(segments, dtype=float).reshape(-1, 4)
    r = segment_parameter(p, s)
    d1 = np.hypot(p[:, 0:1] - s[None, :, 0], p[:, 1:2] - s[None, :, 1])
    d2 = np.hypot(p[:, 0:1] - s[None, :, 2], p[:, 1:2] - s[None, :, 3])
    a = s[:, 1] - s[:, 3]  # LE_y - RE_y
    b = s[:, 2] - s[:, 0]  # RE_x - LE_x
    c = s[:, 3] * s[:, 0] - s[:, 1] * s[:, 2]  # RE_y LE_x - LE_y RE_x
    norm = np.hypot(a, b)
    dn = np.abs(a * p[:, 0:1] + b * p[:, 1:2] + c) / np.where(norm > 0, norm, 1.0)
    dn = np.where(norm > 0, dn, d1)
    u = smooth_step
    return np.asarray(
        d1 * u(r - 1.0, sharpness)
        + d2 * u(-r, sharpness)
        + dn * (u(r, sharpness) - u(r - 1.0, sharpness))
    )


def ray_cast(
    origins: FloatArray, angles: FloatArray, segments: FloatArray, max_range: float
) -> tuple[FloatArray, FloatArray]:
    """First intersection of rays with segments.

    Parameters
    ----------
    origins : (R, 2) ray origins [m]
    angles : (R,) ray directions [rad], world frame
    segments : (M, 4) [m]
    max_range : ranges beyond are no hit [m]

    Returns
    -------
    ranges : (R,) distance to the first hit [m], ``inf`` where nothing is hit within range
    cos_incidence : (R,) |cos| of the angle between the ray and the hit wall's normal
        (1 = head-on), NaN where nothing is hit
    """
    o = np.asarray(origins, dtype=float).reshape(-1, 2)
    ang = np.asarray(angles, dtype=float).reshape(-1)
    s = np.asarray(segments, dtype=float).reshape(-1, 4)
    n_rays = o.shape[0]
    if s.shape[0] == 0:
        return np.full(n_rays, np.inf), np.full(n_rays, np.nan)
    dx = np.cos(ang)[:, None]
    dy = np.sin(ang)[:, None]
    ex = (s[:, 2] - s[:, 0])[None, :]
    ey = (s[:, 3] - s[:, 1])[None, :]
    wx = s[None, :, 0] - o[:, 0:1]
    wy = s[None, :, 1] - o[:, 1:2]
    denom = dx * ey - dy * ex  # cross(d, e)
    parallel = np.abs(denom) < 1e-12
    safe = np.where(parallel, 1.0, denom)
    t = (wx * ey - wy * ex) / safe  # distance along the ray
    u = (wx * dy - wy * dx) / safe  # parameter along the segment
    hit = (~parallel) & (t > 0.0) & (t <= max_range) & (u >= 0.0) & (u <= 1.0)
    t = np.where(hit, t, np.inf)
    best = np.argmin(t, axis=1)
    ranges = t[np.arange(n_rays), best]
    length = np.hypot(ex[0, best], ey[0, best])
    cos_inc = np.abs(dx[:, 0] * ey[0, best] - dy[:, 0] * ex[0, best]) / np.where(
        length > 0, length, 1.0
    )
    cos_inc = np.where(np.isfinite(ranges), cos_inc, np.nan)
    return np.asarray(ranges), np.asarray(cos_inc)


def segments_near(segments: FloatArray, centre: FloatArray, reach: float) -> FloatArray:
    """Segments whose closest point lies within ``reach`` of ``centre`` [m]: (K, 4)."""
    s = np.asarray(segments, dtype=float).reshape(-1, 4)
    if s.shape[0] == 0:
        return s
    d = point_segment_distance(np.asarray(centre, dtype=float).reshape(1, 2), s)[0]
    return np.asarray(s[d <= reach])


@jit
def point_segment_distance2_xy(px: float, py: float, seg: FloatArray) -> float:
    """Squared exact distance from one point to one segment, (5.13) with E10's r clamped
    to [0, 1] [m^2]; the compiled scalar form of :func:`point_segment_distance`."""
    _, ox, oy = segment_projection_xy(px, py, seg[0], seg[1], seg[2], seg[3])
    return float(ox * ox + oy * oy)


@jit
def _first_touch(
    cx: float, cy: float, dx: float, dy: float, radius: float, seg: FloatArray
) -> float:
    """Smallest s in [0, 1] at which a circle moving by s (dx, dy) touches a segment; 2 if never.

    The circle touches the segment's interior when its centre's distance to the line is
    ``radius`` with the foot inside the segment, or an end point when the centre is
    ``radius`` from it (a quadratic in s). The circle starts clear of the segment.
    """
    best = 2.0
    for k in range(2):  # end-point caps
        qx, qy = cx - seg[2 * k], cy - seg[2 * k + 1]
        a = dx * dx + dy * dy
        b = 2.0 * (qx * dx + qy * dy)
        c = qx * qx + qy * qy - radius * radius
        disc = b * b - 4.0 * a * c
        if a > 0.0 and disc >= 0.0:
            s = (-b - math.sqrt(disc)) / (2.0 * a)
            if 0.0 <= s <= 1.0:
                best = min(best, s)
    ex, ey = seg[2] - seg[0], seg[3] - seg[1]
    length = math.hypot(ex, ey)
    if length > 1e-9:  # the flat side
        nx, ny = -ey / length, ex / length
        h0 = nx * (cx - seg[0]) + ny * (cy - seg[1])
        hd = nx * dx + ny * dy
        if abs(h0) >= radius and h0 * hd < 0.0:
            s = (abs(h0) - radius) / abs(hd)
            if s <= 1.0:
                fx, fy = cx + s * dx - seg[0], cy + s * dy - seg[1]
                along = (fx * ex + fy * ey) / (length * length)
                if 0.0 <= along <= 1.0:
                    best = min(best, s)
    return best


@jit
def swept_circle_fraction(
    centre: FloatArray, step: FloatArray, radius: float, segments: FloatArray
) -> float:
    """Largest fraction s in [0, 1] of a straight move of a circle that penetrates no segment.

    Exact first contact (see :func:`_first_touch`). A circle already touching a segment
    (closer than ``radius`` plus a rounding tolerance) may move only if the move takes it no
    closer to that segment; then s is 1 or 0 for that segment.

    Parameters
    ----------
    centre : (2,) [m]
    step : (2,) the full move [m]
    radius : [m]
    segments : (M, 4) [m]

    Returns
    -------
    s in [0, 1].
    """
    cx, cy, dx, dy = centre[0], centre[1], step[0], step[1]
    reach = radius + math.hypot(dx, dy)
    best = 1.0
    for j in range(segments.shape[0]):
        seg = segments[j]
        d0 = math.sqrt(point_segment_distance2_xy(cx, cy, seg))
        if d0 > reach:
            continue
        if d0 <= radius + 1e-12:
            if math.sqrt(point_segment_distance2_xy(cx + dx, cy + dy, seg)) < d0:
                return 0.0
            continue
        best = min(best, _first_touch(cx, cy, dx, dy, radius, seg))
    return best


@jit
def circle_overlaps(centre: FloatArray, radius: float, segments: FloatArray) -> bool:
    """Whether a circle overlaps a segment: the centre (2,) [m] is nearer than ``radius``
    [m] to one of ``segments`` (M, 4) [m] (the exact distance of (5.13), E10)."""
    r2 = radius * radius
    for j in range(segments.shape[0]):
        if point_segment_distance2_xy(centre[0], centre[1], segments[j]) < r2:
            return True
    return False
