"""``mpcteleop reproduce``: the experiments of chapter 6 under the thesis preset, and the
report."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from tqdm import tqdm

from ..outputs import output_dir
from .args import add_force_option, add_params_options, non_negative_int, params_from_args

__all__ = ["add_reproduce_parser", "run_reproduce"]


def add_reproduce_parser(sub: Any) -> None:
    """Register ``reproduce`` on the subcommand group ``sub``."""
    rep = sub.add_parser("reproduce", help="reproduce the experiments of chapter 6 and report")
    rep.add_argument("--out", default="out/reproduce", help="output folder")
    add_force_option(rep, "report folder at --out")
    rep.add_argument("--quick", action="store_true", help="shorter runs (for CI)")
    rep.add_argument(
        "--seed", type=non_negative_int, default=1, help="seed of every experiment (default 1)"
    )
    add_params_options(rep, default="thesis")  # reproduce is the thesis, by definition
    rep.add_argument("--quiet", action="store_true", help="no progress bars")
    rep.set_defaults(func=run_reproduce)


def run_reproduce(args: argparse.Namespace) -> int:
    """Run ``reproduce``; the exit code."""
    from ..report.reproduce import reproduce

    bars: dict[str, tqdm] = {}

    def progress(label: str, share: float) -> None:
        if args.quiet:
            return
        bar = bars.get(label)
        if bar is None:
            bar = bars[label] = tqdm(total=100, desc=label, unit="%", file=sys.stderr)
        bar.n = round(100 * share)
        bar.refresh()
        if share >= 1.0:
            bar.close()

    params = params_from_args(args)
    with output_dir(args.out, option="--out", force=args.force, kind="report") as tmp:
        reproduce(tmp, params, quick=args.quick, seed=args.seed, progress=progress)
    report = Path(args.out) / "report.md"
    print(f"wrote {report} and {report.with_suffix('.html')}")
    return 0
