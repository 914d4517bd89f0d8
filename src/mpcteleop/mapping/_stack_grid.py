"""The stack's spatial index for Table 5.3 line 1, and the shared layout of the state.

Line 1 asks whether a new point lies within the tolerance of any stored segment (E11). The
stack can hold thousands of segments on a long run, so each segment is put in every cell of
a uniform grid that its bounding box, grown by the tolerance, overlaps: any point within
the tolerance of the segment lies in one of those cells, so looking at the segments of the
point's own grid cell is exact. The grid is an open-addressing hash (``gkeys``, ``ghead``)
of linked lists of segment ids (``eseg``, ``enext``); segments the grid has no room for yet
(``cnt[C_INDEXED]`` up to ``cnt[C_SEGS]``) are checked one by one until the caller grows it.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from .._jit import jit as _jit
from ..geometry import FloatArray
from ..geometry import point_segment_distance2_xy as seg_dist2

__all__ = [
    "C_CLOCK",
    "C_DISCARDED",
    "C_ENTRIES",
    "C_GLIVE",
    "C_INDEXED",
    "C_LIVE",
    "C_READY",
    "C_SEGS",
    "EMPTY",
    "MIX",
    "N_COUNTERS",
    "IntArray",
    "Stack",
    "on_stack",
    "register_pending",
    "register_segment",
    "seg_dist2",
    "slot",
]

EMPTY = np.iinfo(np.int64).min  # a free slot of a hash table

# Indices into the int64 counter array ``cnt`` of the extractor's state.
C_LIVE, C_CLOCK, C_READY, C_SEGS, C_INDEXED, C_ENTRIES, C_GLIVE, C_DISCARDED = range(8)
N_COUNTERS = 8

MIX = -7046029254386353131  # 0x9E3779B97F4A7C15 as a signed 64-bit integer
_LOW62 = (1 << 62) - 1

IntArray = NDArray[np.int64]


class Stack(NamedTuple):
    """The stack of Table 5.3 and its grid, as the kernels take them.

    segs : (S, 4) ``LE, RE`` of each stored segment [m]; skeys : (S,) the cell it came from
    cnt : the extractor's counters (the ``C_*`` indices), shared with the accumulator
    gkeys, ghead : (G,) the grid's hash of cells and the first entry of each cell's list
    eseg, enext : (E,) the lists' entries: a segment id and the next entry (-1 ends a list)
    """

    segs: FloatArray
    skeys: IntArray
    cnt: IntArray
    gkeys: IntArray
    ghead: IntArray
    eseg: IntArray
    enext: IntArray


@_jit
def slot(keys: IntArray, key: int) -> int:
    """Slot of ``key`` in the open-addressing table ``keys``, or the free slot to put it in."""
    mask = keys.shape[0] - 1
    h = ((key ^ (key >> 16)) * MIX) & _LOW62  # same low bits with or without wrap-around
    h = (h ^ (h >> 29)) & mask
    while keys[h] != key and keys[h] != EMPTY:
        h = (h + 1) & mask
    return int(h)


@_jit
def register_segment(k: int, st: Stack, tol: float, cell_m: float) -> bool:
    """Put stack segment ``k`` in every grid cell its box grown by ``tol`` overlaps.

    Returns False, changing nothing, when the grid or the entry list lacks room.
    """
    s, cnt = st.segs[k], st.cnt
    x0 = math.floor((min(s[0], s[2]) - tol) / cell_m)
    x1 = math.floor((max(s[0], s[2]) + tol) / cell_m)
    y0 = math.floor((min(s[1], s[3]) - tol) / cell_m)
    y1 = math.floor((max(s[1], s[3]) + tol) / cell_m)
    need = (x1 - x0 + 1) * (y1 - y0 + 1)
    if cnt[C_ENTRIES] + need > st.eseg.shape[0] or 2 * (cnt[C_GLIVE] + need) > st.gkeys.shape[0]:
        return False
    for gx in range(x0, x1 + 1):
        for gy in range(y0, y1 + 1):
            key = (gx << 32) + gy
            h = slot(st.gkeys, key)
            if st.gkeys[h] == EMPTY:
                st.gkeys[h] = key
                st.ghead[h] = -1
                cnt[C_GLIVE] += 1
            e = cnt[C_ENTRIES]
            st.eseg[e] = k
            st.enext[e] = st.ghead[h]
            st.ghead[h] = e
            cnt[C_ENTRIES] = e + 1
    return True


@_jit
def on_stack(px: float, py: float, tol2: float, cell_m: float, st: Stack) -> bool:
    """Table 5.3 line 1: is P_new within the tolerance of a stored segment (E11)?"""
    key = (math.floor(px / cell_m) << 32) + math.floor(py / cell_m)
    h = slot(st.gkeys, key)
    if st.gkeys[h] == key:
        e = st.ghead[h]
        while e >= 0:
            if seg_dist2(px, py, st.segs[st.eseg[e]]) <= tol2:
                return True
            e = st.enext[e]
    for k in range(st.cnt[C_INDEXED], st.cnt[C_SEGS]):
        if seg_dist2(px, py, st.segs[k]) <= tol2:
            return True
    return False


@_jit
def register_pending(st: Stack, tol: float, cell_m: float) -> bool:
    """Register the stack's segments not yet in the grid, in order; False if out of room."""
    cnt = st.cnt
    while cnt[C_INDEXED] < cnt[C_SEGS]:
        if not register_segment(cnt[C_INDEXED], st, tol, cell_m):
            return False
        cnt[C_INDEXED] += 1
    return True
