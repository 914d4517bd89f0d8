"""Segment extractors side by side, on simulated sonar over building maps and on real logs.

Extractors (:data:`METHODS`), all fed the same frames (a sweep of 8 sonars, or a laser scan):

* ``thesis``: :class:`~mpcteleop.mapping.hough.HoughMapper`, Table 5.3 as printed;
* ``explaining``: :class:`~mpcteleop.mapping.segments.SegmentExtractor`, told the echo origins
  and the beam cone;
* ``split-merge``: :func:`~mpcteleop.mapping.split_merge.split_and_merge` with Res_rho,
  NThr and LThr, on each scan in beam order, or on each sonar's track over windows of
  n_sample sweeps (it keeps no memory; its segments are pooled);
* ``opencv``: ``cv2.HoughLinesPointSet`` (an independent standard Hough transform) on the
  same windows with the same Res_rho, Res_theta and NThr; each line, strongest first, takes
  the window's unused points within Res_rho, split where consecutive points are more than
  LThr apart; runs of NThr points become segments ending at the projections of their
  extreme points.

On simulated runs one more row, ``handed``, scores what the loop hands ``mpc-lines`` under
the default preset (:class:`~mpcteleop.mapping.adapters.SegmentsModel` with the preset's
mapper parameters: Table 5.3's stack, carved by the beams of the last sweeps, E25), after
the last sweep of the run.

Simulated runs (:func:`simulate_map_runs`): the robot drives the generator's paths on a
MobileSim map (:func:`~mpcteleop.sim.generator.map_world`, with a planning clearance above
the footprint radius so that it drives them without contact) at a constant speed, one sweep
per T_s, with the sonar model of :mod:`mpcteleop.sonar` under a given placement (E13). The
scores (:func:`~mpcteleop.report.segment_quality.length_scores`) pool the runs: precision
and recall by length within 5 cm of the walls (recall against the wall points the sonar
actually returned from, the noise-free reflection points), near-duplicate share, end-point
error, and phantom share (segment length inside the disc of the footprint radius swept
along the driven path). Under the ``thesis`` placement the echoes sit in front of the
walls by construction (E13), so its precision against the true walls measures the
placement, not the extractor; it is reported separately.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np
from scipy.spatial import cKDTree

from ..geometry import FloatArray, ray_cast
from ..mapping.adapters import SegmentsModel
from ..mapping.hough import HoughMapper
from ..mapping.segments import SegmentExtractor
from ..mapping.split_merge import split_and_merge
from ..params import MapperParams, SonarParams, SystemParams
from ..presets import default_params
from ..sim.generator import GeneratorParams, generate_world, map_world
from ..sim.world import World
from ..sonar import SonarRing, world_points
from .segment_quality import consistency, length_scores, near_duplicate_share

__all__ = [
    "HANDED",
    "METHODS",
    "Drive",
    "drive_path",
    "opencv_segments",
    "run_handed",
    "run_method",
    "score_log",
    "simulate_map_runs",
]

METHODS: tuple[str, ...] = ("thesis", "explaining", "split-merge", "opencv")
HANDED = "handed"  # the row of the segments the loop hands mpc-lines (module notes)
Placement = Literal["thesis", "sensor"]


@dataclass(frozen=True, slots=True)
class Drive:
    """Sweeps along a driven path: poses (K, 3); echoes, their origins and the noise-free
    reflection points (K, n, 2) [m], NaN for no echo."""

    poses: FloatArray
    points: FloatArray
    origins: FloatArray
    hits: FloatArray


def _poses(path: FloatArray, step_m: float) -> FloatArray:
    """Poses every ``step_m`` along a polyline, heading along the current leg."""
    out: list[FloatArray] = []
    carry = 0.0
    for a, b in itertools.pairwise(path):
        leg = float(np.hypot(*(b - a)))
        if leg < 1e-9:
            continue
        heading = math.atan2(b[1] - a[1], b[0] - a[0])
        s = np.arange(carry, leg, step_m)
        carry = s[-1] + step_m - leg if s.size else carry - leg
        xy = a + (s / leg)[:, None] * (b - a)
        out.append(np.column_stack((xy, np.full(s.size, heading))))
    return np.concatenate(out) if out else np.zeros((0, 3))


def drive_path(
    walls: FloatArray,
    path: FloatArray,
    sonar: SonarParams,
    rng: np.random.Generator,
    *,
    speed_m_s: float = 0.5,
    period_s: float = 0.2,
) -> Drive:
    """Sonar sweeps every ``period_s`` while driving ``path`` (K, 2) at ``speed_m_s``."""
    ring = SonarRing(replace(sonar, schedule="all"))
    poses = _poses(np.asarray(path, dtype=float), speed_m_s * period_s)
    n = ring.n_units
    pts, orig, hits = (np.full((poses.shape[0], n, 2), np.nan) for _ in range(3))
    half = math.radians(sonar.beam_width_deg) / 2
    offsets = np.linspace(-half, half, sonar.rays_per_beam) if sonar.rays_per_beam > 1 else [0.0]
    offsets = np.asarray(offsets)
    cos_max = math.cos(math.radians(sonar.max_incidence_deg))
    state = ring.initial_state()
    u = ring.units
    for k, pose in enumerate(poses):
        state, sweep = ring.sweep(state, pose, walls, rng)
        pts[k] = sweep.points
        orig[k] = world_points(pose, np.zeros(n), u, sonar.mode)
        # The noise-free point each echo came from: the nearest returning ray's hit.
        tx = world_points(pose, np.zeros(n), u, "sensor")
        ang = (pose[2] + u[:, 2])[:, None] + offsets[None, :]
        rng_r, cos_i = ray_cast(
            np.repeat(tx, offsets.size, axis=0), ang.ravel(), walls, sonar.max_range_m + 1.0
        )
        rr = np.where(cos_i > cos_max, rng_r, np.inf).reshape(n, -1)
        j = np.argmin(rr, axis=1)
        best = rr[np.arange(n), j]
        a = ang[np.arange(n), j]
        ok = np.isfinite(best) & np.isfinite(sweep.ranges)
        hits[k, ok] = tx[ok] + best[ok, None] * np.column_stack((np.cos(a), np.sin(a)))[ok]
    return Drive(poses, pts, orig, hits)


def opencv_segments(points: FloatArray, params: MapperParams) -> FloatArray:
    """Segments of one window of points (N, 2) [m] by ``cv2.HoughLinesPointSet``; notes."""
    import cv2

    p = np.asarray(points, dtype=float).reshape(-1, 2)
    p = p[np.isfinite(p).all(axis=1)]
    if p.shape[0] < params.n_thr:
        return np.zeros((0, 4))
    c = p.mean(axis=0)  # centred so that the rho range stays small
    q = p - c
    reach = float(np.hypot(q[:, 0], q[:, 1]).max()) + params.res_rho_m
    lines = cv2.HoughLinesPointSet(
        q.astype(np.float32).reshape(-1, 1, 2),
        64,
        params.n_thr - 1,
        -reach,
        reach,
        params.res_rho_m,
        0.0,
        math.pi,
        math.radians(params.res_theta_deg),
    )
    if lines is None:
        return np.zeros((0, 4))
    free = np.ones(q.shape[0], bool)
    out: list[FloatArray] = []
    for _, rho, theta in lines.reshape(-1, 3):
        n = np.array([math.cos(theta), math.sin(theta)])
        on = free & (np.abs(q @ n - rho) <= params.res_rho_m)
        idx = np.flatnonzero(on)
        if idx.size < params.n_thr:
            continue
        d = np.array([-n[1], n[0]])
        t = q[idx] @ d
        order = np.argsort(t, kind="stable")
        t, idx = t[order], idx[order]
        cuts = np.concatenate(([0], np.flatnonzero(np.diff(t) > params.l_thr_m) + 1, [t.size]))
        for a, b in itertools.pairwise(cuts):
            if b - a >= params.n_thr:
                foot = rho * n + c
                out.append(np.concatenate((foot + t[a] * d, foot + t[b - 1] * d)))
                free[idx[a:b]] = False
    return np.array(out).reshape(-1, 4)


def _online(hits_total: list[int], segs: FloatArray, frame: FloatArray) -> None:
    """Add a frame's points near the segments found before it to ``[hits, total]``."""
    pts = frame[np.isfinite(frame).all(axis=1)]
    if segs.shape[0] and pts.shape[0]:
        hits_total[0] += round((consistency(segs, pts) or 0.0) * pts.shape[0])
        hits_total[1] += pts.shape[0]


