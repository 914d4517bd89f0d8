"""A small closed-loop sweep from Python: generated cases, each driven under two methods.

    python examples/sweep.py [RUNS]

What ``mpcteleop bench closed-loop`` does, with its pieces in view: a ``SweepConfig`` draws
the cases (a world kind, an operator, a fault) from seeds, ``tasks()`` pairs each with each
method, ``run_task`` simulates one run until the goal or the time limit, and ``summarize``
gives every rate with its 95 % interval and the per-case differences. The command adds the
results folder that resumes, worker processes or a Dask cluster, and the report files.
"""

from __future__ import annotations

import sys
from typing import Any

import mpcteleop
from mpcteleop.bench.closed_loop import SweepConfig, run_task
from mpcteleop.bench.summary import summarize


def main(runs: int = 4, duration_s: float | None = None) -> dict[str, Any]:
    """The summary of ``runs`` train cases (corridors and doorways) under the force field and
    the default MPC on points (``duration_s`` None: the command's time per case)."""
    methods = ("force-field", "mpc-points")
    config = SweepConfig(
        runs=runs,
        methods=methods,
        split="train",
        duration_s=duration_s,
        kinds=("corridor", "doorway"),
        params=mpcteleop.preset("default"),
    )
    records = [run_task(task) for task in config.tasks()]
    return summarize(records, methods)


if __name__ == "__main__":
    summary = main(int(sys.argv[1]) if len(sys.argv) > 1 else 4)
    for method, row in summary["methods"].items():
        hit, goal = row["collided"], row["goal_reached"]
        print(
            f"{method:>12}: collided {hit['k']}/{hit['n']}, goal {goal['k']}/{goal['n']} "
            f"[{goal['lo']:.2f}, {goal['hi']:.2f}]"
        )
