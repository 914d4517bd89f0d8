"""Planar geometry kernels: poses, point-segment distances, ray casting, swept-circle contact.

Pure functions on arrays, SI units. Segments are ``(M, 4)`` arrays of ``x1, y1, x2, y2`` [m]
in the world frame; points are ``(N, 2)``. Angles are counter-clockwise [rad] (REP 103).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "FloatArray",
    "path_segment_distance",
    "point_segment_distance",
    "point_segment_distance_thesis",
    "ray_cast",
    "segment_parameter",
    "segments_near",
    "smooth_step",
    "swept_circle_fraction",
    "wrap_angle",
]

FloatArray = NDArray[np.float64]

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


def path_segment_distance(start: FloatArray, end: FloatArray, segments: FloatArray) -> FloatArray:
    """Distance from the straight path ``start -> end`` to each segment: (M,) [m].

    The distance between two non-crossing planar segments is the least of the four
    end-point-to-segment distances; crossing segments are at distance 0.
    """
    s = np.asarray(segments, dtype=float).reshape(-1, 4)
    a = np.asarray(start, dtype=float)
    b = np.asarray(end, dtype=float)
    path = np.array([[a[0], a[1], b[0], b[1]]])
    d_ends = point_segment_distance(np.stack([a, b]), s).min(axis=0)
    d_walls = np.minimum(
        point_segment_distance(s[:, 0:2], path)[:, 0], point_segment_distance(s[:, 2:4], path)[:, 0]
    )

    # Proper crossing: the end points of each lie on opposite sides of the other.
    def side(
        px: FloatArray,
        py: FloatArray,
        qx: float | FloatArray,
        qy: float | FloatArray,
        rx: float | FloatArray,
        ry: float | FloatArray,
    ) -> FloatArray:
        return np.asarray((rx - qx) * (py - qy) - (ry - qy) * (px - qx))

    s1 = side(s[:, 0], s[:, 1], a[0], a[1], b[0], b[1])
    s2 = side(s[:, 2], s[:, 3], a[0], a[1], b[0], b[1])
    s3 = side(np.array([a[0]]), np.array([a[1]]), s[:, 0], s[:, 1], s[:, 2], s[:, 3])
    s4 = side(np.array([b[0]]), np.array([b[1]]), s[:, 0], s[:, 1], s[:, 2], s[:, 3])
    crossing = (s1 * s2 < 0) & (s3 * s4 < 0)
    return np.where(crossing, 0.0, np.minimum(d_ends, d_walls))


def swept_circle_fraction(
    centre: FloatArray, step: FloatArray, radius: float, segments: FloatArray, iterations: int = 40
) -> float:
    """Largest fraction s in [0, 1] of a straight move of a circle that penetrates no segment.

    The circle may go as far as the first point where its centre comes within ``radius`` of
    a segment: ``min over [0, s]`` of that distance is the distance from the partial path to
    the segment, monotone in s, so bisection finds the first contact. A circle already
    closer than ``radius`` to a segment (it stopped there by rounding) may move only if the
    move takes it no closer to that segment.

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
    s = np.asarray(segments, dtype=float).reshape(-1, 4)
    if s.shape[0] == 0:
        return 1.0
    c = np.asarray(centre, dtype=float)
    dv = np.asarray(step, dtype=float)
    d_start = point_segment_distance(c[None, :], s)[0]
    touching = d_start < radius
    if np.any(touching):
        d_end = point_segment_distance((c + dv)[None, :], s)[0]
        if np.any(touching & (d_end < d_start)):
            return 0.0
        s = s[~touching]
        if s.shape[0] == 0:
            return 1.0
    if path_segment_distance(c, c + dv, s).min() >= radius:
        return 1.0
    lo, hi = 0.0, 1.0
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        if path_segment_distance(c, c + mid * dv, s).min() >= radius:
            lo = mid
        else:
            hi = mid
    return lo