def ceiling_radius(params: MapperParams, dist_tol_m: float = 0.05) -> float:
    """How far from its nearest supporting echo a point within ``dist_tol_m`` of an explaining
    segment can lie [m] (see :func:`consistency_ceiling`)."""
    return math.hypot(params.max_gap_m / 2.0, dist_tol_m + params.fit_tol_m)


def consistency_ceiling(
    frames: FloatArray, *, stride: int, odd: FloatArray, radius_m: float
) -> tuple[float | None, float | None]:
    """Upper bounds of the two consistencies that no explaining segment map can beat: (online,
    cross).

    A point lies within 5 cm of an explaining segment only if some supporting echo of that
    segment lies within ``radius_m`` of it: the segment ends at its supporting echoes (least
    squares ends), bridges gaps of at most ``max_gap_m`` between them, and keeps them within
    ``fit_tol_m`` of its line, so ``radius_m = hypot(max_gap_m / 2, 0.05 + fit_tol_m)``
    (:func:`ceiling_radius`). Online, the bound is the share of the points of every
    ``stride``-th frame (after the first) with a point of an earlier frame within
    ``radius_m``; cross, the share of ``odd`` (the cross-consistency points) with a point of
    an even frame within it. A place no earlier scan saw cannot be explained by a segment.
    None where there is no point to score.
    """
    k_of = np.broadcast_to(np.arange(frames.shape[0])[:, None], frames.shape[:2])
    ok = np.asarray(np.isfinite(frames).all(axis=2), dtype=bool)
    pts, k_pts = frames[ok], k_of[ok]
    online: float | None = None
    if pts.shape[0]:
        tree = cKDTree(pts)
        sampled = (k_pts > 0) & (k_pts % max(1, stride) == 0)
        q, kq = pts[sampled], k_pts[sampled]
        hit = np.zeros(q.shape[0], bool)
        for a in range(0, q.shape[0], 4096):  # ball lists of revisited walls are long
            for i, nb in enumerate(tree.query_ball_point(q[a : a + 4096], radius_m)):
                hit[a + i] = bool(np.any(k_pts[nb] < kq[a + i]))
        online = float(hit.mean()) if hit.size else None
    even = frames[0::2][ok[0::2]]
    o = odd[np.isfinite(odd).all(axis=1)]
    cross: float | None = None
    if even.shape[0] and o.shape[0]:
        d, _ = cKDTree(even).query(o, k=1, distance_upper_bound=2 * radius_m)
        cross = float((d <= radius_m).mean())
    return online, cross


