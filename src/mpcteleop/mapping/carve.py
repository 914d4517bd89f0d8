"""Free-space carving: a sonar beam that echoes at range R has seen no wall nearer (E25).

A stored segment never leaves the stack (Table 5.3), so a phantom one, a chord across a
doorway or a wall end smeared past a convex corner by the beam's width, blocks the MPC for
the rest of the run. Sonar occupancy mapping answers this with negative evidence (Moravec
and Elfes, 1985): the cone of a beam up to its echo is free. Here that evidence carves the
segments the MPC is handed, not the stack itself.

What counts as evidence, conservatively:

- only beams that returned an echo: a beam without one may have been a dropout, and must
  not open a hole in a real wall;
- only the inner cone of half-angle ``half_angle`` about the beam axis: the echo is the
  nearest reflector in the whole cone, so nothing in the inner cone reflects nearer than
  R; a narrow cone keeps the claim true for any spread of the echo within the beam;
- only nearer than ``R - range_tol``: range noise;
- only where the wall would have echoed: where the beam meets the segment's line within
  ``max_incidence`` of its normal (beyond, a real wall reflects the pulse away and stays
  silent, so silence says nothing). For a point at distance rho from the beam origin on a
  line at distance h, ``cos(incidence) = h / rho``: the condition is a disc of radius
  ``h / cos(max_incidence)``.

On a segment ``a + t (b - a)``, t in [0, 1], each condition is an interval of t (two
half-planes for the cone, two discs), so the cleared part of a segment per beam is one
interval, and the kept part is what no beam cleared. Pieces shorter than
:data:`MIN_PIECE_M` are dropped: what is left between two cuts of a phantom.
"""

from __future__ import annotations

import math

import numpy as np

from ..geometry import FloatArray

__all__ = ["MIN_PIECE_M", "carve_segments", "cleared_intervals"]

MIN_PIECE_M = 0.05  # shorter remnants of a cut segment carry no wall worth keeping
_EPS = 1e-12


