"""Compiled per-point kernels of the incremental Hough segment extractor (Table 5.3).

These are the inner loops of :class:`mpcteleop.mapping.hough.HoughMapper`; read that module
first. They are plain Python on scalars and arrays compiled by numba: a numpy version
vectorised over the 90 theta bins measured about 160 us a point on the project's 2-core
machine (its per-call overhead dominates at that size), these about 1 us a point on real
logs, where most points are discarded at line 1, and 10 us when every point votes.
``math.floor`` returns an int in Python and in numba alike.

Layout of the state arrays (all owned by ``HoughState``):

* cells, an open-addressing hash table keyed by ``rho_bin * n_theta + theta_bin``:
  ``cint`` (C, 3) int64 rows of key (``EMPTY`` = free), accumulator and clock of the last
  hit, ``cf`` (C, 10) float rows of P1 (0:2), P2 (2:4), LE (4:6), RE (6:8), Rd (8), Ld (9)
  (rows, so that a cell costs two cache misses, not five);
* ``ready`` (C,): slots whose accumulator reached NThr, the only candidates of line 31;
* the stack: ``segs`` (S, 4) ``LE, RE`` [m], ``skeys`` (S,) the cell each came from;
* a uniform grid over the stack for line 1: hash ``gkeys``/``ghead`` (G,) of grid cells,
  each the head of a linked list ``eseg``/``enext`` (E,) of segment ids;
* ``cnt`` (int64 counters): see the ``C_*`` indices of ``_stack_grid``.

The kernels take them as three named tuples: :class:`HoughSettings` (constants),
:class:`Cells` (the accumulator) and :class:`._stack_grid.Stack` (the stack and its grid).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .._jit import jit as _jit
from ..geometry import FloatArray, segment_projection_xy
from ._stack_grid import (
    C_CLOCK,
    C_DISCARDED,
    C_INDEXED,
    C_LIVE,
    C_READY,
    C_SEGS,
    EMPTY,
    MIX,
    IntArray,
    Stack,
    on_stack,
    register_segment,
    seg_dist2,
)

__all__ = [
    "DONE",
    "NEED_EVICT",
    "NEED_INDEX",
    "NEED_STACK",
    "Cells",
    "HoughSettings",
    "process_points",
    "rebuild_cells",
]

# Status codes returned by process_points with the index of the next point to process.
DONE, NEED_EVICT, NEED_STACK, NEED_INDEX = 0, 1, 2, 3
_MAX_UNINDEXED = 16  # segments checked one by one before the caller grows the grid

_LOW62 = (1 << 62) - 1


class HoughSettings(NamedTuple):
    """The constants of one extractor (Table 6.2, E11).

    cos_t, sin_t : (n_theta,) of the theta bins; inv_res_rho : 1 / Res_rho [1/m]
    lthr2 : LThr^2 [m^2]; tol : the line-1 tolerance [m]; cell_m : the grid's side [m]
    n_thr : NThr; max_live : most cells held; clear_explained : see ``HoughMapper``
    """

    cos_t: FloatArray
    sin_t: FloatArray
    inv_res_rho: float
    lthr2: float
    tol: float
    cell_m: float
    n_thr: int
    max_live: int
    clear_explained: bool


class Cells(NamedTuple):
    """The accumulator (module notes): cnt the counters (shared with the stack), cint (C, 3)
    key, accumulator and clock, cf (C, 10) the points of each cell, ready (C,)."""

    cnt: IntArray
    cint: IntArray
    cf: FloatArray
    ready: IntArray


@_jit
def _cell_slot(cint: IntArray, rb: int, t: int, n_theta: int) -> int:
    """Slot of cell (theta bin t, rho bin rb), key ``rb * n_theta + t``, or the free slot.

    Cells of one theta bin and 8 consecutive rho bins hash to one block of 8 slots, so the
    cells that consecutive points of a wall hit share cache lines.
    """
    mask = cint.shape[0] - 1
    key = rb * n_theta + t
    blk = (rb >> 3) * n_theta + t
    h = ((blk ^ (blk >> 16)) * MIX) & _LOW62
    h = (((h ^ (h >> 29)) << 3) | (rb & 7)) & mask
    while cint[h, 0] != key and cint[h, 0] != EMPTY:
        h = (h + 1) & mask
    return int(h)


@_jit
def _vote(px: float, py: float, h: int, lthr2: float, cint: IntArray, cf: FloatArray) -> None:
    """Table 5.3 lines 6-29 for one cell; Prod and the slack variables as in E12."""
    a = cint[h, 1]
    if a == 0:  # lines 6-9
        cint[h, 1] = 1
        cf[h, 0] = px
        cf[h, 1] = py
        cf[h, 4] = px
        cf[h, 5] = py
        cf[h, 6] = px  # RE = LE until a second point arrives (read only once Acc >= 2)
        cf[h, 7] = py
    elif a == 1:  # lines 10-17: compare with the cell's first point, LE = P1 (E11)
        dx = px - cf[h, 4]
        dy = py - cf[h, 5]
        d2 = dx * dx + dy * dy
        if d2 < lthr2:
            cint[h, 1] = 2
            cf[h, 2] = px
            cf[h, 3] = py
            cf[h, 6] = px
            cf[h, 7] = py
            cf[h, 8] = d2  # Rd = (P2 - P1).(P2 - P1)
            cf[h, 9] = 0.0  # Ld
    else:  # lines 18-29: distance to the cell's current segment [LE, RE] (E11)
        _, qx, qy = segment_projection_xy(px, py, cf[h, 4], cf[h, 5], cf[h, 6], cf[h, 7])
        if qx * qx + qy * qy < lthr2:
            cint[h, 1] = a + 1
            prod = (px - cf[h, 0]) * (cf[h, 2] - cf[h, 0]) + (py - cf[h, 1]) * (cf[h, 3] - cf[h, 1])
            if prod > cf[h, 8]:
                cf[h, 8] = prod
                cf[h, 6] = px
                cf[h, 7] = py
            elif prod < cf[h, 9]:
                cf[h, 9] = prod
                cf[h, 4] = px
                cf[h, 5] = py


@_jit
def _misalignment(h: int, n_theta: int, cint: IntArray, cf: FloatArray) -> float:
    """|(RE - LE) . n_theta| of a cell: zero when its segment lies along the cell's line."""
    t = cint[h, 0] % n_theta
    theta = math.pi * t / n_theta
    return float(
        abs((cf[h, 6] - cf[h, 4]) * math.cos(theta) + (cf[h, 7] - cf[h, 5]) * math.sin(theta))
    )