def run_method(
    method: str,
    frames: FloatArray,
    origins: FloatArray | None,
    params: MapperParams,
    *,
    sparse: bool,
    beam_width_deg: float = 0.0,
    max_incidence_deg: float = 90.0,
    stride: int = 0,
) -> tuple[FloatArray, float, float | None]:
    """Run one extractor over frames (K, n, 2) in order.

    Returns the segments, the seconds spent extracting, and (with ``stride`` > 0) the
    online consistency: the share of the points of every ``stride``-th frame within 5 cm of
    the segments available before it. ``sparse``: sonar-like frames, whose memoryless
    baselines work on windows of n_sample sweeps (split-and-merge on each sonar's track)
    instead of on each frame.
    """
    window = params.n_sample if sparse else 1
    ht = [0, 0]
    secs = 0.0

    def sm(p: FloatArray) -> FloatArray:
        return split_and_merge(
            p, threshold_m=params.res_rho_m, min_points=params.n_thr, max_gap_m=params.l_thr_m
        )

    def block(b: FloatArray) -> FloatArray:
        if method == "opencv":
            return opencv_segments(b.reshape(-1, 2), params)
        if sparse:
            return np.concatenate([sm(b[:, j]) for j in range(b.shape[1])])
        return sm(b[0])

    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; choose from {', '.join(METHODS)}")
    ext: HoughMapper | SegmentExtractor | None = None
    if method == "thesis":
        ext = HoughMapper(params)
    elif method == "explaining":
        ext = SegmentExtractor(
            params, beam_width_deg=beam_width_deg, max_incidence_deg=max_incidence_deg
        )
    pooled: list[FloatArray] = []
    for k in range(frames.shape[0]):
        if stride and k > 0 and k % stride == 0:
            now = (
                ext.segments()
                if ext is not None
                else (np.concatenate(pooled) if pooled else np.zeros((0, 4)))
            )
            _online(ht, now, frames[k])
        t0 = time.perf_counter()
        if isinstance(ext, SegmentExtractor):
            ext.add_points(frames[k], None if origins is None else origins[k])
        elif isinstance(ext, HoughMapper):
            ext.add_points(frames[k])
        elif (k + 1) % window == 0 or k + 1 == frames.shape[0]:
            pooled.append(block(frames[k + 1 - ((k % window) + 1) : k + 1]))
        secs += time.perf_counter() - t0
    if ext is not None:
        segs = ext.segments()
    else:
        segs = np.concatenate(pooled) if pooled else np.zeros((0, 4))
    return segs, secs, (ht[0] / ht[1] if ht[1] else None)


