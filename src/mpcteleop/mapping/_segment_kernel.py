"""Compiled kernels of the explaining segment extractor: echo geometry and segment statistics.

These are the inner loops of :class:`mpcteleop.mapping.segments.SegmentExtractor`; read that
module first. Plain Python on scalars and arrays, compiled by numba through ``_jit``.

Echo model (Tardós et al., 2002, section 3: a sonar return constrains the reflecting
surface to be tangent to the arc of radius R about the transducer inside the beam cone):
for a line with unit normal n and offset c (n . x = c) the *reflection point* of an echo
(origin o, unit axis b, range R, cone half-width beta) is ``q = o + R e``, where e is the
direction inside the cone closest to the line's normal u (u = +-n, pointing from o towards
the line): e = u when the angle between b and u is at most beta (the arc touches the line
inside the cone), otherwise the cone edge on u's side. The echo explains the line when q
lies on it within the tolerance and the incidence of e on the line, acos(e . u), is below
the largest incidence that still returns. With beta = 0 (a laser) q is the measured point.
An echo with no origin (R = 0) is a bare point: q = p, incidence 0.

Weight (uncertainty along the normal, as in Tardós et al. 2002 and the sensor models
compared by Nguyen et al., 2007): the range error sigma_r(R) = sigma_0 + k R acts along
e, the bearing error sigma_b across it, so along the normal
``sigma_n^2 = (sigma_r cos i)^2 + (R sigma_b sin i)^2`` for incidence i; the weight is
``min(1, sigma_ref^2 / sigma_n^2)`` with sigma_ref = sigma_r(1 m): an echo met head-on at
1 m counts 1.

Segment rows ``sf`` (S, NF) float: weight W, weighted mean m (2), weighted scatter about m
(xx, xy, yy), the extreme supporting points LO, HI (2 each), the fitted unit normal n (2)
and offset c, the end points (4: projections of LO and HI on the line), the weighted RMS
residual and the end points at the row's last merge check (4, REF); ``si`` (S, NI) int:
alive, support count, stamp of the last update, stamp of birth.
The kernels take an echo as :class:`Echo`, the cone as :class:`Cone`, the noise model as
:class:`RangeNoise` and the rows as :class:`Rows`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from .._jit import jit as _jit
from ..geometry import FloatArray

__all__ = [
    "DRIFTED",
    "F_C",
    "F_HI",
    "F_LO",
    "F_M",
    "F_N",
    "F_REF",
    "F_RMS",
    "F_S",
    "F_W",
    "F_X",
    "I_ALIVE",
    "I_BORN",
    "I_COUNT",
    "I_STAMP",
    "MOVED",
    "NF",
    "NI",
    "Cone",
    "Echo",
    "RangeNoise",
    "Rows",
    "assign_echo",
    "echo_at",
    "echo_weight",
    "merge_around",
    "outside_box",
    "reflect",
    "reflect_u",
    "seg_add",
    "seg_derive",
]

F_W, F_M, F_S, F_LO, F_HI, F_N, F_C, F_X, F_RMS, F_REF = 0, 1, 3, 6, 8, 10, 12, 13, 17, 18
NF = 22
MOVED, DRIFTED = 1, 2  # seg_add: a merge check is due
I_ALIVE, I_COUNT, I_STAMP, I_BORN = 0, 1, 2, 3
NI = 4


class Echo(NamedTuple):
    """One echo: point p [m], beam origin o [m], range R [m] (0: a bare point) and the unit
    beam axis b; the layout of a row of the echo arrays (module notes)."""

    px: float
    py: float
    ox: float
    oy: float
    r: float
    bx: float
    by: float


class Cone(NamedTuple):
    """The beam: cos and sin of its half-width beta, and the cosine of the largest
    incidence that still returns an echo."""

    cos_b: float
    sin_b: float
    cos_inc: float


class RangeNoise(NamedTuple):
    """The echo noise of the weight: sigma_r(R) = sig0 + sig_k R [m], bearing sig_b [rad]."""

    sig0: float
    sig_k: float
    sig_b: float


class Rows(NamedTuple):
    """The segment rows: ``sf`` (S, NF) float and ``si`` (S, NI) int (module notes)."""

    sf: FloatArray
    si: NDArray[np.int64]


@_jit
def echo_at(a: FloatArray, j: int) -> Echo:
    """Row j of an echo array (N, 7) as an :class:`Echo`."""
    return Echo(a[j, 0], a[j, 1], a[j, 2], a[j, 3], a[j, 4], a[j, 5], a[j, 6])


@_jit
def reflect_u(e: Echo, ux: float, uy: float, cone: Cone) -> tuple[float, float, float, bool]:
    """Reflection point of echo e on a line of normal u (pointing away from the origin).

    Returns ``(qx, qy, cos_i, ok)``: the point [m], the cosine of the incidence of the
    chosen ray on the line, and whether the echo can come from such a line (module notes).
    """
    if e.r <= 0.0:
        return e.px, e.py, 1.0, True
    dot = ux * e.bx + uy * e.by
    if dot >= cone.cos_b:
        return e.ox + e.r * ux, e.oy + e.r * uy, 1.0, True
    sg = 1.0 if e.bx * uy - e.by * ux >= 0.0 else -1.0
    ex = e.bx * cone.cos_b - sg * e.by * cone.sin_b
    ey = e.by * cone.cos_b + sg * e.bx * cone.sin_b
    ci = ex * ux + ey * uy
    return e.ox + e.r * ex, e.oy + e.r * ey, ci, ci > cone.cos_inc


@_jit
def reflect(
    e: Echo, nx: float, ny: float, c: float, cone: Cone
) -> tuple[float, float, float, bool]:
    """:func:`reflect_u` for the line n . x = c, u chosen on the origin's far side."""
    if e.r > 0.0 and c - (nx * e.ox + ny * e.oy) < 0.0:
        nx, ny = -nx, -ny
    return reflect_u(e, nx, ny, cone)


