"""``mpcteleop bench closed-loop``: the closed-loop benchmark sweep from the command line.

The main CLI wires :func:`add_bench_closed_loop_parser` under its ``bench`` command; this
module is wired into ``mpcteleop bench closed-loop`` by :mod:`mpcteleop.cli`.

Exit codes: 0 success, 2 bad input, 1 when some runs failed (they are in results.jsonl with
an ``error`` field and run again on the next resume).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from ..data_paths import shared_data_dir
from ..errors import ConfigError
from .args import (
    add_params_options,
    finite_float,
    non_negative_int,
    params_from_args,
    positive_int,
    share,
)

__all__ = ["add_bench_closed_loop_parser", "default_maps", "run_bench_closed_loop"]

DEFAULT_METHODS = "none,force-field,stop-zones,cbf"
# The generator's KINDS and the maps (spelled out: the generator is imported only to run).
DEFAULT_KINDS = "corridor,doorway,lturn,clutter,posts,furniture,mixed,map"


def default_maps() -> list[str]:
    """The ``.map`` files of the shared data folder (``MPCTELEOP_SHARED_DATA`` or
    ``../shared/data`` beside the repository), or none when it is absent."""
    return sorted(str(p) for p in (shared_data_dir() / "maps").glob("*.map"))


def _csv(text: str) -> tuple[str, ...]:
    return tuple(v.strip() for v in text.split(",") if v.strip())


def _push_range(text: str) -> tuple[float, float]:
    """``LO-HI`` [N] as (LO, HI), 0 < LO <= HI, finite."""
    lo, sep, hi = text.partition("-")
    try:
        values = (float(lo), float(hi)) if sep else (math.nan, math.nan)
    except ValueError:
        values = (math.nan, math.nan)
    if not (all(math.isfinite(v) for v in values) and 0.0 < values[0] <= values[1]):
        raise argparse.ArgumentTypeError(
            f"expected LO-HI in newtons with 0 < LO <= HI (e.g. 5-100), got {text!r}"
        )
    return values


def add_bench_closed_loop_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``closed-loop`` command to ``subparsers`` (of a ``bench`` parser)."""
    p: argparse.ArgumentParser = subparsers.add_parser(
        "closed-loop",
        help="many seeded closed-loop runs of each assistance method, with a summary",
        description=(
            "Run N generated cases (world, operator, seeds) with every method; results are "
            "appended to OUT/results.jsonl as they finish (a rerun resumes), then "
            "OUT/summary.json, summary.md and summary.png are written."
        ),
    )
    p.add_argument(
        "--runs", type=positive_int, required=True, help="number of cases (each run per method)"
    )
    p.add_argument(
        "--methods",
        type=_csv,
        default=_csv(DEFAULT_METHODS),
        help=f"ASSIST or ASSIST@PRESET, comma-separated (default {DEFAULT_METHODS}); "
        "ASSIST alone runs under --preset, e.g. mpc-lines@thesis,mpc-lines,cbf",
    )
    p.add_argument(
        "--ablation",
        type=_csv,
        default=(),
        metavar="ASSISTS",
        help="also run these MPC methods (e.g. mpc-lines) under default~LEVER for every "
        "lever of the default preset: the default without that one departure",
    )
    p.add_argument(
        "--fault-share",
        type=share,
        default=0.0,
        help="share of cases that carry one injected fault (sonar stop, dropouts, solver "
        "failures, NaN or silent hand force); default 0",
    )
    p.add_argument(
        "--push",
        type=_push_range,
        default=None,
        metavar="LO-HI",
        help="careless operators push with a force drawn in [LO, HI] N (e.g. 5-100, up to "
        "watchdog.hand_force_max) instead of the preset's push x U(0.6, 1.6)",
    )
    p.add_argument(
        "--careless-share",
        type=share,
        default=None,
        metavar="S",
        help="share of careless operators among the drawn ones (default 0.25); 1 with --push "
        "gives every case a hard hand",
    )
    p.add_argument(
        "--workers", type=non_negative_int, default=2, help="local processes (0: in-process)"
    )
    p.add_argument("--scheduler", help="Dask scheduler address (tcp://host:8786): run there")
    p.add_argument("--out", default="out/bench", help="output folder (default out/bench)")
    p.add_argument(
        "--split", default="heldout", choices=("train", "heldout"), help="seed range of cases"
    )
    p.add_argument(
        "--seed", type=non_negative_int, default=0, help="first case seed within the split"
    )
    p.add_argument(
        "--duration",
        type=finite_float,
        default=None,
        help="simulated time per run [s] (default: 15 s + path length / 0.2 m/s per case); "
        "a run ends once the goal is reached",
    )
    p.add_argument(
        "--kinds",
        type=_csv,
        default=_csv(DEFAULT_KINDS),
        help="world kinds (map: MobileSim maps, dropped when there are none; default: "
        + DEFAULT_KINDS
        + ")",
    )
    p.add_argument(
        "--maps", nargs="*", help="MobileSim .map files or folders (default: the shared data)"
    )
    add_params_options(p, preset_help="preset of methods without @PRESET")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run_bench_closed_loop)
    return p


