"""Benchmark of the incremental Hough extractor (Table 5.3) against split-and-merge.

On a CARMEN log (default: freiburg-079, the Pioneer robot of ../shared/data), in two modes:

* ``full``: every beam of every scan (360 a scan);
* ``sonar``: the beams nearest the 8 P3-DX sonar headings cut at 1.7 m, the thesis's setting.

Methods, all measured in this run on the same points:

* ``hough``: :class:`HoughMapper` with the thesis's rule (line 35 clears cell* only);
* ``hough+clear``: the same with ``clear_explained=True``;
* ``split-merge`` (the baseline, ratios are against it): split-and-merge with the same
  thresholds (Res_rho, NThr, LThr) on each scan in beam order (``full``), or on each sonar's
  track over consecutive windows of n_sample sweeps (``sonar``); it keeps no memory, so its
  segments of all scans are pooled.

Speed is points fed per second of extraction time (reading the log excluded). Quality, with
no ground truth: the online consistency (share of the points of every k-th scan within 5 cm
of the segments available before that scan) and the segment count. Peak memory is the
tracemalloc peak of a separate run of each method over the log, plus (for the Hough
extractor) its state arrays. Also a synthetic worst case where every point votes.

Usage: ``python benchmarks/bench_hough.py [--log FILE] [--max-scans N] [--json OUT]``
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import tracemalloc
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from mpcteleop.io.carmen import read_log, scan_points, sonar_like
from mpcteleop.mapping.hough import HoughMapper
from mpcteleop.mapping.split_merge import split_and_merge
from mpcteleop.params import MapperParams
from mpcteleop.report.segment_quality import consistency

DEFAULT_LOG = (
    Path(__file__).resolve().parents[2] / "shared/data/carmen/freiburg-079-corrected.log.gz"
)
SAMPLED_FRAMES = 300  # frames on which the online consistency is measured

Frames = np.ndarray  # (K, n, 2) world points per frame, NaN for no echo
Runner = Callable[[Frames], tuple[np.ndarray, np.ndarray, float, dict[str, Any]]]


def run_hough(frames: Frames, clear: bool) -> tuple[np.ndarray, np.ndarray, float, dict[str, Any]]:
    """Segments, segment count available after each frame, seconds, extra facts."""
    mapper = HoughMapper(MapperParams(), clear_explained=clear)
    after = np.zeros(frames.shape[0], np.int64)
    elapsed = 0.0
    for k in range(frames.shape[0]):
        t0 = time.perf_counter()
        mapper.add_points(frames[k])
        elapsed += time.perf_counter() - t0
        after[k] = mapper.n_segments
    extra = {"state_mb": mapper.memory_bytes() / 1e6, "cells": mapper.n_cells,
             "discarded": mapper.n_discarded, "voted": mapper.n_voted}  # fmt: skip
    return mapper.segments(), after, elapsed, extra


def run_split_merge(
    frames: Frames, sonar: bool, window: int
) -> tuple[np.ndarray, np.ndarray, float, dict[str, Any]]:
    p = MapperParams()
    extract = partial(
        split_and_merge, threshold_m=p.res_rho_m, min_points=p.n_thr, max_gap_m=p.l_thr_m
    )
    out: list[np.ndarray] = []
    after = np.zeros(frames.shape[0], np.int64)
    count = 0
    elapsed = 0.0
    for k in range(frames.shape[0]):
        t0 = time.perf_counter()
        if not sonar:
            segs = extract(frames[k])
            out.append(segs)
            count += segs.shape[0]
        elif (k + 1) % window == 0 or k + 1 == frames.shape[0]:
            block = frames[k + 1 - ((k % window) + 1) : k + 1]
            for j in range(block.shape[1]):  # each sonar's track through the window
                segs = extract(block[:, j])
                out.append(segs)
                count += segs.shape[0]
        elapsed += time.perf_counter() - t0
        after[k] = count
    return np.concatenate(out) if out else np.zeros((0, 4)), after, elapsed, {}


def online_consistency(frames: Frames, segs: np.ndarray, after: np.ndarray) -> float | None:
    """Share of the points of sampled frames k near the segments available before frame k."""
    hits = total = 0
    stride = max(1, frames.shape[0] // SAMPLED_FRAMES)
    for k in range(stride, frames.shape[0], stride):
        n_before = after[k - 1]
        pts = frames[k][np.isfinite(frames[k]).all(axis=1)]
        if n_before == 0 or pts.shape[0] == 0:
            continue
        c = consistency(segs[:n_before], pts)
        hits += round((c or 0.0) * pts.shape[0])
        total += pts.shape[0]
    return hits / total if total else None


def peak_mb(fn: Callable[[], object]) -> float:
    tracemalloc.start()
    fn()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak / 1e6


def synthetic_worst_case(n_points: int, seed: int = 0) -> dict[str, Any]:
    """Points that all vote: many short random walls, each point new (no line-1 discard)."""
    rng = np.random.default_rng(seed)
    pts: list[np.ndarray] = []
    while 8 * len(pts) < n_points:
        a = rng.uniform(-50, 50, 2)
        ang = rng.uniform(0, np.pi)
        t = np.linspace(0, 0.3, 8)[:, None]  # 8 points < NThr: no segment, all vote
        pts.append(a + t * np.array([np.cos(ang), np.sin(ang)]) + rng.normal(0, 0.01, (8, 2)))
    p = np.concatenate(pts)[:n_points]
    mapper = HoughMapper(MapperParams())
    t0 = time.perf_counter()
    for chunk in np.array_split(p, max(1, n_points // 360)):
        mapper.add_points(chunk)
    dt = time.perf_counter() - t0
    return {"points": n_points, "seconds": dt, "points_per_s": n_points / dt,
            "voted_share": mapper.n_voted / n_points}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--log", type=Path, default=DEFAULT_LOG)
    ap.add_argument("--max-scans", type=int, default=None)
    ap.add_argument("--synthetic-points", type=int, default=200_000)
    ap.add_argument("--json", type=Path, default=None, help="also write the results here")
    args = ap.parse_args(argv)
    if not args.log.is_file():
        print(f"log not found: {args.log}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    scans = read_log(args.log, max_scans=args.max_scans).scans
    read_s = time.perf_counter() - t0
    modes = {"full": scan_points(scans), "sonar": sonar_like(scans).points}
    HoughMapper(MapperParams()).add_points(modes["full"][:20].reshape(-1, 2))  # JIT warm-up
    window = MapperParams().n_sample
    rows: list[dict[str, Any]] = []
    for mode, frames in modes.items():
        n_pts = int(np.isfinite(frames).all(axis=2).sum())
        sonar = mode == "sonar"
        methods: dict[str, Runner] = {
            "split-merge": partial(run_split_merge, sonar=sonar, window=window),
            "hough": partial(run_hough, clear=False),
            "hough+clear": partial(run_hough, clear=True),
        }
        base_rate = None
        for name, fn in methods.items():
            segs, after, secs, extra = fn(frames)
            rate = n_pts / secs if secs > 0 else float("inf")
            base_rate = rate if base_rate is None else base_rate
            row = {"mode": mode, "method": name, "points": n_pts, "seconds": secs,
                   "points_per_s": rate, "speed_vs_split_merge": rate / base_rate,
                   "segments": int(segs.shape[0]),
                   "consistency": online_consistency(frames, segs, after),
                   "peak_mb": peak_mb(partial(fn, frames)), **extra}  # fmt: skip
            rows.append(row)
    synth = synthetic_worst_case(args.synthetic_points)
    print(f"log: {args.log.name}, {len(scans)} scans of {scans.angles_rad.shape[0]} beams, "
          f"read in {read_s:.2f} s")  # fmt: skip
    head = f"{'mode':6} {'method':12} {'points':>9} {'s':>7} {'points/s':>10} {'ratio':>7} "
    print(head + f"{'segments':>9} {'consist.':>8} {'peak MB':>8} {'state MB':>8}")
    for r in rows:
        cons = "-" if r["consistency"] is None else f"{r['consistency']:.3f}"
        state = f"{r['state_mb']:.1f}" if "state_mb" in r else "-"
        print(f"{r['mode']:6} {r['method']:12} {r['points']:>9} {r['seconds']:>7.2f} "
              f"{r['points_per_s']:>10.0f} {r['speed_vs_split_merge']:>7.2f} {r['segments']:>9} "
              f"{cons:>8} {r['peak_mb']:>8.1f} {state:>8}")  # fmt: skip
    print(
        f"synthetic worst case (every point votes): {synth['points']} points, "
        f"{synth['points_per_s']:.0f} points/s, voted share {synth['voted_share']:.2f}"
    )
    if args.json:
        args.json.write_text(json.dumps({"log": str(args.log), "scans": len(scans),
                                         "read_s": read_s, "rows": rows,
                                         "synthetic": synth}, indent=1) + "\n")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