@_jit
def echo_weight(r: float, cos_i: float, noise: RangeNoise) -> float:
    """Weight of an echo of range r [m] met at incidence acos(cos_i); module notes."""
    sr = noise.sig0 + noise.sig_k * r
    ref = noise.sig0 + noise.sig_k
    s2 = (sr * cos_i) ** 2 + (r * noise.sig_b) ** 2 * max(0.0, 1.0 - cos_i * cos_i)
    if s2 <= ref * ref:
        return 1.0
    return ref * ref / s2


@_jit
def seg_derive(sf: FloatArray, k: int) -> None:
    """Line (total least squares of the weighted scatter), end points and RMS of row k."""
    sxx, sxy, syy = sf[k, F_S], sf[k, F_S + 1], sf[k, F_S + 2]
    a = 0.5 * math.atan2(2.0 * sxy, sxx - syy)
    dx, dy = math.cos(a), math.sin(a)
    if (sf[k, F_HI] - sf[k, F_LO]) * dx + (sf[k, F_HI + 1] - sf[k, F_LO + 1]) * dy < 0.0:
        dx, dy = -dx, -dy
    mx, my = sf[k, F_M], sf[k, F_M + 1]
    sf[k, F_N] = -dy
    sf[k, F_N + 1] = dx
    sf[k, F_C] = -dy * mx + dx * my
    tl = (sf[k, F_LO] - mx) * dx + (sf[k, F_LO + 1] - my) * dy
    th = (sf[k, F_HI] - mx) * dx + (sf[k, F_HI + 1] - my) * dy
    sf[k, F_X] = mx + tl * dx
    sf[k, F_X + 1] = my + tl * dy
    sf[k, F_X + 2] = mx + th * dx
    sf[k, F_X + 3] = my + th * dy
    half = 0.5 * (sxx + syy)
    disc = math.sqrt((0.5 * (sxx - syy)) ** 2 + sxy * sxy)
    w = sf[k, F_W]
    sf[k, F_RMS] = math.sqrt(max(0.0, half - disc) / w) if w > 0.0 else 0.0