def _maps(args: argparse.Namespace) -> tuple[str, ...]:
    if args.maps is None:
        return tuple(default_maps())
    out: list[str] = []
    for item in args.maps:
        path = Path(item)
        if path.is_dir():
            out += sorted(str(p) for p in path.glob("*.map"))
        elif path.is_file() and path.suffix == ".map":
            out.append(str(path))
        else:
            raise ConfigError(f"--maps: {item} is neither a .map file nor a folder")
    return tuple(out)


def run_bench_closed_loop(args: argparse.Namespace) -> int:
    """Run the sweep ``args`` describes; print the summary table; return the exit code."""
    from ..avoidance.registry import ASSISTS, make_assist
    from ..bench.closed_loop import SweepConfig, check_sweep_folder, run_sweep, split_method
    from ..bench.executors import make_executor
    from ..bench.summary import summary_markdown, write_summary
    from ..params import SystemParams
    from ..presets import LEVERS
    from ..sim.generator import KINDS
    from ..sim.session import check_duration

    params = params_from_args(args)
    methods = list(args.methods)
    for name in dict.fromkeys(args.ablation):
        if not name.startswith("mpc-"):
            raise ConfigError(f"--ablation: {name!r} is not an MPC method (mpc-points, mpc-lines)")
        methods += [f"{name}@default~{lever.name}" for lever in LEVERS]
    method_params: dict[str, SystemParams] = {}
    for m in methods:
        name, preset_name = split_method(m)
        if name not in ASSISTS:
            raise ConfigError(f"--methods: unknown method {name!r}; known: {', '.join(ASSISTS)}")
        if preset_name is not None:
            method_params[m] = params_from_args(args, preset_name)
        if args.duration is not None:
            check_duration(
                args.duration, method_params.get(m, params), "--duration", name != "none"
            )
        try:
            make_assist(name, method_params.get(m, params))
        except ImportError as exc:
            raise ConfigError(f"method {m!r} is not available here: {exc}") from None
    unknown = [k for k in args.kinds if k not in (*KINDS, "map")]
    if unknown:
        raise ConfigError(f"unknown world kind(s) {unknown}; known: {', '.join(KINDS)}, map")
    maps = _maps(args)
    kinds = tuple(args.kinds)
    if "map" in kinds and not maps:
        kinds = tuple(k for k in kinds if k != "map")
        print("bench: no .map files found, world kind 'map' dropped", file=sys.stderr)
    if not kinds:
        raise ConfigError("no world kinds left to draw from")
    if "map" in kinds:
        from ..bench.cases import check_maps

        check_maps(maps)
    hand_max = min(p.watchdog.hand_force_max[0] for p in [params, *method_params.values()])
    if args.push is not None and args.push[1] > hand_max:
        lo, hi = args.push
        raise ConfigError(
            f"--push {lo:g}-{hi:g}: a push beyond watchdog.hand_force_max = {hand_max:g} N is "
            "rejected by the guard as a sensor fault (no push at all)"
        )
    config = SweepConfig(
        runs=args.runs,
        methods=tuple(methods),
        split=args.split,
        seed=args.seed,
        duration_s=args.duration,
        kinds=kinds,
        maps=maps,
        params=params,
        method_params=method_params,
        fault_share=args.fault_share,
        push_n=args.push,
        careless_share=args.careless_share,
    )
    check_sweep_folder(args.out, config)  # before the workers start
    try:
        executor = make_executor(args.workers, args.scheduler)
    except ImportError as exc:
        raise ConfigError(f"--scheduler needs dask[distributed]: {exc}") from None
    with executor:
        result = run_sweep(config, executor, args.out, progress=not args.quiet)
    summary = write_summary(result.records, config.methods, args.out)
    print(summary_markdown(summary), end="")
    print(
        f"ran {result.ran}, skipped {result.skipped} already done, failed {result.failed}; "
        f"wrote {args.out}/results.jsonl, summary.json, summary.md, summary.png"
    )
    return 1 if result.failed else 0
