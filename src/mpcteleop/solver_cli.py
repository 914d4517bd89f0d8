"""``mpcteleop bench solver``: the MPC solvers timed on the same problems in one run.

Problem sets: the synthetic near-wall sets of :mod:`mpcteleop.avoidance.bench` (10 and 40
segments, a 10,000-segment map for the culling, 240 points = 30 sweeps x 8 sonars), plus
problems recorded from closed-loop runs of the built-in scenarios near walls
(``rec-segments`` from ``corner`` and ``arena`` with ``mpc-lines``, ``rec-points`` from
``corridor`` with ``mpc-points``). The last solver named is the reference (SLSQP).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any, Literal

from .params import SystemParams

__all__ = ["add_bench_solver_parser", "run_bench_solver", "solver_table"]

_RECORD = {
    "rec-segments": ("mpc-lines", ("corner", "arena")),
    "rec-points": ("mpc-points", ("corridor",)),
}


def add_bench_solver_parser(subparsers: Any) -> argparse.ArgumentParser:
    p: argparse.ArgumentParser = subparsers.add_parser(
        "solver", help="time the MPC solvers against SLSQP on the same problems"
    )
    p.add_argument(
        "--sets",
        default="seg10,seg40,seg10k,pts240,rec-segments,rec-points",
        help="synthetic sets and recorded ones (rec-segments, rec-points)",
    )
    p.add_argument("--solvers", default="sqp,slsqp", help="the last one is the reference")
    p.add_argument("--episodes", type=int, default=20, help="episodes per synthetic set")
    p.add_argument("--steps", type=int, default=8, help="consecutive solves per episode")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", type=Path, help="write the results to this file")
    p.set_defaults(func=run_bench_solver)
    return p


def solver_table(results: dict[str, dict[str, dict[str, float]]]) -> str:
    """The results as a fixed-width table."""
    head = (
        f"{'set':13} {'solver':7} {'p50 ms':>8} {'p99 ms':>8} {'max ms':>8} {'success':>8}"
        f" {'speedup':>8} {'gap p50':>9} {'gap p95':>9} {'>1% worse':>9} {'n':>5}"
    )
    rows = [head]
    for name, by_solver in results.items():
        for solver, r in by_solver.items():
            rows.append(
                f"{name:13} {solver:7} {r['p50_ms']:8.3f} {r['p99_ms']:8.3f} {r['max_ms']:8.3f}"
                f" {r['success_rate']:8.2f} {r['speedup_vs_reference']:8.1f}"
                f" {r['cost_gap']:9.4f} {r['cost_gap_p95']:9.4f} {r['worse_1pct_rate']:9.2f}"
                f" {int(r['n']):5d}"
            )
    return "\n".join(rows)


def run_bench_solver(args: argparse.Namespace) -> int:
    from .avoidance.bench import SETS, run_solver_bench
    from .avoidance.recording import record_closed_loop

    params = SystemParams()
    sets = [s for s in args.sets.split(",") if s]
    unknown = [s for s in sets if s not in SETS and s not in _RECORD]
    if unknown:
        print(
            f"mpcteleop: error: unknown sets {unknown}; known: {', '.join([*SETS, *_RECORD])}",
            file=sys.stderr,
        )
        return 2
    solvers = args.solvers.split(",")
    synthetic = [s for s in sets if s in SETS]
    results = run_solver_bench(
        synthetic,
        solvers,
        n_episodes=args.episodes,
        n_steps=args.steps,
        seed=args.seed,
        params=params,
    )
    for name in (s for s in sets if s in _RECORD):
        assist, scenarios = _RECORD[name]
        print(f"recording {name} from {', '.join(scenarios)} ({assist})...", file=sys.stderr)
        episodes = record_closed_loop(scenarios, assist, params)
        kind: Literal["points", "segments"] = "segments" if assist == "mpc-lines" else "points"
        rec = run_solver_bench([], solvers, recorded=episodes, recorded_kind=kind, params=params)
        results[name] = rec["recorded"]
    print(solver_table(results))
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")
        print(f"wrote {args.json}")
    return 0
