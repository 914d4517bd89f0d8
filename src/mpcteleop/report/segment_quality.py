"""Quality of extracted line segments, against ground-truth walls or against later data.

Definitions (all distances exact point-segment distances, (5.13) with E10):

* a segment **matches** a wall when the acute angle between them is at most
  ``angle_tol_deg`` (5 degrees) and both its end points lie within ``dist_tol_m`` (5 cm) of
  the wall *segment* (so a segment running past a wall's end, or bridging a door to the next
  wall, does not match); a zero-length segment is judged on distance alone;
* **precision**: the share of extracted segments that match at least one wall;
* **recall**: each wall is cut into bins of ``bin_m`` (5 cm). A bin is *sensed* when a
  sensed point within ``dist_tol_m`` of the wall projects into it, and *covered* when the
  projection of a segment matching that wall overlaps it. Recall is covered-and-sensed
  length over sensed length: walls the sensor never saw do not count against it;
* **angle and offset errors**: for each matching segment, against its best wall (smallest
  worst end distance), the acute angle [rad] and the mean perpendicular distance of its two
  end points to the wall's line [m]; the medians are reported;
* **consistency** (no ground truth): the share of a set of points, typically those of later
  scans, lying within ``dist_tol_m`` of some extracted segment.

A value that cannot be computed (no segments, no sensed wall, no points) is None.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import NDArray

from ..geometry import FloatArray, point_segment_distance, segment_projection

__all__ = [
    "LengthScores",
    "SegmentQuality",
    "consistency",
    "evaluate_against_walls",
    "length_scores",
    "near_duplicate_share",
    "segment_quality",
]

_CHUNK = 4096  # rows per block of the (rows, walls) distance matrices
_GRID_M = 1.0  # grid cell of the point-to-segment join in consistency [m]


@dataclass(frozen=True, slots=True)
class SegmentQuality:
    """Quality of a set of segments; see the module notes for the definitions.

    Attributes
    ----------
    n_segments : segments evaluated
    n_walls : ground-truth walls, None without ground truth
    precision, recall : shares in [0, 1]
    median_angle_error_rad : [rad]
    median_offset_error_m : [m]
    sensed_length_m, covered_length_m : wall length sensed, and of it covered [m]
    consistency : share in [0, 1] of the consistency points near a segment
    n_consistency_points : points that consistency was measured on
    """

    n_segments: int
    n_walls: int | None = None
    precision: float | None = None
    recall: float | None = None
    median_angle_error_rad: float | None = None
    median_offset_error_m: float | None = None
    sensed_length_m: float | None = None
    covered_length_m: float | None = None
    consistency: float | None = None
    n_consistency_points: int | None = None

    def to_dict(self) -> dict[str, float | int | None]:
        """Plain JSON-ready dictionary of the fields."""
        return asdict(self)


def _segment_wall_match(
    segs: FloatArray, walls: FloatArray, angle_tol: float, dist_tol: float
) -> tuple[NDArray[np.bool_], FloatArray, FloatArray]:
    """Match matrix (S, M) bool, worst end distance (S, M) [m], acute angle (S, M) [rad]."""
    d1 = point_segment_distance(segs[:, 0:2], walls)
    d2 = point_segment_distance(segs[:, 2:4], walls)
    worst = np.maximum(d1, d2)
    ds = segs[:, 2:4] - segs[:, 0:2]
    dw = walls[:, 2:4] - walls[:, 0:2]
    ls = np.hypot(ds[:, 0], ds[:, 1])
    lw = np.hypot(dw[:, 0], dw[:, 1])
    cos = np.abs(ds @ dw.T) / np.maximum(np.outer(ls, lw), 1e-300)
    ang = np.arccos(np.clip(cos, 0.0, 1.0))
    ang = np.where((ls[:, None] > 1e-9) & (lw[None, :] > 1e-9), ang, 0.0)
    return (worst <= dist_tol) & (ang <= angle_tol), worst, ang


def evaluate_against_walls(
    segments: FloatArray,
    walls: FloatArray,
    sensed_points: FloatArray | None = None,
    *,
    angle_tol_deg: float = 5.0,
    dist_tol_m: float = 0.05,
    bin_m: float = 0.05,
) -> SegmentQuality:
    """Precision, recall and errors of ``segments`` (S, 4) against ``walls`` (M, 4) [m].

    ``sensed_points`` (N, 2) [m] are the points the extractor was given; recall needs them.
    """
    segs = np.asarray(segments, dtype=float).reshape(-1, 4)
    w = np.asarray(walls, dtype=float).reshape(-1, 4)
    n_s, n_w = segs.shape[0], w.shape[0]
    if n_w == 0:
        return SegmentQuality(n_segments=n_s, n_walls=0)
    angle_tol = math.radians(angle_tol_deg)
    matched = np.zeros(n_s, bool)
    ang_err: list[FloatArray] = []
    off_err: list[FloatArray] = []
    wall_dir = w[:, 2:4] - w[:, 0:2]
    wall_len = np.hypot(wall_dir[:, 0], wall_dir[:, 1])
    unit = wall_dir / np.maximum(wall_len, 1e-300)[:, None]
    normal = np.column_stack((-unit[:, 1], unit[:, 0]))
    n_bins = np.maximum(1, np.ceil(wall_len / bin_m).astype(int))
    offsets = np.concatenate(([0], np.cumsum(n_bins)))
    covered = np.zeros(offsets[-1], bool)
    for lo in range(0, n_s, _CHUNK):
        s = segs[lo : lo + _CHUNK]
        match, worst, ang = _segment_wall_match(s, w, angle_tol, dist_tol_m)
        hit = match.any(axis=1)
        matched[lo : lo + _CHUNK] = hit
        best = np.argmin(np.where(match, worst, np.inf), axis=1)[hit]
        sh = s[hit]
        ang_err.append(ang[np.nonzero(hit)[0], best])
        rel1 = sh[:, 0:2] - w[best, 0:2]
        rel2 = sh[:, 2:4] - w[best, 0:2]
        nb = normal[best]
        off_err.append(0.5 * (np.abs((rel1 * nb).sum(1)) + np.abs((rel2 * nb).sum(1))))
        for i, j in zip(*np.nonzero(match), strict=True):  # coverage of each matched wall
            t = np.array([(s[i, 0:2] - w[j, 0:2]) @ unit[j], (s[i, 2:4] - w[j, 0:2]) @ unit[j]])
            b0, b1 = np.clip(np.floor(np.sort(t) / bin_m).astype(int), 0, n_bins[j] - 1)
            covered[offsets[j] + b0 : offsets[j] + b1 + 1] = True
    angles = np.concatenate(ang_err) if ang_err else np.zeros(0)
    offs = np.concatenate(off_err) if off_err else np.zeros(0)
    recall = sensed_len = covered_len = None
    if sensed_points is not None:
        sensed = np.zeros(offsets[-1], bool)
        pts = np.asarray(sensed_points, dtype=float).reshape(-1, 2)
        pts = pts[np.isfinite(pts).all(axis=1)]
        for lo in range(0, pts.shape[0], _CHUNK):
            p = pts[lo : lo + _CHUNK]
            ii, jj = np.nonzero(point_segment_distance(p, w) <= dist_tol_m)
            t = ((p[ii] - w[jj, 0:2]) * unit[jj]).sum(axis=1)
            b = np.clip(np.floor(t / bin_m).astype(int), 0, n_bins[jj] - 1)
            sensed[offsets[jj] + b] = True
        n_sensed = int(sensed.sum())
        sensed_len = n_sensed * bin_m
        covered_len = int((sensed & covered).sum()) * bin_m
        recall = covered_len / sensed_len if n_sensed else None
    return SegmentQuality(
        n_segments=n_s,
        n_walls=n_w,
        precision=float(matched.mean()) if n_s else None,
        recall=recall,
        median_angle_error_rad=float(np.median(angles)) if angles.size else None,
        median_offset_error_m=float(np.median(offs)) if offs.size else None,
        sensed_length_m=sensed_len,
        covered_length_m=covered_len,
    )


def _near_any(points: FloatArray, segments: FloatArray, tol: float) -> NDArray[np.bool_]:
    """(N,) bool: is each point within ``tol`` of some segment? A grid join, O(N + S)."""
    p = points
    s = segments
    near = np.zeros(p.shape[0], bool)
    if s.shape[0] == 0 or p.shape[0] == 0:
        return near
    lo = np.floor((np.minimum(s[:, 0:2], s[:, 2:4]) - tol) / _GRID_M).astype(np.int64)
    hi = np.floor((np.maximum(s[:, 0:2], s[:, 2:4]) + tol) / _GRID_M).astype(np.int64)
    nx, ny = hi[:, 0] - lo[:, 0] + 1, hi[:, 1] - lo[:, 1] + 1
    count = nx * ny
    seg_id = np.repeat(np.arange(s.shape[0]), count)
    k = np.arange(seg_id.size) - np.repeat(np.cumsum(count) - count, count)
    gx = lo[seg_id, 0] + k // ny[seg_id]
    gy = lo[seg_id, 1] + k % ny[seg_id]
    key = (gx << 32) + gy
    order = np.argsort(key, kind="stable")
    key, seg_id = key[order], seg_id[order]
    for a in range(0, p.shape[0], 65536):
        q = p[a : a + 65536]
        g = np.floor(q / _GRID_M).astype(np.int64)
        qk = (g[:, 0] << 32) + g[:, 1]
        first = np.searchsorted(key, qk, "left")
        n = np.searchsorted(key, qk, "right") - first
        pt = np.repeat(np.arange(q.shape[0]), n)
        cand = seg_id[np.repeat(first, n) + np.arange(pt.size) - np.repeat(np.cumsum(n) - n, n)]
        ss = s[cand]
        _, ox, oy = segment_projection(q[pt], ss[:, 0:2], ss[:, 2:4])
        ok = ox * ox + oy * oy <= tol * tol
        near[a + pt[ok]] = True
    return near


def consistency(
    segments: FloatArray, points: FloatArray, *, dist_tol_m: float = 0.05
) -> float | None:
    """Share of the finite ``points`` (N, 2) within ``dist_tol_m`` of a segment (S, 4) [m]."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    p = p[np.isfinite(p).all(axis=1)]
    if p.shape[0] == 0:
        return None
    s = np.asarray(segments, dtype=float).reshape(-1, 4)
    return float(_near_any(p, s, dist_tol_m).mean())


