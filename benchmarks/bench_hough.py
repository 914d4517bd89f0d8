"""Benchmark of the segment extractors: Table 5.3 as printed, the explaining one, and two baselines.

Methods (see :mod:`mpcteleop.report.segment_bench`), all on the same points in this run:
``thesis`` (Table 5.3, the ``thesis`` preset), ``explaining`` (mapping/segments.py),
``split-merge`` and ``opencv`` (``cv2.HoughLinesPointSet``, the independent Hough) with the
same resolutions (Res_rho, Res_theta, NThr, LThr of Table 6.2).

1. Simulated sonar on the building maps of ../shared/data/maps: the generator's paths
   driven at 0.5 m/s, one sweep per 0.2 s, under both placements (E13). Ground truth: the
   maps' LINES. Scores pooled over all runs: precision and recall by length within 5 cm,
   near-duplicate share (within 3 degrees and 5 cm, overlapping), median end-point error,
   phantom share (segment length inside the corridor the footprint swept). Under the
   ``thesis`` placement the echoes sit in front of the walls by construction, so its
   precision measures the placement, not the extractor: it is shown separately.
2. Real laser logs (CARMEN, ../shared/data/carmen), full scans and sonar-like (the 8 beams
   nearest the sonar headings, cut at 1.7 m): segment count, total length, near-duplicate
   share, online consistency (points of sampled scans within 5 cm of the segments found
   before them), cross consistency (segments from the even scans, points of the odd scans)
   and throughput (points fed per second of extraction; ratios against split-and-merge).
   Beside them, each consistency's ceiling: the share of the scored points that some
   earlier (or even) scan saw within the reach of an explaining segment's support, which no
   explaining segment map can beat.
3. A synthetic worst case where every point is new.

The targets of issue 11 are checked and printed last.

Usage: ``python benchmarks/bench_hough.py [--logs FILE ...] [--seeds N] [--json OUT]``
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from mpcteleop.data_paths import shared_data_dir
from mpcteleop.io.carmen import read_log, scan_points, sonar_like
from mpcteleop.mapping.segments import SegmentExtractor
from mpcteleop.params import MapperParams
from mpcteleop.report.segment_bench import METHODS, score_log, simulate_map_runs

DATA = shared_data_dir()
PARAMS = MapperParams(extractor="explaining")


def _f(v: Any, fmt: str = ".3f") -> str:
    return "-" if v is None else format(v, fmt)


def bench_maps(maps: list[Path], seeds: int) -> dict[str, Any]:
    out: dict[str, Any] = {}
    print(
        f"\n1. simulated sonar, {len(maps)} maps x {seeds} paths (generator seeds 0..{seeds - 1})"
    )
    print(
        f"{'placement':9} {'method':12} {'segs':>5} {'length':>7} {'prec.':>6} {'recall':>6} "
        f"{'dups':>6} {'phantom':>7} {'end err':>7}"
    )
    for placement in ("sensor", "thesis"):
        res = simulate_map_runs(maps, list(range(seeds)), placement, PARAMS)  # type: ignore[arg-type]
        out[placement] = res
        for m, r in res.items():
            print(
                f"{placement:9} {m:12} {r['segments']:>5} {r['total_length_m']:>7.1f} "
                f"{_f(r['precision']):>6} {_f(r['recall']):>6} {_f(r['near_duplicates']):>6} "
                f"{_f(r['phantom_share']):>7} {_f(r['endpoint_error_m']):>7}"
            )
    print(
        "(thesis placement: echoes lie ~0.17 m in front of the walls by (4.15), E13; its "
        "precision and recall against the true walls measure that offset)"
    )
    return out


def bench_log(log: Path, max_scans: int | None) -> dict[str, Any]:
    scans = read_log(log, max_scans=max_scans).scans
    out: dict[str, Any] = {}
    print(f"\n2. {log.name}: {len(scans)} scans of {scans.angles_rad.shape[0]} beams")
    print(
        f"{'mode':6} {'method':12} {'segs':>6} {'length':>8} {'dups':>6} {'online':>6} "
        f"{'cross':>6} {'points':>8} {'points/s':>10} {'ratio':>6}"
    )
    for mode, frames in (("full", scan_points(scans)), ("sonar", sonar_like(scans).points)):
        origins = np.broadcast_to(scans.poses[:, None, :2], frames.shape).copy()
        res = score_log(frames, origins, PARAMS, sparse=mode == "sonar")
        out[mode] = res
        base = res["split-merge"]["points_per_s"]
        for m, r in res.items():
            ratio = r["points_per_s"] / base if base and r["points_per_s"] else None
            print(
                f"{mode:6} {m:12} {r['segments']:>6} {r['total_length_m']:>8.1f} "
                f"{_f(r['near_duplicates']):>6} {_f(r['consistency_online']):>6} "
                f"{_f(r['consistency_cross']):>6} {r['points']:>8} "
                f"{_f(r['points_per_s'], '.0f'):>10} {_f(ratio, '.2f'):>6}"
            )
        c = res["explaining"]
        print(
            f"{mode:6} ceiling of any explaining segment map (the places earlier scans saw): "
            "online "
            f"{_f(c['ceiling_online'])}, cross {_f(c['ceiling_cross'])}"
        )
    return out


def worst_case(n_points: int, seed: int = 0) -> dict[str, float]:
    """Every point new: short random walls of 8 points (fewer than NThr) all over 100 m."""
    rng = np.random.default_rng(seed)
    a = rng.uniform(-50, 50, (n_points // 8 + 1, 1, 2))
    ang = rng.uniform(0, np.pi, (a.shape[0], 1, 1))
    t = np.linspace(0, 0.3, 8)[None, :, None]
    p = (a + t * np.concatenate((np.cos(ang), np.sin(ang)), axis=2)).reshape(-1, 2)[:n_points]
    p = p + rng.normal(0, 0.01, p.shape)
    x = SegmentExtractor(PARAMS)
    t0 = time.perf_counter()
    for chunk in np.array_split(p, max(1, n_points // 360)):
        x.add_points(chunk)
    dt = time.perf_counter() - t0
    print(
        f"\n3. worst case, every point new: {n_points} points, {n_points / dt:.0f} points/s, "
        f"state {x.memory_bytes() / 1e6:.2f} MB"
    )
    return {"points": n_points, "points_per_s": n_points / dt, "state_mb": x.memory_bytes() / 1e6}


def targets(maps: dict[str, Any], logs: dict[str, Any]) -> list[tuple[str, float, str, bool]]:
    d = maps["sensor"]["explaining"]
    rows = [
        ("sim precision (sensor)", d["precision"], ">= 0.9", d["precision"] >= 0.9),
        ("sim recall (sensor)", d["recall"], ">= 0.7", d["recall"] >= 0.7),
        ("sim near-duplicates", d["near_duplicates"], "<= 0.05", d["near_duplicates"] <= 0.05),
        ("sim phantom share", d["phantom_share"], "<= 0.02", d["phantom_share"] <= 0.02),
    ]
    for name, log in logs.items():
        f, s = log["full"]["explaining"], log["sonar"]["explaining"]
        rows += [
            (
                f"{name} full near-duplicates",
                f["near_duplicates"],
                "<= 0.05",
                f["near_duplicates"] <= 0.05,
            ),
            (
                f"{name} full consistency (online)",
                f["consistency_online"],
                f">= 0.9 (ceiling {_f(f['ceiling_online'])})",
                f["consistency_online"] >= 0.9,
            ),
            (
                f"{name} sonar consistency (online)",
                s["consistency_online"],
                f">= 0.6 (ceiling {_f(s['ceiling_online'])})",
                s["consistency_online"] >= 0.6,
            ),
            (f"{name} full points/s", f["points_per_s"], ">= 100000", f["points_per_s"] >= 1e5),
        ]
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--logs",
        type=Path,
        nargs="*",
        default=None,
        help="CARMEN logs (default: every log in ../shared/data/carmen)",
    )
    ap.add_argument("--maps", type=Path, nargs="*", default=None, help="MobileSim maps")
    ap.add_argument("--seeds", type=int, default=10, help="paths per map (default 10)")
    ap.add_argument("--max-scans", type=int, default=None)
    ap.add_argument("--synthetic-points", type=int, default=100_000)
    ap.add_argument("--json", type=Path, default=None, help="also write the results here")
    args = ap.parse_args(argv)
    maps = args.maps if args.maps is not None else sorted((DATA / "maps").glob("*.map"))
    logs = args.logs if args.logs is not None else sorted((DATA / "carmen").glob("*.log.gz"))
    missing = [p for p in [*maps, *logs] if not p.is_file()]
    if missing or not maps or not logs:
        print(f"data not found: {missing or DATA}", file=sys.stderr)
        return 2
    try:
        import cv2  # noqa: F401  (the independent Hough of the comparison)
    except ImportError:
        print("the opencv method needs opencv: pip install -e '.[bench]'", file=sys.stderr)
        return 2
    print(
        f"methods: {', '.join(METHODS)}; resolutions Res_rho {PARAMS.res_rho_m} m, "
        f"Res_theta {PARAMS.res_theta_deg} deg, NThr {PARAMS.n_thr}, LThr {PARAMS.l_thr_m} m"
    )
    SegmentExtractor(PARAMS).add_points(np.random.default_rng(0).uniform(0, 1, (50, 2)))  # JIT
    map_res = bench_maps(maps, args.seeds)
    log_res = {p.name.split("-corrected")[0]: bench_log(p, args.max_scans) for p in logs}
    synth = worst_case(args.synthetic_points)
    print("\ntargets (explaining extractor):")
    rows = targets(map_res, log_res)
    for name, value, goal, ok in rows:
        print(f"  {name:34} {value:>10.3f} {goal:>24}  {'met' if ok else 'MISSED'}")
    if args.json:
        args.json.write_text(
            json.dumps(
                {"maps": map_res, "logs": log_res, "synthetic": synth, "targets": rows},
                indent=1,
                default=float,
            )
            + "\n"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
