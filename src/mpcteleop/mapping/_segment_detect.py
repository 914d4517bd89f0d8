"""Compiled per-echo loop of the default segment extractor: explain, buffer, detect.

The inner loop of :class:`mpcteleop.mapping.segments.SegmentExtractor` (read that module
first), on the echo model and segment rows of ``_segment_kernel``. Layout of the state:

* echoes in ``E`` (N, 7) and the buffer ``be`` (B, 7): point p (2), origin o (2), range R,
  unit axis b (2); ``bi`` (B, 2) int: alive, stamp. The buffer is a ring of the echoes no
  segment explains, the oldest overwritten first;
* ``fp`` float parameters and ``ip`` int parameters (the ``P_*`` and ``Q_*`` indices);
* ``cnt`` int64 counters (the ``C_*`` indices).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .._jit import jit as _jit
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
    assign_echo,
    echo_weight,
    merge_around,
    reflect,
    reflect_u,
    seg_add,
    seg_derive,
)

__all__ = ["DONE", "NEED_ROWS", "process_echoes"]

DONE, NEED_ROWS = 0, 1

# float parameters
P_TOL, P_GAP, P_WIN, P_SIN_MERGE, P_MERGE_DIST = 0, 1, 2, 3, 4
P_COS_B, P_SIN_B, P_COS_INC, P_SIG0, P_SIGK, P_SIGB = 5, 6, 7, 8, 9, 10
NP = 11
# int parameters
Q_NTHR, Q_KMAX = 0, 1
NQ = 2
# counters
C_NSEG, C_HEAD, C_STAMP, C_EXPLAINED, C_BUFFERED, C_SEEDS, C_CREATED, C_HINT = range(8)
N_COUNTERS = 8


@_jit
def _reflect_buffered(
    be: Any, j: int, nx: float, ny: float, c: float, fp: Any
) -> tuple[float, float, float, bool]:
    """:func:`reflect` of buffered echo j on the line n . x = c (a row of ``be`` holds the
    echo point, the beam origin, the range and the beam direction)."""
    return reflect(
        be[j, 0], be[j, 1], be[j, 2], be[j, 3], be[j, 4], be[j, 5], be[j, 6],
        nx, ny, c, fp[P_COS_B], fp[P_SIN_B], fp[P_COS_INC],
    )  # fmt: skip


@_jit
def _seed_line(
    e: int, fp: Any, ip: Any, cos_t: Any, sin_t: Any, be: Any, bi: Any
) -> tuple[float, float, float]:
    """Best line through buffered echo e (a Hough vote restricted to e's curve).

    For each theta bin, the line of that normal through e's reflection point collects the
    weights of the recent buffered echoes (at most ``kmax``) whose reflection points lie on
    it within the tolerance and within the seed window along it. Returns ``(nx, ny, c)`` of
    the heaviest line with at least NThr echoes, or ``c = nan``.
    """
    tol, win = fp[P_TOL], fp[P_WIN]
    cos_b, sin_b, cos_inc = fp[P_COS_B], fp[P_SIN_B], fp[P_COS_INC]
    n_thr, kmax = ip[Q_NTHR], ip[Q_KMAX]
    B = be.shape[0]
    px, py, ox, oy, r, bx, by = be[e, 0], be[e, 1], be[e, 2], be[e, 3], be[e, 4], be[e, 5], be[e, 6]
    nb = np.empty(kmax, np.int64)
    k = 0
    for step in range(1, B):  # newest first
        j = (e - step) % B
        if bi[j, 0] == 0:
            continue
        reach = win + (r + be[j, 4]) * sin_b
        if (be[j, 0] - px) ** 2 + (be[j, 1] - py) ** 2 <= reach * reach:
            nb[k] = j
            k += 1
            if k == kmax:
                break
    if k + 1 < n_thr:
        return 0.0, 0.0, math.nan
    best_w = -1.0
    bnx = bny = 0.0
    bc = math.nan
    for t in range(cos_t.shape[0]):
        nx, ny = cos_t[t], sin_t[t]
        ux, uy = (nx, ny) if nx * bx + ny * by >= 0.0 else (-nx, -ny)
        qx, qy, ci, ok = reflect_u(px, py, ox, oy, r, bx, by, ux, uy, cos_b, sin_b, cos_inc)
        if not ok:
            continue
        c = nx * qx + ny * qy
        te = qx * ny - qy * nx
        n = 1
        w = echo_weight(r, ci, fp[P_SIG0], fp[P_SIGK], fp[P_SIGB])
        for m in range(k):
            j = nb[m]
            jx, jy, jci, jok = _reflect_buffered(be, j, nx, ny, c, fp)
            if jok and abs(nx * jx + ny * jy - c) <= tol and abs(jx * ny - jy * nx - te) <= win:
                n += 1
                w += echo_weight(be[j, 4], jci, fp[P_SIG0], fp[P_SIGK], fp[P_SIGB])
        if n >= n_thr and w > best_w:
            best_w, bnx, bny, bc = w, nx, ny, c
    return bnx, bny, bc


@_jit
def _gather(
    nx: float, ny: float, c: float, fp: Any, be: Any, bi: Any, idx: Any, q: Any, w: Any
) -> int:
    """Buffered echoes whose reflection point lies on n . x = c within the tolerance."""
    m = 0
    for j in range(be.shape[0]):
        if bi[j, 0] == 0:
            continue
        qx, qy, ci, ok = _reflect_buffered(be, j, nx, ny, c, fp)
        if ok and abs(nx * qx + ny * qy - c) <= fp[P_TOL]:
            idx[m] = j
            q[m, 0] = qx
            q[m, 1] = qy
            w[m] = echo_weight(be[j, 4], ci, fp[P_SIG0], fp[P_SIGK], fp[P_SIGB])
            m += 1
    return m


@_jit
def _fit(q: Any, w: Any, m: int) -> tuple[float, float, float]:
    """Weighted total-least-squares line of q[:m]: ``(nx, ny, c)``."""
    sw = mx = my = 0.0
    for i in range(m):
        sw += w[i]
        mx += w[i] * q[i, 0]
        my += w[i] * q[i, 1]
    mx /= sw
    my /= sw
    sxx = sxy = syy = 0.0
    for i in range(m):
        dx, dy = q[i, 0] - mx, q[i, 1] - my
        sxx += w[i] * dx * dx
        sxy += w[i] * dx * dy
        syy += w[i] * dy * dy
    a = 0.5 * math.atan2(2.0 * sxy, sxx - syy)
    nx, ny = -math.sin(a), math.cos(a)
    return nx, ny, nx * mx + ny * my


@_jit
def _new_row(
    sf: Any, si: Any, k: int, q: Any, w: Any, order: Any, lo: int, hi: int, stamp: int
) -> None:
    """Row k from the supporting points q[order[lo:hi]] (sorted along the line)."""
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
def _absorb(k: int, fp: Any, cnt: Any, sf: Any, si: Any, be: Any, bi: Any) -> int:
    """Move the buffered echoes that row k now explains into it (its end moved or it is
    new), merging as its ends move; returns k's final row."""
    tol, gap = fp[P_TOL], fp[P_GAP]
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
            margin = tol + gap + r * fp[P_SIN_B]
            if (
                px < min(x1, x2) - margin
                or px > max(x1, x2) + margin
                or py < min(y1, y2) - margin
                or py > max(y1, y2) + margin
            ):
                continue
            qx, qy, ci, ok = _reflect_buffered(be, j, nx, ny, c, fp)
            if not ok or abs(nx * qx + ny * qy - c) > tol:
                continue
            t = (qx - x1) * ny - (qy - y1) * nx
            if t < -gap or t > length + gap:
                continue
            bi[j, 0] = 0
            w = echo_weight(r, ci, fp[P_SIG0], fp[P_SIGK], fp[P_SIGB])
            if seg_add(sf, si, k, qx, qy, w, bi[j, 1]):
                moved = True
        if moved:
            k = merge_around(sf, si, cnt[C_NSEG], k, fp[P_SIN_MERGE], fp[P_MERGE_DIST], gap)
    return k


@_jit
def _detect(
    e: int,
    fp: Any,
    ip: Any,
    cos_t: Any,
    sin_t: Any,
    cnt: Any,
    sf: Any,
    si: Any,
    be: Any,
    bi: Any,
) -> None:
    """Seed at buffered echo e; fit, split at gaps, push the well-supported runs, merge."""
    nx, ny, c = _seed_line(e, fp, ip, cos_t, sin_t, be, bi)
    if math.isnan(c):
        return
    cnt[C_SEEDS] += 1
    B = be.shape[0]
    idx = np.empty(B, np.int64)
    q = np.empty((B, 2))
    w = np.empty(B)
    m = 0
    for _ in range(2):  # gather on the line, refit by least squares, gather again
        m = _gather(nx, ny, c, fp, be, bi, idx, q, w)
        if m < ip[Q_NTHR]:
            return
        nx, ny, c = _fit(q, w, m)
    m = _gather(nx, ny, c, fp, be, bi, idx, q, w)
    t = np.empty(m)
    for i in range(m):
        t[i] = q[i, 0] * ny - q[i, 1] * nx
    order = np.argsort(t, kind="mergesort")
    lo = 0
    stamp = cnt[C_STAMP]
    for i in range(1, m + 1):
        if i < m and t[order[i]] - t[order[i - 1]] <= fp[P_GAP]:
            continue
        if i - lo >= ip[Q_NTHR]:  # a contiguous run: a segment
            k = cnt[C_NSEG]
            _new_row(sf, si, k, q, w, order, lo, i, stamp)
            cnt[C_NSEG] = k + 1
            cnt[C_CREATED] += 1
            for j in range(lo, i):
                bi[idx[order[j]], 0] = 0
            k = merge_around(sf, si, cnt[C_NSEG], k, fp[P_SIN_MERGE], fp[P_MERGE_DIST], fp[P_GAP])
            _absorb(k, fp, cnt, sf, si, be, bi)
        lo = i


@_jit
def process_echoes(
    E: Any,
    start: int,
    fp: Any,
    ip: Any,
    cos_t: Any,
    sin_t: Any,
    cnt: Any,
    sf: Any,
    si: Any,
    be: Any,
    bi: Any,
) -> tuple[int, int]:
    """Feed echoes ``E[start:]`` in order until done or out of segment rows.

    Each echo is first offered to the live segments (``assign_echo``; an end that moved
    triggers a merge check); an echo no segment explains enters the buffer and seeds a
    detection. Returns ``(i, status)``: the first echo not processed and ``DONE`` or
    ``NEED_ROWS`` (the caller makes room and calls again from i; the result is as if
    uninterrupted).
    """
    B = be.shape[0]
    room = B // max(1, ip[Q_NTHR]) + 1  # rows one detection can push at most
    for i in range(start, E.shape[0]):
        if cnt[C_NSEG] + room > sf.shape[0]:
            return i, NEED_ROWS
        cnt[C_STAMP] += 1
        stamp = cnt[C_STAMP]
        px, py, ox, oy, r, bx, by = E[i, 0], E[i, 1], E[i, 2], E[i, 3], E[i, 4], E[i, 5], E[i, 6]
        k, qx, qy, ci = assign_echo(
            px,
            py,
            ox,
            oy,
            r,
            bx,
            by,
            sf,
            si,
            cnt[C_NSEG],
            fp[P_TOL],
            fp[P_GAP],
            fp[P_COS_B],
            fp[P_SIN_B],
            fp[P_COS_INC],
            cnt[C_HINT],
        )
        cnt[C_HINT] = k
        if k >= 0:
            cnt[C_EXPLAINED] += 1
            w = echo_weight(r, ci, fp[P_SIG0], fp[P_SIGK], fp[P_SIGB])
            if seg_add(sf, si, k, qx, qy, w, stamp):
                k = merge_around(
                    sf, si, cnt[C_NSEG], k, fp[P_SIN_MERGE], fp[P_MERGE_DIST], fp[P_GAP]
                )
                _absorb(k, fp, cnt, sf, si, be, bi)
            continue
        e = cnt[C_HEAD]
        cnt[C_HEAD] = (e + 1) % B
        for f in range(7):
            be[e, f] = E[i, f]
        bi[e, 0] = 1
        bi[e, 1] = stamp
        cnt[C_BUFFERED] += 1
        _detect(e, fp, ip, cos_t, sin_t, cnt, sf, si, be, bi)
    return E.shape[0], DONE
