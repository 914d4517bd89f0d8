"""Echo support of the segments handed to the MPC: a segment is broken where no echo lies
on it over a stretch wider than the robot (E34).

Table 5.3 accepts a vote that extends a cell's segment by less than LThr (0.6 m), and ends
the segment at its outermost votes (Table 5.2): echoes of two posts, or of a post and a box,
that happen to line up become one wall across the gap between them, a gap the robot could
drive through (E25, E28). Carving (:mod:`.carve`) does not clear it: a beam aimed at the gap
echoes off the posts at its edges, at the phantom's own range.

What the echoes say is simpler: every echo the ring returned lies (within its noise) on
what reflected it. A stretch of a segment that no echo ever came from, longer than the
robot is wide, is a stretch the segment invented. The echoes are kept as the cells
(``cell_m`` square) they fell in, every echo since the start, as the Hough stack keeps
every segment; a point of a segment is supported when an echo lies in its cell or one of
the eight around it (within 1.5 cells). Unsupported runs longer than ``gap_m`` are cut out;
the supported pieces are kept whole (ends included), pieces shorter than
:data:`~.carve.MIN_PIECE_M` dropped.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
from numpy.typing import NDArray

from ..geometry import FloatArray
from .carve import MIN_PIECE_M

__all__ = ["EchoCells", "split_unsupported"]

_SPAN = 1 << 31  # cell indices are offset into [0, 2^32): one int64 key per cell


class EchoCells:
    """The cells the echoes of the last ``sweeps`` sweeps fell in (all sweeps: None), a
    sorted set of int64 keys.

    Parameters
    ----------
    cell_m : side of a cell [m]
    sweeps : how many of the latest :meth:`add` calls count (None: every one)
    """

    def __init__(self, cell_m: float, sweeps: int | None = None) -> None:
        self.cell_m = float(cell_m)
        self._keys: NDArray[np.int64] = np.zeros(0, dtype=np.int64)
        self._recent: deque[NDArray[np.int64]] | None = (
            deque(maxlen=sweeps) if sweeps is not None else None
        )

    def __len__(self) -> int:
        return int(self._keys.size)

    def keys(self, points: FloatArray) -> NDArray[np.int64]:
        """The key of the cell of each point (P, 2) [m]."""
        ij = np.floor(np.asarray(points, dtype=float).reshape(-1, 2) / self.cell_m)
        ij = ij.astype(np.int64) + _SPAN
        return np.asarray(ij[:, 0] * (2 * _SPAN) + ij[:, 1], dtype=np.int64)

    def add(self, points: FloatArray) -> None:
        """Remember the cells of one sweep's finite echoes (P, 2) [m]; a sweep without any
        counts too (it ages the window)."""
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        keys = self.keys(pts[np.all(np.isfinite(pts), axis=1)])
        if self._recent is None:
            self._keys = np.union1d(self._keys, keys)
        else:
            self._recent.append(keys)
            self._keys = np.unique(np.concatenate(list(self._recent)))

    def supported(self, points: FloatArray) -> NDArray[np.bool_]:
        """Whether an echo fell in the cell of each point (P, 2) or one of its 8 neighbours."""
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        if self._keys.size == 0 or pts.shape[0] == 0:
            return np.zeros(pts.shape[0], dtype=bool)
        base = self.keys(pts)
        near = np.zeros(pts.shape[0], dtype=bool)
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                near |= np.isin(base + di * (2 * _SPAN) + dj, self._keys, assume_unique=False)
        return near


def split_unsupported(segments: FloatArray, cells: EchoCells, gap_m: float) -> FloatArray:
    """The segments (S, 4) [m] with every run longer than ``gap_m`` [m] that no echo of
    ``cells`` supports cut out (module notes, E34); zero-length segments (points) pass."""
    segs = np.asarray(segments, dtype=float).reshape(-1, 4)
    if segs.shape[0] == 0:
        return segs.copy()
    step = 0.5 * cells.cell_m
    out: list[FloatArray] = []
    for s in segs:
        a, b = s[:2], s[2:]
        length = float(np.hypot(*(b - a)))
        if length <= gap_m:  # nothing in it can be a gap wider than the robot
            out.append(s[None, :])
            continue
        n = max(2, math.ceil(length / step) + 1)
        t = np.linspace(0.0, 1.0, n)
        ok = cells.supported(a + t[:, None] * (b - a))
        out.append(_pieces(a, b, t, ok, gap_m / length))
    return np.vstack(out) if out else np.zeros((0, 4))


def _pieces(
    a: FloatArray, b: FloatArray, t: FloatArray, ok: NDArray[np.bool_], gap: float
) -> FloatArray:
    """The parts of segment a-b between the unsupported runs of t longer than ``gap`` (a
    share of the length); the whole segment when there is none."""
    cuts: list[tuple[float, float]] = []  # (start, end) of each long unsupported run
    i, n = 0, t.size
    while i < n:
        if ok[i]:
            i += 1
            continue
        j = i
        while j < n and not ok[j]:
            j += 1
        lo, hi = t[i - 1] if i > 0 else 0.0, t[j] if j < n else 1.0
        if hi - lo > gap:
            cuts.append((t[i] if i > 0 else 0.0, t[j - 1] if j < n else 1.0))
        i = j
    if not cuts:
        return np.concatenate([a, b])[None, :]
    keep, start = [], 0.0
    for lo, hi in cuts:
        keep.append((start, lo))
        start = hi
    keep.append((start, 1.0))
    length = float(np.hypot(*(b - a)))
    rows = [
        np.concatenate([a + lo * (b - a), a + hi * (b - a)])
        for lo, hi in keep
        if (hi - lo) * length >= MIN_PIECE_M
    ]
    return np.array(rows) if rows else np.zeros((0, 4))
