"""Compiled collision kernels of the MPC problem: the obstacle terms of (4.23) and (5.18).

Point constraints (4.18), segment constraints with the exact clamped distance (E17) or the
thesis's smoothed blend (5.14)-(5.19) (E9, E10), the per-step selection of the nearest
obstacles for the SQP, and the culling of the map. Scalar loops throughout (numba).
"""

from __future__ import annotations

import math

import numpy as np

from ..._jit import jit
from ...geometry import FloatArray, segment_projection_xy
from ._data import IntArray, ProblemArrays, Workspace

__all__: list[str] = []


@jit
def _distance(
    px: float, py: float, o: FloatArray, segments: bool, thesis: bool, sharp: float
) -> tuple[float, float, float]:
    """Distance to one obstacle and its gradient in p: (4.18), (5.14)-(5.17), (5.19); E10, E17.

    o is a point (2,) or, with ``segments``, a segment (4,). Segments use the exact clamped
    distance unless ``thesis`` (the blend (5.19), E17).
    """
    if not segments or (o[0] - o[2]) ** 2 + (o[1] - o[3]) ** 2 <= 1e-18:
        ex, ey = (px - o[0], py - o[1]) if not segments else (px - o[2], py - o[3])
        d = math.hypot(ex, ey)
        return (d, ex / d, ey / d) if d > 1e-12 else (d, 1.0, 0.0)
    if not thesis:
        _, ex, ey = segment_projection_xy(px, py, o[0], o[1], o[2], o[3])
        d = math.hypot(ex, ey)
        return (d, ex / d, ey / d) if d > 1e-12 else (d, -(o[1] - o[3]), o[0] - o[2])
    ux, uy = o[0] - o[2], o[1] - o[3]  # P1 - P2
    L2 = ux * ux + uy * uy
    r = ((px - o[2]) * ux + (py - o[3]) * uy) / L2  # (5.12) unclamped, E10: 1 at P1, 0 at P2
    d1 = max(math.hypot(px - o[0], py - o[1]), 1e-12)
    d2 = max(math.hypot(px - o[2], py - o[3]), 1e-12)
    a, b = o[1] - o[3], o[2] - o[0]  # (5.17), E9
    nab = math.sqrt(a * a + b * b)
    lin = a * px + b * py + o[3] * o[0] - o[1] * o[2]
    dn, sg = abs(lin) / nab, (1.0 if lin >= 0.0 else -1.0) / nab
    u1 = 0.5 + math.atan(sharp * (r - 1.0)) / math.pi
    u2 = 0.5 + math.atan(-sharp * r) / math.pi
    u0 = 0.5 + math.atan(sharp * r) / math.pi
    du1 = sharp / (math.pi * (1.0 + (sharp * (r - 1.0)) ** 2))
    du2 = sharp / (math.pi * (1.0 + (sharp * r) ** 2))
    d = d1 * u1 + d2 * u2 + dn * (u0 - u1)
    dr = d1 * du1 - d2 * du2 + dn * (du2 - du1)
    gx = (px - o[0]) / d1 * u1 + (px - o[2]) / d2 * u2 + sg * a * (u0 - u1) + dr * ux / L2
    gy = (py - o[1]) / d1 * u1 + (py - o[3]) / d2 * u2 + sg * b * (u0 - u1) + dr * uy / L2
    return d, gx, gy


@jit
def _collision(
    pb: ProblemArrays, ws: Workspace, n_sel: int, sel_extra: float, vals: FloatArray,
    rows: FloatArray, row_step: IntArray, row_obst: IntArray, maxviol: FloatArray,
    with_rows: bool,
) -> int:  # fmt: skip
    """Collision constraints ``r_ij - d(p_i, o_j) <= s_i`` (4.18)/(5.18), E8, for every step;
    ``r_ij = pb.radius[i, j]``, r itself unless the obstacle is held at what braking keeps
    (E33).

    maxviol : (k,) ``max_j (r_ij - d)`` over the obstacles nearer than ``r + sel_extra`` (the
    exact check; -inf if none: obstacles are sorted by their distance d0 to the start, and
    ``d >= d0 - |p_i - p_0|`` stops the scan; not for the thesis blend). With ``with_rows``
    the n_sel (>= 1) nearest obstacles within ``r + sel_extra`` of each step's position give
    rows: vals (r - d), rows (gradient in z), row_step, row_obst (obstacle index). Returns
    the number of rows.
    """
    obst, prm, d0 = pb.obstacles, pb.prm, pb.obstacle_d0
    states, jac = ws.states, ws.jac
    radius, thesis, segments, sharp = prm.radius_m, prm.thesis_distance, prm.segments, prm.sharpness
    rad = pb.radius  # each at most r: the scan's stopping bound below still holds
    k, nz = states.shape[0] - 1, jac.shape[2]
    n = 0
    best_d, best_x, best_y = np.empty(n_sel), np.empty(n_sel), np.empty(n_sel)
    best_j = np.empty(n_sel, dtype=np.int64)
    for i in range(k):
        px, py = states[i + 1, 0], states[i + 1, 1]
        moved = math.hypot(px - states[0, 0], py - states[0, 1])
        maxviol[i] = -np.inf
        cnt = 0
        for j in range(obst.shape[0]):
            if not thesis and d0[j] - moved > radius + max(sel_extra, 0.0):
                break  # sorted by d0 and d >= d0 - moved: no nearer obstacle follows
            d, gx, gy = _distance(px, py, obst[j], segments, thesis, sharp)
            maxviol[i] = max(maxviol[i], rad[i, j] - d)
            if not with_rows or d > radius + sel_extra or (cnt == n_sel and d >= best_d[cnt - 1]):
                continue
            pos = min(cnt, n_sel - 1)  # insertion into the sorted buffer of the nearest
            while pos > 0 and best_d[pos - 1] > d:
                best_d[pos], best_x[pos] = best_d[pos - 1], best_x[pos - 1]
                best_y[pos], best_j[pos] = best_y[pos - 1], best_j[pos - 1]
                pos -= 1
            best_d[pos], best_x[pos], best_y[pos], best_j[pos] = d, gx, gy, j
            cnt = min(cnt + 1, n_sel)
        for c in range(cnt):
            vals[n] = rad[i, best_j[c]] - best_d[c]
            for q in range(nz):
                rows[n, q] = -(best_x[c] * jac[i + 1, 0, q] + best_y[c] * jac[i + 1, 1, q])
            row_step[n], row_obst[n] = i, best_j[c]
            n += 1
    return n


