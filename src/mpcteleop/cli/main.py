"""The ``mpcteleop`` command: the parser of every subcommand, and one error style.

Each subcommand lives in its own module of this package (``add_*_parser`` registers it,
``run_*`` runs it). Exit codes: 0 success, 2 bad input (a file, a parameter, a name: the
message names it), 1 the machine (a full disk, a vanished folder), 130 interrupted.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from collections.abc import Sequence
from typing import Any, TextIO

from ..errors import MpcteleopError, MpcteleopWarning
from .bags import add_export_parser, add_replay_parser
from .bench_closed_loop import add_bench_closed_loop_parser
from .bench_solver import add_bench_solver_parser
from .compile import add_compile_parser
from .drive import add_drive_parser
from .lines import add_lines_parser, run_lines
from .node import add_node_parser, add_robot_sim_parser
from .reproduce import add_reproduce_parser
from .scenarios import add_scenarios_parser
from .simulate import add_simulate_parser

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    """The ``mpcteleop`` argument parser with every subcommand."""
    parser = argparse.ArgumentParser(
        prog="mpcteleop",
        description="Model-predictive collision avoidance for teleoperated mobile robots.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    add_simulate_parser(sub)
    add_reproduce_parser(sub)
    add_scenarios_parser(sub)

    add_export_parser(sub)
    add_replay_parser(sub)
    add_lines_parser(sub).set_defaults(func=run_lines)
    add_compile_parser(sub)
    add_drive_parser(sub)
    add_node_parser(sub)
    add_robot_sim_parser(sub)
    bench = sub.add_parser("bench", help="benchmarks: the MPC solvers, closed-loop sweeps")
    bench_sub = bench.add_subparsers(dest="bench_command", required=True)
    add_bench_closed_loop_parser(bench_sub)
    add_bench_solver_parser(bench_sub)
    return parser


def _show_warning(
    message: Warning | str,
    category: type[Warning],
    filename: str,
    lineno: int,
    file: TextIO | None = None,
    line: str | None = None,
    *,
    _default: Any = warnings.showwarning,
) -> None:
    """The project's warnings in the command's style (``mpcteleop: warning: ...``, the
    message names the file); any other warning as Python shows it."""
    if issubclass(category, MpcteleopWarning):
        print(f"mpcteleop: warning: {message}", file=file or sys.stderr)
    else:
        _default(message, category, filename, lineno, file, line)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``mpcteleop`` command."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _show_warning
            code: int = args.func(args)
    except MpcteleopError as exc:
        print(f"mpcteleop: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # the machine, not the input: a full disk, a vanished folder
        print(f"mpcteleop: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("mpcteleop: interrupted", file=sys.stderr)
        return 130
    return code
