"""``mpcteleop bench solver``: the MPC solvers timed on the same problems in one run.

Problem sets: the synthetic near-wall sets of :mod:`mpcteleop.bench.solver` (10 and 40
segments, a 10,000-segment map for the culling, 240 points = 30 sweeps x 8 sonars), plus
problems recorded from closed-loop runs of the built-in scenarios near walls
(``rec-segments`` from ``corner`` and ``arena`` with ``mpc-lines``, ``rec-points`` from
``corridor`` with ``mpc-points``). Solvers: the production ``sqp`` and two references,
``slsqp`` (scipy, on the project's kernels) and ``ipopt`` (CasADi's IPOPT on the problem
written again symbolically; needs casadi). The last solver named is the reference of the
``speedup`` and ``gap`` columns; each reference that ran gets its own columns as well. The
machine load (1-minute, before and after each solver's run) is printed beside the figures.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
from pathlib import Path
from typing import Any, Literal

from ..errors import ConfigError
from ..outputs import json_text, output_file
from ..params import SystemParams
from .args import (
    add_force_option,
    add_params_options,
    non_negative_int,
    params_from_args,
    positive_int,
)

__all__ = ["add_bench_solver_parser", "run_bench_solver", "solver_table"]

_RECORD = {
    "rec-segments": ("mpc-lines", ("corner", "arena")),
    "rec-points": ("mpc-points", ("corridor",)),
}


def add_bench_solver_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``solver`` command to ``subparsers`` (of a ``bench`` parser)."""
    p: argparse.ArgumentParser = subparsers.add_parser(
        "solver", help="time the MPC solvers against SLSQP on the same problems"
    )
    p.add_argument(
        "--sets",
        default="seg10,seg40,seg10k,pts240,rec-segments,rec-points",
        help="synthetic sets and recorded ones (rec-segments, rec-points)",
    )
    p.add_argument(
        "--solvers",
        default="sqp,slsqp",
        help="sqp, sqp:N (at most N iterations), sqp-all or sqp-all:N (the SQP from every"
        " candidate start, the best end kept), slsqp, ipopt (CasADi; needs casadi); the last"
        " one is the reference of the speedup and gap columns (default sqp,slsqp)",
    )
    p.add_argument("--episodes", type=positive_int, default=20, help="episodes per synthetic set")
    p.add_argument("--steps", type=positive_int, default=8, help="consecutive solves per episode")
    p.add_argument(
        "--seed", type=non_negative_int, default=0, help="seed of the synthetic sets (default 0)"
    )
    p.add_argument("--json", type=Path, help="write the results to this file")
    add_force_option(p, "file at --json")
    add_params_options(p)
    p.set_defaults(func=run_bench_solver)
    return p


def solver_table(results: dict[str, dict[str, dict[str, float]]]) -> str:
    """The results as a fixed-width table.

    ``speedup`` and ``gap p50``/``gap p95``/``>1% worse``/``>1% better`` are against the
    last solver named;
    ``x R`` and ``gap R`` the speed-up and median cost gap against each reference R that ran;
    ``load`` the 1-minute load average before and after the solver's run, and the CPU count
    below the table; ``probe ms`` the CPU speed probe before and after it (``cpu_probe_ms``:
    a slower virtual CPU shows as a larger probe).
    """
    from ..bench.solver import REFERENCES

    rows_all = [r for by_solver in results.values() for r in by_solver.values()]
    refs = [ref for ref in REFERENCES if any(f"speedup_vs_{ref}" in r for r in rows_all)]
    head = (
        f"{'set':13} {'solver':10} {'p50 ms':>8} {'p99 ms':>8} {'max ms':>8} {'success':>8}"
        f" {'speedup':>8} {'gap p50':>9} {'gap p95':>9} {'>1% worse':>9} {'>1% better':>10}"
    )
    head += "".join(f" {'x ' + ref:>8} {'gap ' + ref:>10}" for ref in refs)
    head += f" {'load':>11} {'probe ms':>11} {'n':>5}"
    rows = [head]
    for name, by_solver in results.items():
        for solver, r in by_solver.items():
            row = (
                f"{name:13} {solver:10} {r['p50_ms']:8.3f} {r['p99_ms']:8.3f} {r['max_ms']:8.3f}"
                f" {r['success_rate']:8.2f} {r['speedup_vs_reference']:8.1f}"
                f" {r['cost_gap']:9.4f} {r['cost_gap_p95']:9.4f} {r['worse_1pct_rate']:9.2f}"
                f" {r['better_1pct_rate']:10.2f}"
            )
            for ref in refs:
                x, gap = r.get(f"speedup_vs_{ref}", math.nan), r.get(f"cost_gap_vs_{ref}", math.nan)
                row += f" {x:8.1f} {gap:10.4f}"
            load = _before_after(r, "load_1m", ".2f")
            probe = _before_after(r, "cpu_probe_ms", ".1f")
            rows.append(row + f" {load:>11} {probe:>11} {int(r['n']):5d}")
    cpus = {int(r["cpu_count"]) for r in rows_all if "cpu_count" in r}
    if cpus:
        rows.append(
            f"load: 1-minute load average before>after each run, on {min(cpus)} CPUs;"
            " probe: a fixed Python loop's best time (ms) before>after, larger on a slower CPU"
        )
    return "\n".join(rows)


