"""``mpcteleop simulate``: one teleoperated run, its run folder, and optionally a bag and a
live Foxglove view."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from tqdm import tqdm

from ..errors import ConfigError
from ..outputs import check_output_dir, output_dir
from .args import (
    add_force_option,
    add_params_options,
    finite_float,
    non_negative_int,
    params_from_args,
    start_pose,
)
from .ros import add_ros_option, ros_imports

__all__ = ["add_simulate_parser", "run_simulate"]


def add_simulate_parser(sub: Any) -> None:
    """Register ``simulate`` on the subcommand group ``sub``."""
    from ..avoidance.registry import ASSISTS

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
    sim.set_defaults(func=run_simulate)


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


def run_simulate(args: argparse.Namespace) -> int:
    """Run ``simulate``; the exit code."""
    from ..report.run_folder import write_run
    from ..sim.session import RunSpec, check_duration, simulate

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
    if args.stamp_origin is not None and args.bag is None:
        raise ConfigError(
            f"--stamp-origin {args.stamp_origin}: it sets the stamps of --bag; add --bag OUT"
        )
    if args.bag is not None:
        ros_imports("rosbags")
    if args.foxglove is not None:
        ros_imports("foxglove")
    if args.bag is not None:  # written after the run: checked before it
        check_output_dir(args.bag, option="--bag", force=args.force, kind="bag")
    live = _live_view(args, spec, params)
    with output_dir(args.out, option="--out", force=args.force, kind="run") as tmp:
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
        from ..ros.trace_export import export_trace

        origin: Any = args.stamp_origin or "epoch"  # argparse's choices: epoch, zero
        count = export_trace(
            trace, args.bag, force=args.force, option="--bag", labels={"preset": args.preset},
            stamp_origin=origin,
        )  # fmt: skip
        print(f"wrote {args.bag} (rosbag2-mcap, stamps from {origin}, {count} messages)")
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
    from ..ros.live import LiveView, parse_address
    from ..sim.session import resolve_world

    host, port = parse_address(args.foxglove)
    world, _, _ = resolve_world(spec, params)
    live = LiveView(params, world.walls, host=host, port=port)
    print(f"serving the run to Foxglove at ws://{live.address}", file=sys.stderr)
    return live