def segment_quality(
    segments: FloatArray,
    *,
    walls: FloatArray | None = None,
    sensed_points: FloatArray | None = None,
    later_points: FloatArray | None = None,
    angle_tol_deg: float = 5.0,
    dist_tol_m: float = 0.05,
    bin_m: float = 0.05,
) -> SegmentQuality:
    """Every metric the inputs allow: ground-truth ones with ``walls``, consistency with
    ``later_points``; the segment count always."""
    segs = np.asarray(segments, dtype=float).reshape(-1, 4)
    if walls is not None:
        q = evaluate_against_walls(segs, walls, sensed_points, angle_tol_deg=angle_tol_deg,
                                   dist_tol_m=dist_tol_m, bin_m=bin_m)  # fmt: skip
    else:
        q = SegmentQuality(n_segments=segs.shape[0])
    if later_points is None:
        return q
    lp = np.asarray(later_points, dtype=float).reshape(-1, 2)
    n = int(np.isfinite(lp).all(axis=1).sum())
    fields = q.to_dict()
    fields.update(consistency=consistency(segs, lp, dist_tol_m=dist_tol_m), n_consistency_points=n)
    return SegmentQuality(**fields)  # type: ignore[arg-type]


# ----------------------------------------------------------------- length-based scores
def _samples(segments: FloatArray, step_m: float) -> tuple[FloatArray, FloatArray]:
    """Points every ``step_m`` along each segment (bin centres) and the length each stands for."""
    s = np.asarray(segments, dtype=float).reshape(-1, 4)
    length = np.hypot(s[:, 2] - s[:, 0], s[:, 3] - s[:, 1])
    n = np.maximum(1, np.ceil(length / step_m).astype(np.int64))
    seg = np.repeat(np.arange(s.shape[0]), n)
    k = np.arange(seg.size) - np.repeat(np.cumsum(n) - n, n)
    f = ((k + 0.5) / n[seg])[:, None]
    pts = s[seg, 0:2] + f * (s[seg, 2:4] - s[seg, 0:2])
    return pts, (length / n)[seg]


