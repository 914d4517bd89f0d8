"""Planar geometry kernels: poses, point-segment distances, ray casting, swept-circle contact.

Pure functions on arrays, SI units. Segments are ``(M, 4)`` arrays of ``x1, y1, x2, y2`` [m]
in the world frame; points are ``(N, 2)``. Angles are counter-clockwise [rad] (REP 103).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._jit import jit

__all__ = [
    "FloatArray",
    "point_segment_distance",
    "point_segment_distance2_xy",
    "point_segment_distance_thesis",
    "ray_cast",
    "segment_parameter",
    "segments_near",
    "smooth_step",
    "swept_circle_fraction",
    "wrap_angle",
]

FloatArray = NDArray[np.floating[Any]]

_DEGENERATE_M2 = 1e-18  # squared length under which a segment is a point


def wrap_angle(angle: float | FloatArray) -> FloatArray:
    """Wrap angles to [-pi, pi) [rad]."""
    return np.asarray((np.asarray(angle) + math.pi) % (2.0 * math.pi) - math.pi, dtype=float)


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
    ex = s[:, 0] - s[:, 2]
    ey = s[:, 1] - s[:, 3]
    length2 = ex * ex + ey * ey
    dx = p[:, 0:1] - s[None, :, 2]
    dy = p[:, 1:2] - s[None, :, 3]
    safe = np.where(length2 > _DEGENERATE_M2, length2, 1.0)
    r = (dx * ex + dy * ey) / safe
    return np.where(length2 > _DEGENERATE_M2, r, 0.0)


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
    r = np.clip(segment_parameter(p, s), 0.0, 1.0)
    # Closest point r P1 + (1 - r) P2 of (5.12).
    cx = s[None, :, 2] + r * (s[None, :, 0] - s[None, :, 2])
    cy = s[None, :, 3] + r * (s[None, :, 1] - s[None, :, 3])
    return np.asarray(np.hypot(p[:, 0:1] - cx, p[:, 1:2] - cy))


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
    ex, ey = seg[0] - seg[2], seg[1] - seg[3]
    length2 = ex * ex + ey * ey
    r = 0.0
    if length2 > _DEGENERATE_M2:
        r = min(1.0, max(0.0, ((px - seg[2]) * ex + (py - seg[3]) * ey) / length2))
    cx, cy = px - (seg[2] + r * ex), py - (seg[3] + r * ey)
    return float(cx * cx + cy * cy)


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