@_jit
def seg_add(
    rows: Rows, k: int, qx: float, qy: float, w: float, stamp: int, drift_m: float,
    sin_drift: float,
) -> int:  # fmt: skip
    """Add a supporting point to row k (weighted Welford update); whether it needs a merge
    check: :data:`MOVED` (an end moved), :data:`DRIFTED` (the refitted line drifted from
    where it was at the row's last check: an end more than ``drift_m`` [m] away, or turned
    by more than asin(sin_drift)) or 0.

    Interior support refits the line without moving an end; unchecked, a line that drifts
    onto a collinear neighbour leaves a near-copy that no merge ever looks at."""
    sf, si = rows
    dx, dy = sf[k, F_N + 1], -sf[k, F_N]  # direction
    mx, my = sf[k, F_M], sf[k, F_M + 1]
    t = (qx - mx) * dx + (qy - my) * dy
    tl = (sf[k, F_X] - mx) * dx + (sf[k, F_X + 1] - my) * dy
    th = (sf[k, F_X + 2] - mx) * dx + (sf[k, F_X + 3] - my) * dy
    moved = False
    if t < tl:
        sf[k, F_LO], sf[k, F_LO + 1] = qx, qy
        moved = True
    elif t > th:
        sf[k, F_HI], sf[k, F_HI + 1] = qx, qy
        moved = True
    w_new = sf[k, F_W] + w
    ex, ey = qx - mx, qy - my
    nmx, nmy = mx + w / w_new * ex, my + w / w_new * ey
    sf[k, F_S] += w * ex * (qx - nmx)
    sf[k, F_S + 1] += w * ex * (qy - nmy)
    sf[k, F_S + 2] += w * ey * (qy - nmy)
    sf[k, F_M], sf[k, F_M + 1] = nmx, nmy
    sf[k, F_W] = w_new
    si[k, I_COUNT] += 1
    si[k, I_STAMP] = stamp
    seg_derive(sf, k)
    if moved:
        return MOVED
    return DRIFTED if _drifted(sf, k, drift_m, sin_drift) else 0


@_jit
def _drifted(sf: FloatArray, k: int, drift_m: float, sin_drift: float) -> bool:
    """Whether row k's ends moved more than drift_m [m], or its direction turned by more
    than asin(sin_drift), since its last merge check (the REF columns)."""
    rx, ry = sf[k, F_REF + 2] - sf[k, F_REF], sf[k, F_REF + 3] - sf[k, F_REF + 1]
    for e in range(0, 4, 2):
        dx = sf[k, F_X + e] - sf[k, F_REF + e]
        dy = sf[k, F_X + e + 1] - sf[k, F_REF + e + 1]
        if dx * dx + dy * dy > drift_m * drift_m:
            return True
    r = math.hypot(rx, ry)
    return r > 0.0 and abs(rx * sf[k, F_N] + ry * sf[k, F_N + 1]) > sin_drift * r


@_jit
def _mergeable(sf: FloatArray, a: int, b: int, sin_tol: float, dist_tol: float, gap: float) -> bool:
    """Collinear within the angle, the shorter's ends within dist_tol of the longer's line,
    and their extents overlapping or apart by at most ``gap`` along it."""
    la = math.hypot(sf[a, F_X + 2] - sf[a, F_X], sf[a, F_X + 3] - sf[a, F_X + 1])
    lb = math.hypot(sf[b, F_X + 2] - sf[b, F_X], sf[b, F_X + 3] - sf[b, F_X + 1])
    if lb > la:
        a, b = b, a
        la = lb
    nx, ny, c = sf[a, F_N], sf[a, F_N + 1], sf[a, F_C]
    if abs(nx * sf[b, F_N + 1] - ny * sf[b, F_N]) > sin_tol:
        return False
    t = [0.0, 0.0]
    for e in range(2):
        x, y = sf[b, F_X + 2 * e], sf[b, F_X + 2 * e + 1]
        if abs(nx * x + ny * y - c) > dist_tol:
            return False
        t[e] = (x - sf[a, F_X]) * ny - (y - sf[a, F_X + 1]) * nx  # along a, 0 at its first end
    lo, hi = min(t[0], t[1]), max(t[0], t[1])
    return lo <= la + gap and hi >= -gap