def near_duplicate_share(
    segments: FloatArray, *, angle_tol_deg: float = 3.0, dist_tol_m: float = 0.05
) -> float | None:
    """Share of segments (S, 4) [m] that have a near-copy.

    Segments i and j are near-copies when their acute angle is at most ``angle_tol_deg``,
    both end points of the shorter lie within ``dist_tol_m`` of the longer's line, and the
    shorter's projection on the longer overlaps it over a positive length. None if S = 0.
    """
    s = np.asarray(segments, dtype=float).reshape(-1, 4)
    n = s.shape[0]
    if n == 0:
        return None
    d = s[:, 2:4] - s[:, 0:2]
    length = np.hypot(d[:, 0], d[:, 1])
    u = d / np.maximum(length, 1e-12)[:, None]
    sin_tol = math.sin(math.radians(angle_tol_deg))
    copy = np.zeros(n, bool)
    for lo in range(0, n, 128):
        i = np.arange(lo, min(n, lo + 128))  # the reference (longer) segment of a pair
        rel1 = s[None, :, 0:2] - s[i, None, 0:2]  # other segments' ends relative to i
        rel2 = s[None, :, 2:4] - s[i, None, 0:2]
        ui = u[i, None, :]
        off1 = np.abs(rel1[..., 0] * ui[..., 1] - rel1[..., 1] * ui[..., 0])
        off2 = np.abs(rel2[..., 0] * ui[..., 1] - rel2[..., 1] * ui[..., 0])
        t1 = (rel1 * ui).sum(-1)
        t2 = (rel2 * ui).sum(-1)
        overlap = np.minimum(np.maximum(t1, t2), length[i, None]) - np.maximum(
            np.minimum(t1, t2), 0.0
        )
        cross = np.abs(u[i, None, 0] * u[None, :, 1] - u[i, None, 1] * u[None, :, 0])
        idx = np.arange(n)[None, :]
        shorter = (length[None, :] < length[i, None]) | (
            (length[None, :] == length[i, None]) & (idx > i[:, None])
        )
        pair = shorter & (cross <= sin_tol) & (off1 <= dist_tol_m) & (off2 <= dist_tol_m)
        pair &= overlap > 1e-9
        ii, jj = np.nonzero(pair)
        copy[i[ii]] = True
        copy[jj] = True
    return float(copy.mean())


