"""Split-and-merge line extraction on an ordered point sequence: the baseline of the benchmark.

The classic algorithm (Pavlidis and Horowitz, 1974; compared for 2D laser scans by Nguyen et
al., 2005): cut the sequence where consecutive points are farther apart than ``max_gap_m``,
split each run recursively at the point farthest from the chord while that distance exceeds
``threshold_m``, merge neighbouring pieces whose union still fits a line within the
threshold, and end each piece at the projections of its first and last points on its
total-least-squares line. Unlike Table 5.3 it needs the points in scan order, and it works
one scan (or one window) at a time, with no memory between calls.
"""

from __future__ import annotations

from itertools import pairwise

import numpy as np

from ..geometry import FloatArray

__all__ = ["split_and_merge"]


def _chord_distance(p: FloatArray) -> FloatArray:
    """Distance of each point of p (n, 2) to the line through p[0] and p[-1] [m]."""
    d = p[-1] - p[0]
    length = float(np.hypot(d[0], d[1]))
    rel = p - p[0]
    if length < 1e-12:
        return np.asarray(np.hypot(rel[:, 0], rel[:, 1]))
    return np.asarray(np.abs(rel[:, 0] * d[1] - rel[:, 1] * d[0]) / length)


def _fit(p: FloatArray) -> tuple[FloatArray, FloatArray, float]:
    """Total-least-squares line of p: (centroid, unit direction, largest residual [m])."""
    c = p.mean(axis=0)
    q = p - c
    _, _, vt = np.linalg.svd(q, full_matrices=False)
    u = vt[0]
    resid = np.abs(q @ np.array([-u[1], u[0]]))
    return c, u, float(resid.max())


def _segment(p: FloatArray) -> FloatArray:
    c, u, _ = _fit(p)
    a = c + ((p[0] - c) @ u) * u
    b = c + ((p[-1] - c) @ u) * u
    return np.concatenate((a, b))


def split_and_merge(
    points: FloatArray, *, threshold_m: float = 0.04, min_points: int = 10, max_gap_m: float = 0.6
) -> FloatArray:
    """Segments of an ordered point sequence by split-and-merge.

    Parameters
    ----------
    points : (N, 2) [m] in acquisition order (e.g. beam order of one scan); NaN rows are
        dropped
    threshold_m : largest distance of a point from its segment's chord (split) or fitted
        line (merge) [m]; the default is Res_rho of Table 6.2
    min_points : pieces with fewer points are dropped (NThr of Table 6.2 by default)
    max_gap_m : consecutive points farther apart start a new run (LThr by default) [m]

    Returns
    -------
    (S, 4) segments ``x1, y1, x2, y2`` [m], in sequence order.
    """
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    p = p[np.isfinite(p).all(axis=1)]
    if p.shape[0] < max(2, min_points):
        return np.zeros((0, 4))
    step = np.hypot(*np.diff(p, axis=0).T)
    cuts = np.concatenate(([0], np.nonzero(step > max_gap_m)[0] + 1, [p.shape[0]]))
    out: list[FloatArray] = []
    for lo, hi in pairwise(cuts):
        if hi - lo < max(2, min_points):
            continue
        pieces: list[tuple[int, int]] = []
        todo = [(int(lo), int(hi))]
        while todo:  # split, depth first so that pieces come out in order
            i, j = todo.pop()
            d = _chord_distance(p[i:j])
            k = int(np.argmax(d))
            if d[k] > threshold_m and 0 < k < j - i - 1:
                todo.append((i + k, j))
                todo.append((i, i + k + 1))
            else:
                pieces.append((i, j))
        merged: list[tuple[int, int]] = []
        for i, j in pieces:  # merge neighbours whose union is still a line
            if merged and _fit(p[merged[-1][0] : j])[2] <= threshold_m:
                merged[-1] = (merged[-1][0], j)
            else:
                merged.append((i, j))
        out.extend(_segment(p[i:j]) for i, j in merged if j - i >= min_points)
    return np.array(out).reshape(-1, 4)