def _half_plane(c0: FloatArray, c1: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The interval of t where ``c0 + c1 t >= 0`` (as lo, hi; empty when lo > hi)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        root = -c0 / c1
    flat = np.abs(c1) < _EPS
    lo = np.where(flat, np.where(c0 >= 0.0, -np.inf, np.inf), np.where(c1 > 0.0, root, -np.inf))
    hi = np.where(flat, np.inf, np.where(c1 < 0.0, root, np.inf))
    return lo, hi


def _disc(
    w0: FloatArray, d: FloatArray, dd: FloatArray, radius: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """The interval of t where ``|w0 + t d| <= radius`` (empty when lo > hi)."""
    b = np.einsum("...i,...i->...", w0, d)
    c = np.einsum("...i,...i->...", w0, w0) - radius**2
    disc = b * b - dd * c
    root = np.sqrt(np.maximum(disc, 0.0))
    ok = (disc >= 0.0) & (radius > 0.0)
    lo = np.where(ok, (-b - root) / dd, np.inf)
    hi = np.where(ok, (-b + root) / dd, -np.inf)
    return lo, hi


def cleared_intervals(
    segments: FloatArray,
    origins: FloatArray,
    axes: FloatArray,
    ranges: FloatArray,
    half_angle_rad: float,
    max_incidence_rad: float,
    range_tol_m: float,
) -> tuple[FloatArray, FloatArray]:
    """Per segment and beam, the interval of t in [0, 1] the beam's echo clears; E25.

    Parameters
    ----------
    segments : (S, 4) x1, y1, x2, y2 [m]
    origins : (B, 2) where each beam starts [m] (the frame the echoes are placed in)
    axes : (B, 2) unit beam directions
    ranges : (B,) echo ranges [m] (finite: beams without an echo are no evidence)
    half_angle_rad : half-angle of the cone held free [rad]
    max_incidence_rad : incidence beyond which a wall would not have echoed [rad]
    range_tol_m : the part within this of the echo range is not cleared [m]

    Returns
    -------
    (lo, hi), each (S, B): the cleared interval, empty where ``lo >= hi``.
    """
    seg = np.asarray(segments, dtype=float).reshape(-1, 4)
    a, d = seg[:, None, :2], (seg[:, 2:] - seg[:, :2])[:, None, :]
    o, u = np.asarray(origins, float)[None], np.asarray(axes, float)[None]
    w0 = a - o  # (S, B, 2): segment start seen from each beam origin
    c, s = math.cos(half_angle_rad), math.sin(half_angle_rad)
    e_plus = np.stack([c * u[..., 0] - s * u[..., 1], s * u[..., 0] + c * u[..., 1]], -1)
    e_minus = np.stack([c * u[..., 0] + s * u[..., 1], -s * u[..., 0] + c * u[..., 1]], -1)

    def cross(p: FloatArray, q: FloatArray) -> FloatArray:
        return p[..., 0] * q[..., 1] - p[..., 1] * q[..., 0]

    # Inside the cone: counter-clockwise of its right edge, clockwise of its left edge.
    lo1, hi1 = _half_plane(cross(e_minus, w0), cross(e_minus, d))
    lo2, hi2 = _half_plane(cross(w0, e_plus), cross(d, e_plus))
    dd = np.maximum(np.einsum("...i,...i->...", d, d), _EPS)
    h = np.abs(cross(d, w0)) / np.sqrt(dd)  # distance from the beam origin to the line
    near = np.asarray(ranges, dtype=float)[None, :] - range_tol_m
    seen = h / max(math.cos(max_incidence_rad), _EPS)
    lo3, hi3 = _disc(w0, d, dd, np.minimum(near, seen))
    lo = np.maximum.reduce([lo1, lo2, lo3, np.zeros_like(lo1)])
    hi = np.minimum.reduce([hi1, hi2, hi3, np.ones_like(hi1)])
    return lo, hi


def carve_segments(
    segments: FloatArray,
    origins: FloatArray,
    axes: FloatArray,
    ranges: FloatArray,
    half_angle_rad: float,
    max_incidence_rad: float,
    range_tol_m: float,
) -> FloatArray:
    """The segments with every part the beams cleared removed (see the module notes); E25.

    Arguments as :func:`cleared_intervals`; beams with a non-finite range are ignored.
    Returns (S', 4): uncut segments as they were, cut ones as their pieces of at least
    :data:`MIN_PIECE_M`.
    """
    seg = np.asarray(segments, dtype=float).reshape(-1, 4)
    rng = np.asarray(ranges, dtype=float).reshape(-1)
    keep = np.isfinite(rng)
    if seg.shape[0] == 0 or not keep.any():
        return seg.copy()
    o = np.asarray(origins, float).reshape(-1, 2)[keep]
    # Only segments whose bounding box meets the beams' reach can be cut (the stack holds
    # the whole run's walls, the beams the last few seconds').
    reach = float(rng[keep].max())
    box_lo, box_hi = o.min(axis=0) - reach, o.max(axis=0) + reach
    near = np.all(
        (np.minimum(seg[:, :2], seg[:, 2:]) <= box_hi)
        & (np.maximum(seg[:, :2], seg[:, 2:]) >= box_lo),
        axis=1,
    )
    touched = np.zeros(seg.shape[0], dtype=bool)
    lo: FloatArray = np.zeros((0, 0))
    hi: FloatArray = np.zeros((0, 0))
    if near.any():
        lo, hi = cleared_intervals(
            seg[near],
            o,
            np.asarray(axes, float).reshape(-1, 2)[keep],
            rng[keep],
            half_angle_rad,
            max_incidence_rad,
            range_tol_m,
        )
        touched[near] = (lo < hi).any(axis=1)
    index_near = np.cumsum(near) - 1  # row of each near segment in lo, hi
    out = [seg[~touched]]
    lengths = np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1])
    for i in np.flatnonzero(touched):
        j = index_near[i]
        cut = lo[j] < hi[j]
        pieces = _complement(lo[j, cut], hi[j, cut])
        a, d = seg[i, :2], seg[i, 2:] - seg[i, :2]
        for t0, t1 in pieces:
            if (t1 - t0) * lengths[i] >= MIN_PIECE_M:
                out.append(np.array([[*(a + t0 * d), *(a + t1 * d)]]))
    return np.vstack(out)


def _complement(lo: FloatArray, hi: FloatArray) -> list[tuple[float, float]]:
    """[0, 1] minus the union of the intervals [lo_j, hi_j]."""
    order = np.argsort(lo)
    pieces, start = [], 0.0
    for j in order:
        if lo[j] > start:
            pieces.append((start, float(lo[j])))
        start = max(start, float(hi[j]))
    if start < 1.0:
        pieces.append((start, 1.0))
    return pieces