@dataclass(frozen=True, slots=True)
class LengthScores:
    """Length-based quality of segments against walls; see :func:`length_scores`.

    Attributes
    ----------
    total_length_m : summed segment length [m]
    precision : share of the segment length within the tolerance of a wall
    recall : share of the sensed wall length within the tolerance of a segment
    sensed_length_m : wall length the sensor saw [m]
    endpoint_error_m : median distance of the segment end points from the nearest wall [m]
    phantom_share : share of the segment length inside the driven corridor (None without it)
    """

    total_length_m: float
    precision: float | None
    recall: float | None
    sensed_length_m: float | None
    endpoint_error_m: float | None
    phantom_share: float | None


def length_scores(
    segments: FloatArray,
    walls: FloatArray,
    sensed_points: FloatArray | None = None,
    *,
    corridor: FloatArray | None = None,
    corridor_radius_m: float = 0.25,
    dist_tol_m: float = 0.05,
    step_m: float = 0.02,
) -> LengthScores:
    """Precision and recall by length, end-point error and phantom length.

    Parameters
    ----------
    segments : (S, 4) extracted segments [m]
    walls : (M, 4) ground-truth walls [m]
    sensed_points : (N, 2) wall points the sensor saw [m]; a wall bin of ``step_m`` is
        sensed when one lies within ``dist_tol_m`` of the wall and projects into it
    corridor : (K, 2) positions the robot drove through [m], a polyline; the disc of
        ``corridor_radius_m`` swept along it is free space the robot occupied, so segment
        length inside it is a phantom wall
    """
    s = np.asarray(segments, dtype=float).reshape(-1, 4)
    w = np.asarray(walls, dtype=float).reshape(-1, 4)
    pts, dl = _samples(s, step_m)
    total = float(dl.sum())
    precision = endpoint = None
    if s.shape[0] and w.shape[0]:
        precision = float(dl[_near_any(pts, w, dist_tol_m)].sum() / total) if total > 0 else None
        ends = s.reshape(-1, 2)
        blocks = np.array_split(ends, 1 + ends.shape[0] // 2048)
        near = [point_segment_distance(e, w).min(axis=1) for e in blocks]
        endpoint = float(np.median(np.concatenate(near)))
    recall = sensed_len = None
    if sensed_points is not None and w.shape[0]:
        bins, bl = _samples(w, step_m)
        sp = np.asarray(sensed_points, dtype=float).reshape(-1, 2)
        sp = sp[np.isfinite(sp).all(axis=1)]
        # A bin is sensed when a sensed point lies within tol of the bin's centre along the
        # wall: the join of bin centres and points, with the tolerance grown by half a bin.
        seen = _near_any(bins, np.concatenate((sp, sp), axis=1), dist_tol_m + step_m / 2)
        sensed_len = float(bl[seen].sum())
        covered = _near_any(bins[seen], s, dist_tol_m)
        recall = float(bl[seen][covered].sum() / sensed_len) if sensed_len > 0 else None
    phantom = None
    if corridor is not None and total > 0:
        c = np.asarray(corridor, dtype=float).reshape(-1, 2)
        poly = np.concatenate((c[:-1], c[1:]), axis=1) if c.shape[0] > 1 else np.tile(c, 2)
        phantom = float(dl[_near_any(pts, poly, corridor_radius_m)].sum() / total)
    return LengthScores(total, precision, recall, sensed_len, endpoint, phantom)