@_jit
def _unready(h: int, cnt: IntArray, ready: IntArray) -> None:
    """Drop slot ``h`` from the ready list, if it is there."""
    last = cnt[C_READY] - 1
    for j in range(last + 1):
        if ready[j] == h:
            ready[j] = ready[last]
            cnt[C_READY] = last
            return


@_jit
def _clear_explained(
    k: int, hs: HoughSettings, cells: Cells, segs: FloatArray, q: FloatArray
) -> None:
    """Clear the cells on the curves of the points ``q`` (m, 2) lying wholly on segment k.

    A cell is cleared when its LE and (once it has two points) its RE lie within ``tol`` of
    the new segment: its evidence is explained by that segment, so the votes are withdrawn,
    as the progressive probabilistic Hough transform does after each detection.
    """
    cint, cf = cells.cint, cells.cf
    n_theta = hs.cos_t.shape[0]
    tol2 = hs.tol * hs.tol
    s = segs[k]
    for i in range(q.shape[0]):
        for t in range(n_theta):
            rb = math.floor((q[i, 0] * hs.cos_t[t] + q[i, 1] * hs.sin_t[t]) * hs.inv_res_rho + 0.5)
            h = _cell_slot(cint, rb, t, n_theta)
            a = cint[h, 1]
            if cint[h, 0] == EMPTY or a == 0:
                continue
            if seg_dist2(cf[h, 4], cf[h, 5], s) <= tol2 and (
                a < 2 or seg_dist2(cf[h, 6], cf[h, 7], s) <= tol2
            ):
                cint[h, 1] = 0
                _unready(h, cells.cnt, cells.ready)


@_jit
def _best_ready(n_theta: int, cells: Cells) -> int:
    """Table 5.3 line 31 among the cells whose accumulator reached NThr: the slot of cell*.

    Ties of the largest accumulator go to the longest [LE, RE], then to the cell whose line
    is best aligned with [LE, RE], then to the smallest key.
    """
    cnt, cint, cf, ready = cells
    best = ready[0]
    for j in range(1, cnt[C_READY]):
        h = ready[j]
        if cint[h, 1] != cint[best, 1]:
            if cint[h, 1] > cint[best, 1]:
                best = h
            continue
        len2 = (cf[h, 6] - cf[h, 4]) ** 2 + (cf[h, 7] - cf[h, 5]) ** 2
        len2b = (cf[best, 6] - cf[best, 4]) ** 2 + (cf[best, 7] - cf[best, 5]) ** 2
        if len2 != len2b:
            if len2 > len2b:
                best = h
            continue
        mis = _misalignment(h, n_theta, cint, cf)
        misb = _misalignment(best, n_theta, cint, cf)
        if mis < misb or (mis == misb and cint[h, 0] < cint[best, 0]):
            best = h
    return int(best)


