"""Solver benchmark: the production SQP against scipy SLSQP and CasADi IPOPT on the same MPC
problems.

The same as ``mpcteleop bench solver`` (see :mod:`mpcteleop.cli.bench_solver`): synthetic
near-wall sets and problems recorded from closed-loop runs, every solver timed in the same
run, the speed-up against each reference and the cost gap to it, with the machine load.

    python benchmarks/bench_solver.py [--sets ...] [--solvers sqp,ipopt,slsqp] [--json FILE]
"""

from __future__ import annotations

import sys

from mpcteleop.cli import main

if __name__ == "__main__":
    sys.exit(main(["bench", "solver", *sys.argv[1:]]))