@_jit
def _merge(rows: Rows, a: int, b: int) -> None:
    """Merge row b into row a (Chan et al.'s pooled scatter); b dies."""
    sf, si = rows
    ends = (
        (sf[a, F_LO], sf[a, F_LO + 1]),
        (sf[a, F_HI], sf[a, F_HI + 1]),
        (sf[b, F_LO], sf[b, F_LO + 1]),
        (sf[b, F_HI], sf[b, F_HI + 1]),
    )
    wa, wb = sf[a, F_W], sf[b, F_W]
    w = wa + wb
    dx, dy = sf[b, F_M] - sf[a, F_M], sf[b, F_M + 1] - sf[a, F_M + 1]
    f = wa * wb / w
    sf[a, F_S] += sf[b, F_S] + f * dx * dx
    sf[a, F_S + 1] += sf[b, F_S + 1] + f * dx * dy
    sf[a, F_S + 2] += sf[b, F_S + 2] + f * dy * dy
    sf[a, F_M] += dx * wb / w
    sf[a, F_M + 1] += dy * wb / w
    sf[a, F_W] = w
    seg_derive(sf, a)  # the pooled line, oriented along a's old LO -> HI
    ux, uy = sf[a, F_N + 1], -sf[a, F_N]
    tmin, tmax = math.inf, -math.inf
    lox = loy = hix = hiy = 0.0
    for j in range(4):  # the new extremes among the four old ones
        x, y = ends[j]
        t = x * ux + y * uy
        if t < tmin:
            tmin, lox, loy = t, x, y
        if t > tmax:
            tmax, hix, hiy = t, x, y
    sf[a, F_LO], sf[a, F_LO + 1], sf[a, F_HI], sf[a, F_HI + 1] = lox, loy, hix, hiy
    si[a, I_COUNT] += si[b, I_COUNT]
    si[a, I_STAMP] = max(si[a, I_STAMP], si[b, I_STAMP])
    si[a, I_BORN] = min(si[a, I_BORN], si[b, I_BORN])
    si[b, I_ALIVE] = 0
    seg_derive(sf, a)


@_jit
def merge_around(
    rows: Rows, n_seg: int, k: int, sin_tol: float, dist_tol: float, gap: float
) -> int:
    """Merge row k with every row it is mergeable with, repeatedly; return k's final row,
    whose current ends become its REF (the ends of its last check)."""
    sf, si = rows
    again = True
    while again:
        again = False
        for j in range(n_seg):
            if j == k or si[j, I_ALIVE] == 0:
                continue
            if _mergeable(sf, k, j, sin_tol, dist_tol, gap):
                a, b = min(j, k), max(j, k)
                _merge(rows, a, b)
                k = a
                again = True
                break
    for f in range(4):  # the ends this check saw (seg_add's drift test)
        sf[k, F_REF + f] = sf[k, F_X + f]
    return k


@_jit
def outside_box(
    px: float, py: float, x1: float, y1: float, x2: float, y2: float, margin: float
) -> bool:
    """Whether (px, py) lies outside the box of the segment (x1, y1)-(x2, y2) grown by
    ``margin``: then no point of the segment is within ``margin`` of it."""
    return (
        px < min(x1, x2) - margin
        or px > max(x1, x2) + margin
        or py < min(y1, y2) - margin
        or py > max(y1, y2) + margin
    )


@_jit
def assign_echo(
    e: Echo, rows: Rows, n_seg: int, tol: float, gap: float, cone: Cone, hint: int
) -> tuple[int, float, float, float]:
    """The live segment that best explains echo e, or -1.

    An echo is explained by a segment when its reflection point lies within ``tol`` of the
    segment's line and projects on the segment or at most ``gap`` beyond an end (so a
    segment only grows by contiguous support). The smallest residual wins, ties the lowest
    row; but the row ``hint`` (the one that explained the previous echo, or -1) is tried
    first and kept without a search when its residual is at most half the tolerance, as
    consecutive echoes of a scan mostly lie on one wall. Returns ``(row, qx, qy, cos_i)``.
    """
    sf, si = rows
    px, py = e.px, e.py
    margin = tol + gap + e.r * cone.sin_b
    best = -1
    best_r = math.inf
    bqx = bqy = bci = 0.0
    for kk in range(-1, n_seg):
        k = hint if kk < 0 else kk
        if k < 0 or k >= n_seg or si[k, I_ALIVE] == 0 or (kk >= 0 and k == hint):
            continue
        x1, y1, x2, y2 = sf[k, F_X], sf[k, F_X + 1], sf[k, F_X + 2], sf[k, F_X + 3]
        if outside_box(px, py, x1, y1, x2, y2, margin):
            continue
        nx, ny, c = sf[k, F_N], sf[k, F_N + 1], sf[k, F_C]
        qx, qy, ci, ok = reflect(e, nx, ny, c, cone)
        if not ok:
            continue
        res = abs(nx * qx + ny * qy - c)
        if res > tol or res >= best_r:
            continue
        t = (qx - x1) * ny - (qy - y1) * nx
        length = (x2 - x1) * ny - (y2 - y1) * nx
        if t < -gap or t > length + gap:
            continue
        best, best_r, bqx, bqy, bci = k, res, qx, qy, ci
        if kk < 0 and res <= 0.5 * tol:
            break  # the hint explains it well: no search
    return best, bqx, bqy, bci