@_jit
def _push_best(hs: HoughSettings, cells: Cells, st: Stack) -> None:
    """Table 5.3 lines 31-36 on the cells whose accumulator reached NThr: push cell*'s
    [LE, RE] and clear it. With ``clear_explained`` the cells explained by the new segment
    are cleared too (see ``_clear_explained``)."""
    cnt, cint, cf = cells.cnt, cells.cint, cells.cf
    h = _best_ready(hs.cos_t.shape[0], cells)
    k = cnt[C_SEGS]
    st.segs[k, 0] = cf[h, 4]
    st.segs[k, 1] = cf[h, 5]
    st.segs[k, 2] = cf[h, 6]
    st.segs[k, 3] = cf[h, 7]
    st.skeys[k] = cint[h, 0]
    cnt[C_SEGS] = k + 1
    if cnt[C_INDEXED] == k and register_segment(k, st, hs.tol, hs.cell_m):
        cnt[C_INDEXED] = k + 1
    cint[h, 1] = 0  # line 35: clear cell* (its slot stays, free to be hit again)
    _unready(h, cnt, cells.ready)
    if hs.clear_explained:
        q = np.empty((4, 2))
        for j in range(4):
            q[j, 0] = cf[h, 2 * j]
            q[j, 1] = cf[h, 2 * j + 1]
        _clear_explained(k, hs, cells, st.segs, q)


@_jit
def process_points(
    points: FloatArray, start: int, hs: HoughSettings, cells: Cells, st: Stack
) -> tuple[int, int]:
    """Run Table 5.3 on ``points[start:]`` in order until done or out of room.

    Returns ``(i, status)``: the index of the first point not processed and ``DONE``,
    ``NEED_EVICT`` (the cell table is full), ``NEED_STACK`` (the stack is full) or
    ``NEED_INDEX`` (the grid over the stack is full). The caller makes room and calls again
    from ``i``; the result is as if uninterrupted.
    """
    cnt, cint, cf, ready = cells
    cos_t, sin_t, n_theta = hs.cos_t, hs.sin_t, hs.cos_t.shape[0]
    tol2 = hs.tol * hs.tol
    for i in range(start, points.shape[0]):
        if cnt[C_LIVE] + n_theta > hs.max_live:
            return i, NEED_EVICT
        if cnt[C_SEGS] >= st.segs.shape[0]:
            return i, NEED_STACK
        if cnt[C_SEGS] - cnt[C_INDEXED] > _MAX_UNINDEXED:
            return i, NEED_INDEX
        px = points[i, 0]
        py = points[i, 1]
        if not (math.isfinite(px) and math.isfinite(py)):
            continue  # no echo
        if on_stack(px, py, tol2, hs.cell_m, st):
            cnt[C_DISCARDED] += 1  # line 1: terminate
            continue
        cnt[C_CLOCK] += 1
        clock = cnt[C_CLOCK]
        for t in range(n_theta):  # lines 3-4: the cells the curve (5.6) crosses
            rb = math.floor((px * cos_t[t] + py * sin_t[t]) * hs.inv_res_rho + 0.5)
            key = rb * n_theta + t
            h = _cell_slot(cint, rb, t, n_theta)
            if cint[h, 0] == EMPTY:
                cint[h, 0] = key
                cint[h, 1] = 0
                cnt[C_LIVE] += 1
            cint[h, 2] = clock
            before = cint[h, 1]
            _vote(px, py, h, hs.lthr2, cint, cf)
            if before < hs.n_thr <= cint[h, 1]:
                ready[cnt[C_READY]] = h
                cnt[C_READY] += 1
        if cnt[C_READY] > 0:  # line 31: only these cells can hold n_max >= NThr
            _push_best(hs, cells, st)
    return points.shape[0], DONE


@_jit
def rebuild_cells(keep_after: int, n_thr: int, n_theta: int, cells: Cells) -> None:
    """Evict the cells last hit at or before clock ``keep_after`` (those that are not ready).

    Rehashes the survivors in place (open addressing cannot delete otherwise) and rebuilds
    the ready list.
    """
    cnt, cint, cf, ready = cells
    n = 0
    for h in range(cint.shape[0]):
        if cint[h, 0] != EMPTY and (cint[h, 2] > keep_after or cint[h, 1] >= n_thr):
            n += 1
    keys = np.empty(n, np.int64)
    acc = np.empty(n, np.int64)
    last = np.empty(n, np.int64)
    f = np.empty((n, cf.shape[1]), np.float64)
    j = 0
    for h in range(cint.shape[0]):
        if cint[h, 0] != EMPTY and (cint[h, 2] > keep_after or cint[h, 1] >= n_thr):
            keys[j] = cint[h, 0]
            acc[j] = cint[h, 1]
            last[j] = cint[h, 2]
            f[j] = cf[h]
            j += 1
    cint[:, 0] = EMPTY
    cnt[C_READY] = 0
    for j in range(n):
        t = keys[j] % n_theta
        h = _cell_slot(cint, (keys[j] - t) // n_theta, t, n_theta)
        cint[h, 0] = keys[j]
        cint[h, 1] = acc[j]
        cint[h, 2] = last[j]
        cf[h] = f[j]
        if acc[j] >= n_thr:
            ready[cnt[C_READY]] = h
            cnt[C_READY] += 1
    cnt[C_LIVE] = n
