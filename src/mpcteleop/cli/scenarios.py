"""``mpcteleop scenarios``: the built-in scenarios, one per line."""

from __future__ import annotations

import argparse
from typing import Any

__all__ = ["add_scenarios_parser", "run_scenarios"]


def add_scenarios_parser(sub: Any) -> None:
    """Register ``scenarios`` on the subcommand group ``sub``."""
    scen = sub.add_parser("scenarios", help="list the built-in scenarios")
    scen.set_defaults(func=run_scenarios)


def run_scenarios(args: argparse.Namespace) -> int:
    """Run ``scenarios``; the exit code."""
    from ..sim.scenarios import SCENARIOS

    for sc in SCENARIOS.values():
        print(f"{sc.name:10s} {sc.duration_s:5.1f} s  {sc.assist:10s}  {sc.description}")
    return 0
