"""Command-line interface: parse, load, call the library, set the exit code.

Exit codes: 0 success, 2 bad input (a file, a parameter, a name), 1 anything unexpected.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from tqdm import tqdm

from .cli_args import (
    add_force_option,
    add_params_options,
    finite_float,
    non_negative_int,
    params_from_args,
    start_pose,
)
from .errors import ConfigError, MpcteleopError
from .outputs import output_dir
from .ros_cli import add_export_parser, add_replay_parser, add_ros_option, ros_imports

__all__ = ["main"]


def _progress_bar(label: str, enabled: bool) -> tuple[tqdm | None, object]:
    if not enabled:
        return None, None
    bar = tqdm(total=100, desc=label, unit="%", file=sys.stderr, leave=False)

    def update(share: float) -> None:
        bar.n = round(100 * share)
        bar.refresh()

    return bar, update


def _fmt(value: Any, digits: int) -> str:
    """A metric for the summary line; null metrics (no wall in the world...) read n/a."""
    return "n/a" if value is None else f"{value:.{digits}f}"


def _cmd_simulate(args: argparse.Namespace) -> int:
    from .report.run_folder import write_run
    from .sim.session import RunSpec, check_duration, simulate

    spec = RunSpec(
        scenario=args.scenario,
        world_file=args.world,
        start=args.start,
        assist=args.assist,
        operator=args.operator,
        duration_s=args.duration,
        seed=args.seed,
    )
    params = params_from_args(args)
    if args.duration is not None:
        check_duration(args.duration, params, "--duration", assisted=args.assist != "none")
    if args.bag is not None:
        ros_imports("rosbags")
    if args.foxglove is not None:
        ros_imports("foxglove")
    if args.bag is not None and Path(args.bag).exists() and not args.force:
        raise ConfigError(f"--bag {args.bag}: already exists; use --force to replace it")
    live = _live_view(args, spec, params)
    with output_dir(args.out, option="--out", force=args.force, marker="manifest.json") as tmp:
        bar, update = _progress_bar("simulate", not args.quiet)
        try:
            trace = simulate(
                spec,
                params,
                progress=update,  # type: ignore[arg-type]
                observer=live.observe if live is not None else None,
            )
        finally:
            if live is not None:
                live.close()
        if bar is not None:
            bar.close()
        metrics = write_run(trace, tmp)
    if args.bag is not None:
        from .ros.trace_export import export_trace

        labels = {"preset": args.preset}
        count = export_trace(trace, args.bag, force=args.force, option="--bag", labels=labels)
        print(f"wrote {args.bag} (rosbag2-mcap, {count} messages)")
    print(
        f"{metrics['scenario']}: assist={metrics['assist']} operator={metrics['operator']} "
        f"seed={metrics['seed']} collisions={metrics['collisions']} "
        f"min_clearance={_fmt(metrics['min_clearance_m'], 3)} m "
        f"tracking_rms={_fmt(metrics['tracking_rms_m'], 4)} m "
        f"realtime_factor={_fmt(metrics['realtime_factor'], 1)}"
    )
    print(f"wrote {args.out}/trace.npz, manifest.json, metrics.json, run.png")
    return 0


def _live_view(args: argparse.Namespace, spec: Any, params: Any) -> Any:
    """The Foxglove server ``--foxglove`` asks for, or None."""
    if args.foxglove is None:
        return None
    from .ros.live import LiveView, parse_address
    from .sim.session import resolve_world

    host, port = parse_address(args.foxglove)
    world, _, _ = resolve_world(spec)
    live = LiveView(params, world.walls, host=host, port=port)
    print(f"serving the run to Foxglove at ws://{live.address}", file=sys.stderr)
    return live


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from .report.reproduce import reproduce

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
    with output_dir(
        args.out, option="--out", force=args.force, marker="report.md", what="a report"
    ) as tmp:
        reproduce(tmp, params, quick=args.quick, seed=args.seed, progress=progress)
    report = Path(args.out) / "report.md"
    print(f"wrote {report} and {report.with_suffix('.html')}")
    return 0


def _cmd_scenarios(args: argparse.Namespace) -> int:
    from .sim.scenarios import SCENARIOS

    for sc in SCENARIOS.values():
        print(f"{sc.name:10s} {sc.duration_s:5.1f} s  {sc.assist:10s}  {sc.description}")
    return 0


def _build_parser() -> argparse.ArgumentParser:
    from .avoidance.registry import ASSISTS

    parser = argparse.ArgumentParser(
        prog="mpcteleop",
        description="Model-predictive collision avoidance for teleoperated mobile robots.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    sim = sub.add_parser("simulate", help="simulate one teleoperated run and write its trace")
    where = sim.add_mutually_exclusive_group(required=True)
    where.add_argument("--scenario", help="a built-in scenario (see `mpcteleop scenarios`)")
    where.add_argument("--world", help="a world file: .yaml/.yml/.json or a MobileSim .map")
    sim.add_argument("--start", type=start_pose, help="start pose X,Y,THETA_DEG [m, m, deg]")
    sim.add_argument(
        "--assist", default="none", choices=sorted(ASSISTS), help="assistance method (default none)"
    )
    sim.add_argument("--operator", default="path", help="path | careless | replay:FILE.csv")
    sim.add_argument("--duration", type=finite_float, help="simulated time [s] (scenario default)")
    sim.add_argument(
        "--seed", type=non_negative_int, default=0, help="seeds sonar noise and faults (default 0)"
    )
    sim.add_argument("--out", default="out/run", help="output folder (default out/run)")
    add_force_option(sim, "run folder at --out")
    add_params_options(sim)
    sim.add_argument("--quiet", action="store_true", help="no progress bar")
    add_ros_option(sim)
    sim.set_defaults(func=_cmd_simulate)

    rep = sub.add_parser("reproduce", help="reproduce the experiments of chapter 6 and report")
    rep.add_argument("--out", default="out/reproduce", help="output folder")
    add_force_option(rep, "report folder at --out")
    rep.add_argument("--quick", action="store_true", help="shorter runs (for CI)")
    rep.add_argument(
        "--seed", type=non_negative_int, default=1, help="seed of every experiment (default 1)"
    )
    add_params_options(rep, default="thesis")  # reproduce is the thesis, by definition
    rep.add_argument("--quiet", action="store_true", help="no progress bars")
    rep.set_defaults(func=_cmd_reproduce)

    scen = sub.add_parser("scenarios", help="list the built-in scenarios")
    scen.set_defaults(func=_cmd_scenarios)

    add_export_parser(sub)
    add_replay_parser(sub)
    from .lines_cli import add_lines_parser, run_lines

    add_lines_parser(sub).set_defaults(func=run_lines)
    from .compile_cli import add_compile_parser

    add_compile_parser(sub)

    from .drive_cli import add_drive_parser

    add_drive_parser(sub)

    from .bench_cli import add_bench_closed_loop_parser

    bench = sub.add_parser("bench", help="benchmarks: the MPC solvers, closed-loop sweeps")
    bench_sub = bench.add_subparsers(dest="bench_command", required=True)
    add_bench_closed_loop_parser(bench_sub)
    from .solver_cli import add_bench_solver_parser

    add_bench_solver_parser(bench_sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``mpcteleop`` command."""
    parser = _build_parser()
    args = parser.parse_args(argv)
    try:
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


if __name__ == "__main__":
    sys.exit(main())