def _before_after(r: dict[str, float], key: str, fmt: str) -> str:
    """``before>after`` of one figure measured around a solver's run (nan when absent)."""
    return ">".join(format(r.get(f"{key}_{when}", math.nan), fmt) for when in ("before", "after"))


def _solvers(text: str) -> list[str]:
    """The ``--solvers`` list: ``sqp``, ``sqp:N`` (at most N iterations), ``sqp-all`` or
    ``sqp-all:N`` (multi-start), ``slsqp`` or ``ipopt`` (which needs casadi: checked here,
    before any work)."""
    solvers = [v for v in text.split(",") if v]
    for solver in solvers:
        name, _, cap = solver.partition(":")
        plain = solver in ("sqp", "sqp-all", "slsqp", "ipopt")
        capped = name in ("sqp", "sqp-all") and cap.isdigit() and int(cap) >= 1
        if not (plain or capped):
            raise ConfigError(
                f"--solvers: unknown solver {solver!r}; use sqp, sqp:N, sqp-all, sqp-all:N"
                " (N >= 1), slsqp or ipopt"
            )
    if not solvers:
        raise ConfigError("--solvers: name at least one solver")
    if "ipopt" in solvers:
        from ..avoidance.mpc.ipopt_reference import CASADI_HINT, import_casadi

        try:
            import_casadi()
        except ImportError:
            raise ConfigError(f"--solvers: {CASADI_HINT}") from None
    return solvers


def _sets(text: str) -> list[str]:
    from ..bench.solver import SETS

    sets = [s for s in text.split(",") if s]
    unknown = [s for s in sets if s not in SETS and s not in _RECORD]
    if unknown or not sets:
        known = ", ".join([*SETS, *_RECORD])
        raise ConfigError(f"--sets: unknown sets {unknown}; known: {known}")
    return sets


def run_bench_solver(args: argparse.Namespace) -> int:
    """Run ``mpcteleop bench solver``: time the solvers, print the table, write ``--json``."""
    sets, solvers = _sets(args.sets), _solvers(args.solvers)
    params = params_from_args(args)
    with contextlib.ExitStack() as stack:
        # The --json target is checked and reserved before the minutes of work, not after.
        tmp: Path | None = None
        if args.json is not None:
            tmp = stack.enter_context(output_file(args.json, option="--json", force=args.force))
        results = _bench(sets, solvers, args, params)
        print(solver_table(results))
        if tmp is not None:
            tmp.write_text(json_text(results), encoding="utf-8")
    if args.json is not None:
        print(f"wrote {args.json}")
    return 0


def _bench(
    sets: list[str], solvers: list[str], args: argparse.Namespace, params: SystemParams
) -> dict[str, dict[str, dict[str, float]]]:
    """The synthetic sets, then the sets recorded from closed-loop runs."""
    from ..bench.recording import record_closed_loop
    from ..bench.solver import SETS, run_solver_bench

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
    return results