@jit
def _step_distances(pb: ProblemArrays, states: FloatArray, out: FloatArray) -> None:
    """``d(p_i, o_j)`` (k, N) of the predicted positions ``states[1:]`` to every obstacle:
    the distance of (4.18)/(5.18) (E10, E17), for the floor of E33."""
    prm = pb.prm
    for i in range(out.shape[0]):
        for j in range(out.shape[1]):
            out[i, j] = _distance(
                states[i + 1, 0], states[i + 1, 1], pb.obstacles[j], prm.segments,
                prm.thesis_distance, prm.sharpness,
            )[0]  # fmt: skip


@jit
def _collision_rows_at(
    pb: ProblemArrays, ws: Workspace, n_rows: int, row_step: IntArray, row_obst: IntArray,
    out: FloatArray,
) -> None:  # fmt: skip
    """``r_ij - d`` of given (step, obstacle) rows at the prediction in ws (4.18)/(5.18), E33."""
    obst, prm, states = pb.obstacles, pb.prm, ws.states
    for n in range(n_rows):
        i, j = row_step[n], row_obst[n]
        d, _gx, _gy = _distance(
            states[i + 1, 0], states[i + 1, 1], obst[j], prm.segments, prm.thesis_distance,
            prm.sharpness,
        )  # fmt: skip
        out[n] = pb.radius[i, j] - d


@jit
def _cull_kernel(
    o: FloatArray, is_points: bool, cx: float, cy: float, reach: float, keep: IntArray,
    dist: FloatArray,
) -> int:  # fmt: skip
    """Indices (into keep) and distances of the obstacles within reach (E10).

    A branchless pass keeps the boxes within reach, then the exact clamped distance decides.
    """
    m = 0
    for j in range(o.shape[0]):  # branchless bounding-box pass (unpredictable branches)
        x1, y1 = o[j, 0], o[j, 1]
        x2, y2 = (o[j, 2], o[j, 3]) if not is_points else (x1, y1)
        gap = max(min(x1, x2) - cx, cx - max(x1, x2), min(y1, y2) - cy, cy - max(y1, y2))
        keep[m] = j
        m += gap <= reach
    n = 0
    for c in range(m):  # exact distances of the candidates
        j = keep[c]
        x1, y1 = o[j, 0], o[j, 1]
        x2, y2 = (o[j, 2], o[j, 3]) if not is_points else (x1, y1)
        if not (
            math.isfinite(x1) and math.isfinite(y1) and math.isfinite(x2) and math.isfinite(y2)
        ):
            continue
        _, ox, oy = segment_projection_xy(cx, cy, x1, y1, x2, y2)
        d = math.hypot(ox, oy)
        if d <= reach:
            keep[n], dist[n] = j, d
            n += 1
    return n


@jit
def _cull_sorted(
    o: FloatArray, extra: FloatArray, is_points: bool, cx: float, cy: float, reach: float
) -> tuple[FloatArray, FloatArray]:  # fmt: skip
    """The rows of o, then of extra, within reach of (cx, cy) (:func:`_cull_kernel`, E10),
    sorted by that distance, ties in row order (a stable sort); returns (obstacles,
    distances [m]). ``extra``: the unseen arc (E21), as if the observation held it."""
    cols, m = o.shape[1], o.shape[0]
    both = np.empty((m + extra.shape[0], cols))
    for j in range(both.shape[0]):
        for c in range(cols):
            both[j, c] = o[j, c] if j < m else extra[j - m, c]
    keep, dist = np.empty(both.shape[0], np.int64), np.empty(both.shape[0])
    n = _cull_kernel(both, is_points, cx, cy, reach, keep, dist)
    order = np.argsort(dist[:n], kind="mergesort")
    culled, d0 = np.empty((n, cols)), np.empty(n)
    for r in range(n):
        d0[r] = dist[order[r]]
        for c in range(cols):
            culled[r, c] = both[keep[order[r]], c]
    return culled, d0