def run_handed(
    frames: FloatArray, poses: FloatArray, mapper: MapperParams, sonar: SonarParams
) -> tuple[FloatArray, float]:
    """The segments the loop's adapter, with ``mapper``, hands ``mpc-lines`` after frames
    (K, n, 2) taken at poses (K, 3); and the seconds spent. Unexplained echoes
    (``mapper.echo_points``) are points, not segments: they are left out of the score."""
    model = SegmentsModel(SystemParams(mapper=replace(mapper, echo_points=False), sonar=sonar))
    t0 = time.perf_counter()
    for k in range(frames.shape[0]):
        model.push(frames[k], poses[k])
    segs = model.segments()
    return segs, time.perf_counter() - t0


def _pool(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Length-weighted pooling of per-run scores."""
    total = sum(r["total_length_m"] for r in rows)
    sensed = sum(r["sensed_length_m"] or 0.0 for r in rows)
    n_seg = sum(r["segments"] for r in rows)

    def wmean(key: str, weight: str) -> float | None:
        num = sum((r[key] or 0.0) * r[weight] for r in rows if r[key] is not None)
        den = sum(r[weight] for r in rows if r[key] is not None)
        return num / den if den > 0 else None

    ends = [r["endpoint_error_m"] for r in rows if r["endpoint_error_m"] is not None]
    return {
        "runs": len(rows),
        "segments": n_seg,
        "total_length_m": total,
        "precision": wmean("precision", "total_length_m"),
        "recall": wmean("recall", "sensed_length_m") if sensed > 0 else None,
        "near_duplicates": wmean("near_duplicates", "segments"),
        "phantom_share": wmean("phantom_share", "total_length_m"),
        "endpoint_error_m": float(np.median(ends)) if ends else None,
        "seconds": sum(r["seconds"] for r in rows),
        "points": sum(r["points"] for r in rows),
    }


def simulate_map_runs(
    map_files: list[Path],
    seeds: list[int],
    placement: Placement,
    params: MapperParams,
    *,
    methods: tuple[str, ...] = (*METHODS, HANDED),
    sonar: SonarParams | None = None,
    footprint_radius_m: float = 0.25,
    handed_mapper: MapperParams | None = None,
) -> dict[str, dict[str, Any]]:
    """Pooled scores of each method (and of :data:`HANDED`, with ``handed_mapper``, default
    the default preset's) on the generator's paths over the maps; module notes."""
    gen = GeneratorParams(clearance_m=(footprint_radius_m + 0.1, footprint_radius_m + 0.25))
    worlds = [(map_world(mf, seed, gen).world, seed) for mf in map_files for seed in seeds]
    return simulate_world_runs(
        worlds, placement, params, methods=methods, sonar=sonar,
        footprint_radius_m=footprint_radius_m, handed_mapper=handed_mapper,
    )  # fmt: skip


def simulate_kind_runs(
    kinds: list[str],
    seeds: list[int],
    placement: Placement,
    params: MapperParams,
    **kwargs: Any,
) -> dict[str, dict[str, Any]]:
    """The scores of :func:`simulate_world_runs` on generated worlds of ``kinds`` (posts,
    furniture, ...; :mod:`mpcteleop.sim.generator`), driving each world's route."""
    worlds = [(generate_world(k, seed).world, seed) for k in kinds for seed in seeds]
    return simulate_world_runs(worlds, placement, params, **kwargs)


def simulate_world_runs(
    worlds: list[tuple[World, int]],
    placement: Placement,
    params: MapperParams,
    *,
    methods: tuple[str, ...] = (*METHODS, HANDED),
    sonar: SonarParams | None = None,
    footprint_radius_m: float = 0.25,
    handed_mapper: MapperParams | None = None,
) -> dict[str, dict[str, Any]]:
    """Pooled scores of each method (module notes) on ``worlds`` (world, seed of its sonar
    noise), the robot driving each world's path at a constant speed with the sonar ring (no
    contact is checked)."""
    handed = handed_mapper or default_params().mapper
    sp = replace(sonar or SonarParams(), mode=placement)
    per: dict[str, list[dict[str, Any]]] = {m: [] for m in methods}
    for world, seed in worlds:
        walls = world.walls
        d = drive_path(walls, np.asarray(world.path), sp, np.random.default_rng(seed))
        n_pts = int(np.isfinite(d.points).all(axis=2).sum())
        for m in methods:
            if m == HANDED:
                segs, secs = run_handed(d.points, d.poses, handed, sp)
            else:
                segs, secs, _ = run_method(
                    m,
                    d.points,
                    d.origins,
                    params,
                    sparse=True,
                    beam_width_deg=sp.beam_width_deg,
                    max_incidence_deg=min(90.0, sp.max_incidence_deg),
                )
            ls = length_scores(
                segs,
                walls,
                d.hits.reshape(-1, 2),
                corridor=d.poses[:, :2],
                corridor_radius_m=footprint_radius_m,
            )
            per[m].append(
                {
                    "segments": int(segs.shape[0]),
                    "seconds": secs,
                    "points": n_pts,
                    "near_duplicates": near_duplicate_share(segs),
                    **asdict_scores(ls),
                }
            )
    return {m: _pool(rows) for m, rows in per.items()}


def asdict_scores(ls: Any) -> dict[str, Any]:
    """The fields of a slotted score record (as :func:`length_scores` returns) as a dict."""
    return {f: getattr(ls, f) for f in ls.__slots__}


def score_log(
    frames: FloatArray,
    origins: FloatArray | None,
    params: MapperParams,
    *,
    sparse: bool,
    methods: tuple[str, ...] = METHODS,
    sampled_frames: int = 300,
    max_pairwise: int = 20000,
) -> dict[str, dict[str, Any]]:
    """Scores of each method on a real log's frames (K, n, 2) with no ground truth.

    ``consistency_online``: share of the points of sampled frames within 5 cm of the
    segments found before that frame; ``consistency_cross``: segments extracted from the
    even frames only, scored on the points of ``sampled_frames`` of the odd frames (other
    scans of the same place); plus the count, total length, near-duplicate share (None past
    ``max_pairwise`` segments: the memoryless baselines pool a copy of each wall per scan)
    and throughput; ``ceiling_online`` and ``ceiling_cross``, the bounds of the two
    consistencies that no explaining segment map can beat (:func:`consistency_ceiling`; the
    same for every method).
    """
    out: dict[str, dict[str, Any]] = {}
    n_pts = int(np.isfinite(frames).all(axis=2).sum())
    stride = max(1, frames.shape[0] // sampled_frames)
    odd = frames[1::2][:: max(1, frames.shape[0] // (2 * sampled_frames))].reshape(-1, 2)
    ceiling_online, ceiling_cross = consistency_ceiling(
        frames, stride=stride, odd=odd, radius_m=ceiling_radius(params)
    )
    for m in methods:
        segs, secs, online = run_method(m, frames, origins, params, sparse=sparse, stride=stride)
        even, _, _ = run_method(
            m, frames[0::2], None if origins is None else origins[0::2], params, sparse=sparse
        )
        length = np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1]).sum()
        out[m] = {
            "segments": int(segs.shape[0]),
            "total_length_m": float(length),
            "near_duplicates": (
                near_duplicate_share(segs) if segs.shape[0] <= max_pairwise else None
            ),
            "consistency_online": online,
            "consistency_cross": consistency(even, odd),
            "ceiling_online": ceiling_online,
            "ceiling_cross": ceiling_cross,
            "points": n_pts,
            "seconds": secs,
            "points_per_s": n_pts / secs if secs > 0 else None,
        }
    return out
