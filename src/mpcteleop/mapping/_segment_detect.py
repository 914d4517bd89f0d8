"""Compiled per-echo loop of the explaining segment extractor: explain, buffer, detect.

The inner loop of :class:`mpcteleop.mapping.segments.SegmentExtractor` (read that module
first), on the echo model and segment rows of ``_segment_kernel``. Layout of the state:

* echoes in ``E`` (N, 7) and the buffer ``be`` (B, 7): point p (2), origin o (2), range R,
  unit axis b (2) (:class:`._segment_kernel.Echo`); ``bi`` (B, 2) int: alive, stamp. The
  buffer is a ring of the echoes no segment explains, the oldest overwritten first
  (:class:`Buffer`);
* the constants in :class:`DetectSettings`;
* ``cnt`` int64 counters (the ``C_*`` indices).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from .._jit import jit as _jit
from ..geometry import FloatArray
from ._segment_kernel import (
    F_C,
    F_HI,
    F_LO,
    F_M,
    F_N,
    F_S,
    F_W,
    F_X,
    I_ALIVE,
    I_BORN,
    I_COUNT,
    I_STAMP,
    MOVED,
    Cone,
    RangeNoise,
    Rows,
    assign_echo,
    echo_at,
    echo_weight,
    merge_around,
    outside_box,
    reflect,
    reflect_u,
    seg_add,
    seg_derive,
)

__all__ = ["DONE", "NEED_ROWS", "Buffer", "DetectSettings", "process_echoes"]

DONE, NEED_ROWS = 0, 1

# counters
C_NSEG, C_HEAD, C_STAMP, C_EXPLAINED, C_BUFFERED, C_SEEDS, C_CREATED, C_HINT = range(8)
N_COUNTERS = 8

IntArray = NDArray[np.int64]


class DetectSettings(NamedTuple):
    """The constants of one extractor (``MapperParams``, module notes of ``segments``).

    tol : fit tolerance [m]; gap : largest gap inside a segment [m]; win : the seed window
    [m]; sin_merge, merge_dist : the merge angle's sine and distance [m]; sin_drift,
    drift_m : the turn (sine) and end shift [m] of a segment's line that call for a new
    merge check (:func:`~._segment_kernel.seg_add`); cone, noise : the
    echo model; n_thr : NThr; kmax : buffered echoes a seed votes with; cos_t, sin_t :
    (n_theta,) of the seed's theta bins
    """

    tol: float
    gap: float
    win: float
    sin_merge: float
    merge_dist: float
    sin_drift: float
    drift_m: float
    cone: Cone
    noise: RangeNoise
    n_thr: int
    kmax: int
    cos_t: FloatArray
    sin_t: FloatArray


class Buffer(NamedTuple):
    """The ring of unexplained echoes: ``be`` (B, 7) echo rows, ``bi`` (B, 2) alive, stamp."""

    be: FloatArray
    bi: IntArray


@_jit
def _reflect_buffered(
    buf: Buffer, j: int, nx: float, ny: float, c: float, cone: Cone
) -> tuple[float, float, float, bool]:
    """:func:`reflect` of buffered echo j on the line n . x = c."""
    return reflect(echo_at(buf.be, j), nx, ny, c, cone)


@_jit
def _seed_line(e: int, ds: DetectSettings, buf: Buffer) -> tuple[float, float, float]:
    """Best line through buffered echo e (a Hough vote restricted to e's curve).

    For each theta bin, the line of that normal through e's reflection point collects the
    weights of the recent buffered echoes (at most ``kmax``) whose reflection points lie on
    it within the tolerance and within the seed window along it. Returns ``(nx, ny, c)`` of
    the heaviest line with at least NThr echoes, or ``c = nan``.
    """
    tol, win, cone, noise = ds.tol, ds.win, ds.cone, ds.noise
    be, bi = buf
    B = be.shape[0]
    echo = echo_at(be, e)
    px, py, r, bx, by = echo.px, echo.py, echo.r, echo.bx, echo.by
    nb = np.empty(ds.kmax, np.int64)
    k = 0
    for step in range(1, B):  # newest first
        j = (e - step) % B
        if bi[j, 0] == 0:
            continue
        reach = win + (r + be[j, 4]) * cone.sin_b
        if (be[j, 0] - px) ** 2 + (be[j, 1] - py) ** 2 <= reach * reach:
            nb[k] = j
            k += 1
            if k == ds.kmax:
                break
    if k + 1 < ds.n_thr:
        return 0.0, 0.0, math.nan
    best_w = -1.0
    bnx = bny = 0.0
    bc = math.nan
    for t in range(ds.cos_t.shape[0]):
        nx, ny = ds.cos_t[t], ds.sin_t[t]
        ux, uy = (nx, ny) if nx * bx + ny * by >= 0.0 else (-nx, -ny)
        qx, qy, ci, ok = reflect_u(echo, ux, uy, cone)
        if not ok:
            continue
        c = nx * qx + ny * qy
        te = qx * ny - qy * nx
        n = 1
        w = echo_weight(r, ci, noise)
        for m in range(k):
            j = nb[m]
            jx, jy, jci, jok = _reflect_buffered(buf, j, nx, ny, c, cone)
            if jok and abs(nx * jx + ny * jy - c) <= tol and abs(jx * ny - jy * nx - te) <= win:
                n += 1
                w += echo_weight(be[j, 4], jci, noise)
        if n >= ds.n_thr and w > best_w:
            best_w, bnx, bny, bc = w, nx, ny, c
    return bnx, bny, bc


@_jit
def _gather(
    nx: float, ny: float, c: float, ds: DetectSettings, buf: Buffer, idx: IntArray,
    q: FloatArray, w: FloatArray,
) -> int:  # fmt: skip
    """Buffered echoes whose reflection point lies on n . x = c within the tolerance."""
    be, bi = buf
    m = 0
    for j in range(be.shape[0]):
        if bi[j, 0] == 0:
            continue
        qx, qy, ci, ok = _reflect_buffered(buf, j, nx, ny, c, ds.cone)
        if ok and abs(nx * qx + ny * qy - c) <= ds.tol:
            idx[m] = j
            q[m, 0] = qx
            q[m, 1] = qy
            w[m] = echo_weight(be[j, 4], ci, ds.noise)
            m += 1
    return m


@_jit
def _scatter(
    q: FloatArray, w: FloatArray, order: IntArray, lo: int, hi: int
) -> tuple[float, float, float, float, float, float]:
    """Weight, weighted mean (2) and weighted scatter about it (xx, xy, yy) of the points
    ``q[order[lo:hi]]``."""
    sw = mx = my = 0.0
    for i in range(lo, hi):
        j = order[i]
        sw += w[j]
        mx += w[j] * q[j, 0]
        my += w[j] * q[j, 1]
    mx /= sw
    my /= sw
    sxx = sxy = syy = 0.0
    for i in range(lo, hi):
        j = order[i]
        dx, dy = q[j, 0] - mx, q[j, 1] - my
        sxx += w[j] * dx * dx
        sxy += w[j] * dx * dy
        syy += w[j] * dy * dy
    return sw, mx, my, sxx, sxy, syy


@_jit
def _fit(q: FloatArray, w: FloatArray, m: int) -> tuple[float, float, float]:
    """Weighted total-least-squares line of q[:m]: ``(nx, ny, c)``."""
    _sw, mx, my, sxx, sxy, syy = _scatter(q, w, np.arange(m), 0, m)
    a = 0.5 * math.atan2(2.0 * sxy, sxx - syy)
    nx, ny = -math.sin(a), math.cos(a)
    return nx, ny, nx * mx + ny * my


@_jit
def _new_row(
    rows: Rows, k: int, q: FloatArray, w: FloatArray, order: IntArray, lo: int, hi: int,
    stamp: int,
) -> None:  # fmt: skip
    """Row k from the supporting points q[order[lo:hi]] (sorted along the line)."""
    sf, si = rows
    sw, mx, my, sxx, sxy, syy = _scatter(q, w, order, lo, hi)
    sf[k, :] = 0.0
    sf[k, F_W] = sw
    sf[k, F_M], sf[k, F_M + 1] = mx, my
    sf[k, F_S], sf[k, F_S + 1], sf[k, F_S + 2] = sxx, sxy, syy
    sf[k, F_LO], sf[k, F_LO + 1] = q[order[lo], 0], q[order[lo], 1]
    sf[k, F_HI], sf[k, F_HI + 1] = q[order[hi - 1], 0], q[order[hi - 1], 1]
    si[k, I_ALIVE] = 1
    si[k, I_COUNT] = hi - lo
    si[k, I_STAMP] = stamp
    si[k, I_BORN] = stamp
    seg_derive(sf, k)


@_jit
def _absorb(k: int, ds: DetectSettings, cnt: IntArray, rows: Rows, buf: Buffer) -> int:
    """Move the buffered echoes that row k now explains into it (its end moved or it is
    new), merging as its ends move; returns k's final row."""
    tol, gap = ds.tol, ds.gap
    sf = rows.sf
    be, bi = buf
    moved = True
    while moved:
        moved = False
        x1, y1, x2, y2 = sf[k, F_X], sf[k, F_X + 1], sf[k, F_X + 2], sf[k, F_X + 3]
        nx, ny, c = sf[k, F_N], sf[k, F_N + 1], sf[k, F_C]
        length = (x2 - x1) * ny - (y2 - y1) * nx
        for j in range(be.shape[0]):
            if bi[j, 0] == 0:
                continue
            px, py, r = be[j, 0], be[j, 1], be[j, 4]
            if outside_box(px, py, x1, y1, x2, y2, tol + gap + r * ds.cone.sin_b):
                continue
            qx, qy, ci, ok = _reflect_buffered(buf, j, nx, ny, c, ds.cone)
            if not ok or abs(nx * qx + ny * qy - c) > tol:
                continue
            t = (qx - x1) * ny - (qy - y1) * nx
            if t < -gap or t > length + gap:
                continue
            bi[j, 0] = 0
            w = echo_weight(r, ci, ds.noise)
            if seg_add(rows, k, qx, qy, w, bi[j, 1], ds.drift_m, ds.sin_drift):
                moved = True
        if moved:
            k = merge_around(rows, cnt[C_NSEG], k, ds.sin_merge, ds.merge_dist, gap)
    return k


@_jit
def _detect(e: int, ds: DetectSettings, cnt: IntArray, rows: Rows, buf: Buffer) -> None:
    """Seed at buffered echo e; fit, split at gaps, push the well-supported runs, merge."""
    nx, ny, c = _seed_line(e, ds, buf)
    if math.isnan(c):
        return
    cnt[C_SEEDS] += 1
    B = buf.be.shape[0]
    idx = np.empty(B, np.int64)
    q = np.empty((B, 2))
    w = np.empty(B)
    m = 0
    for _ in range(2):  # gather on the line, refit by least squares, gather again
        m = _gather(nx, ny, c, ds, buf, idx, q, w)
        if m < ds.n_thr:
            return
        nx, ny, c = _fit(q, w, m)
    m = _gather(nx, ny, c, ds, buf, idx, q, w)
    t = np.empty(m)
    for i in range(m):
        t[i] = q[i, 0] * ny - q[i, 1] * nx
    order = np.argsort(t, kind="mergesort")
    lo = 0
    stamp = cnt[C_STAMP]
    for i in range(1, m + 1):
        if i < m and t[order[i]] - t[order[i - 1]] <= ds.gap:
            continue
        if i - lo >= ds.n_thr:  # a contiguous run: a segment
            k = cnt[C_NSEG]
            _new_row(rows, k, q, w, order, lo, i, stamp)
            cnt[C_NSEG] = k + 1
            cnt[C_CREATED] += 1
            for j in range(lo, i):
                buf.bi[idx[order[j]], 0] = 0
            k = merge_around(rows, cnt[C_NSEG], k, ds.sin_merge, ds.merge_dist, ds.gap)
            _absorb(k, ds, cnt, rows, buf)
        lo = i


@_jit
def process_echoes(
    E: FloatArray, start: int, ds: DetectSettings, cnt: IntArray, rows: Rows, buf: Buffer
) -> tuple[int, int]:
    """Feed echoes ``E[start:]`` in order until done or out of segment rows.

    Each echo is first offered to the live segments (``assign_echo``; an end that moved
    triggers a merge check); an echo no segment explains enters the buffer and seeds a
    detection. Returns ``(i, status)``: the first echo not processed and ``DONE`` or
    ``NEED_ROWS`` (the caller makes room and calls again from i; the result is as if
    uninterrupted).
    """
    be, bi = buf
    B = be.shape[0]
    room = B // max(1, ds.n_thr) + 1  # rows one detection can push at most
    for i in range(start, E.shape[0]):
        if cnt[C_NSEG] + room > rows.sf.shape[0]:
            return i, NEED_ROWS
        cnt[C_STAMP] += 1
        stamp = cnt[C_STAMP]
        echo = echo_at(E, i)
        k, qx, qy, ci = assign_echo(echo, rows, cnt[C_NSEG], ds.tol, ds.gap, ds.cone, cnt[C_HINT])
        cnt[C_HINT] = k
        if k >= 0:
            cnt[C_EXPLAINED] += 1
            w = echo_weight(echo.r, ci, ds.noise)
            due = seg_add(rows, k, qx, qy, w, stamp, ds.drift_m, ds.sin_drift)
            if due:
                support = rows.si[k, I_COUNT]
                k = merge_around(rows, cnt[C_NSEG], k, ds.sin_merge, ds.merge_dist, ds.gap)
                if due == MOVED or rows.si[k, I_COUNT] != support:  # its reach grew
                    _absorb(k, ds, cnt, rows, buf)
            continue
        e = cnt[C_HEAD]
        cnt[C_HEAD] = (e + 1) % B
        for f in range(7):
            be[e, f] = E[i, f]
        bi[e, 0] = 1
        bi[e, 1] = stamp
        cnt[C_BUFFERED] += 1
        _detect(e, ds, cnt, rows, buf)
    return E.shape[0], DONE
