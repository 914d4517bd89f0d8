"""Pinned at a wall: the careless operator pushes straight at a wall of a building map.

For each MobileSim map of the shared data, ``--poses`` random start poses at least 0.45 m
from every wall with a wall 0.5-1.2 m straight ahead (drawn from a fixed seed per map); each
is driven 20 s by the careless operator (a constant push, no turn asked) under each preset
variant. Printed per variant and method: the runs held at an obstacle (report/held.py), the
mean yaw-rate p95 and reversals per second while held with no turn asked, and how many runs
break the targets (0.2 rad/s; 0.5 reversals per s), beside the same runs without the
``infeasible-floor`` lever (E33).

    python benchmarks/bench_pinned.py [--poses 10] [--methods mpc-lines,mpc-points]
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

import mpcteleop
from mpcteleop.data_paths import shared_data_dir
from mpcteleop.geometry import point_segment_distance
from mpcteleop.report.held import held_metrics

MAPS = ("ActivMediaLab", "office", "triangle")
VARIANTS = ("default", "default~infeasible-floor")
P95_TARGET, REVERSAL_TARGET = 0.2, 0.5


def pinned_poses(walls: np.ndarray, n: int, seed: int) -> list[tuple[float, float, float]]:
    """``n`` poses clear of the walls by 0.45 m with a wall 0.5-1.2 m straight ahead."""
    lo = np.minimum(walls[:, :2], walls[:, 2:]).min(axis=0)
    hi = np.maximum(walls[:, :2], walls[:, 2:]).max(axis=0)
    rng, out = np.random.default_rng(seed), []
    steps = np.arange(0.3, 1.3, 0.01)
    while len(out) < n:
        p, th = rng.uniform(lo, hi), float(rng.uniform(-math.pi, math.pi))
        if point_segment_distance(p[None], walls).min() < 0.45:
            continue
        ray = p + steps[:, None] * np.array([math.cos(th), math.sin(th)])
        hit = np.flatnonzero(point_segment_distance(ray, walls).min(axis=1) < 0.005)
        if hit.size and 0.5 <= steps[hit[0]] <= 1.2:
            out.append((float(p[0]), float(p[1]), th))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--poses", type=int, default=10, help="start poses per map (default 10)")
    ap.add_argument("--methods", default="mpc-lines,mpc-points")
    args = ap.parse_args()
    maps = [shared_data_dir() / "maps" / f"{m}.map" for m in MAPS]
    missing = [str(m) for m in maps if not m.is_file()]
    if missing:
        print(f"bench_pinned: missing maps: {', '.join(missing)}", file=sys.stderr)
        sys.exit(2)
    rows: dict[tuple[str, str], list[dict[str, float]]] = {}
    for k, path in enumerate(maps):
        walls = mpcteleop.load_world(path).walls
        for pose in pinned_poses(walls, args.poses, 100 + k):
            for variant in VARIANTS:
                params = mpcteleop.preset(variant)
                for method in args.methods.split(","):
                    spec = mpcteleop.RunSpec(
                        world_file=str(path), start=pose, assist=method,
                        operator="careless", duration_s=20.0, seed=3,
                    )  # fmt: skip
                    held = held_metrics(mpcteleop.simulate(spec, params))
                    rows.setdefault((variant, method), []).append(held)
    print(f"{args.poses} poses on each of {', '.join(MAPS)}; careless operator, 20 s, seed 3")
    for (variant, method), runs in rows.items():
        p95 = np.array([r["held_yaw_rate_p95_rad_s"] for r in runs], dtype=float)
        rev = np.array([r["held_yaw_sign_changes_per_s"] for r in runs], dtype=float)
        ok = np.isfinite(p95)
        print(
            f"{variant:>26} {method:>10}: held {int(ok.sum())}/{len(runs)}, "
            f"yaw p95 mean {np.nanmean(p95):.3f} rad/s (max {np.nanmax(p95):.3f}, "
            f"{int((p95[ok] > P95_TARGET).sum())} above {P95_TARGET}), reversals mean "
            f"{np.nanmean(rev):.3f}/s (max {np.nanmax(rev):.3f}, "
            f"{int((rev[ok] > REVERSAL_TARGET).sum())} above {REVERSAL_TARGET})"
        )


if __name__ == "__main__":
    main()
