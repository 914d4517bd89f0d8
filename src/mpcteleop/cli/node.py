"""``mpcteleop node`` and ``mpcteleop robot-sim``: the assistance as a live ROS node, and
the project's P3-DX for it to drive.

``mpcteleop node --transport ros2|ros1 [--assist A] [--preset P] [--params F]
[--remap FROM:=TO ...] [--duration S]`` runs :class:`~mpcteleop.node.core.NodeCore` behind
the chosen adapter until interrupted (or for ``--duration`` seconds); the ``[node]`` group
of ``--params`` holds the node's own settings (:class:`~mpcteleop.node.params.NodeParams`).

``mpcteleop robot-sim --transport ros2|ros1 (--scenario NAME | --world FILE) [--laser]``
runs :class:`~mpcteleop.node.robot_sim.RobotSim` in real time on RosAria's topics.

ROS 1 needs Debian's rospy (apt-get install python3-rospy ...) and a rosmaster at
``ROS_MASTER_URI``; ROS 2 the ``ros2`` extra (``pip install 'mpcteleop[ros2]'``: Cyclone
DDS), with ``ROS_DOMAIN_ID`` and ``CYCLONEDDS_URI`` as ROS 2 reads them.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
from typing import Any

from ..config import preset
from .args import add_params_options, finite_float, non_negative_int

__all__ = ["add_node_parser", "add_robot_sim_parser", "remap_rule"]


def remap_rule(text: str) -> str:
    """A ``FROM:=TO`` topic remapping, both names non-empty and free of spaces."""
    src, sep, dst = text.partition(":=")
    if not sep or not src or not dst or any(c.isspace() for c in text):
        raise argparse.ArgumentTypeError(f"wants FROM:=TO (two topic names), got {text!r}")
    return text


def _positive_seconds(text: str) -> float:
    value = finite_float(text)
    if value <= 0.0:
        raise argparse.ArgumentTypeError(f"must be a positive number of seconds, got {text!r}")
    return value


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--transport",
        required=True,
        choices=("ros2", "ros1"),
        help="ROS 2 (Cyclone DDS) or ROS 1 (rospy)",
    )
    add_params_options(p)
    p.add_argument("--remap", action="append", default=[], type=remap_rule, metavar="FROM:=TO",
                   help="rename a topic (repeatable), e.g. /scan:=/base_scan")  # fmt: skip
    p.add_argument("--duration", type=_positive_seconds, help="stop after this many seconds")


def add_node_parser(sub: Any) -> None:
    """Register ``node`` on the subcommand group ``sub``."""
    from ..avoidance.registry import ASSISTS

    p = sub.add_parser("node", help="run the assistance as a live ROS 1 / ROS 2 node")
    p.add_argument("--assist", default="mpc-lines", choices=sorted(ASSISTS),
                   help="assistance method (default mpc-lines)")  # fmt: skip
    _common(p)
    p.set_defaults(func=run_node)


def add_robot_sim_parser(sub: Any) -> None:
    """Register ``robot-sim`` on the subcommand group ``sub``."""
    p = sub.add_parser("robot-sim", help="the simulated P3-DX on RosAria's topics, in real time")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--scenario", help="a built-in scenario (see `mpcteleop scenarios`)")
    where.add_argument("--world", help="a world file: .yaml/.yml/.json or a MobileSim .map")
    p.add_argument("--laser", action="store_true", help="a 180-beam 2D laser on /scan too")
    p.add_argument("--seed", type=non_negative_int, default=0, help="seeds the sonar noise")
    _common(p)
    p.set_defaults(func=run_robot_sim)


def _stop_event(duration_s: float | None) -> threading.Event:
    """Set by SIGINT, SIGTERM or after ``duration_s``."""
    stop = threading.Event()

    def handler(signum: int, frame: Any) -> None:
        stop.set()

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
    if duration_s is not None:
        timer = threading.Timer(duration_s, stop.set)
        timer.daemon = True
        timer.start()
    return stop


def run_node(args: argparse.Namespace) -> int:
    """Run ``node``; the exit code."""
    from ..avoidance.registry import make_assist
    from ..node.core import NodeCore
    from ..node.params import load_node_params

    params, node = load_node_params(args.params, preset(args.preset))
    if args.transport == "ros1":
        from ..node.ros1 import ros1

        ros1()  # fail early, before the kernels load
    else:
        from ..node.ros2 import dds, domain_id

        dds()  # fail early (exit 2) on a missing extra or a bad ROS_DOMAIN_ID
        domain_id()

    def warn(text: str) -> None:
        print(f"mpcteleop node: warning: {text}", file=sys.stderr)

    core = NodeCore(params, node, make_assist(args.assist, params), warn)
    print(f"mpcteleop node: {args.assist} ({args.preset}) ready after {core.warmup_s:.1f} s "
          f"of warm-up, transport {args.transport}", file=sys.stderr, flush=True)  # fmt: skip
    stop = _stop_event(args.duration)
    if args.transport == "ros1":
        from ..node.ros1 import run_node as run

        run(core, args.remap, stop)
    else:
        from ..node.ros2 import run_node as run2

        run2(core, args.remap, stop)
    print(json.dumps(core.counters(), sort_keys=True))
    return 0


def run_robot_sim(args: argparse.Namespace) -> int:
    """Run ``robot-sim``; the exit code."""
    from ..node.params import load_node_params
    from ..node.robot_sim import RobotSim
    from ..sim.session import RunSpec, resolve_world

    params, _ = load_node_params(args.params, preset(args.preset))
    spec = RunSpec(scenario=args.scenario, world_file=args.world, start=None, assist="none",
                   operator="path", duration_s=None, seed=args.seed)  # fmt: skip
    world, _, _ = resolve_world(spec, params)
    if args.transport == "ros1":
        from ..node.ros1 import ros1

        ros1()
    else:
        from ..node.ros2 import dds, domain_id

        dds()  # fail early (exit 2) on a missing extra or a bad ROS_DOMAIN_ID
        domain_id()
    sim = RobotSim(world, params, seed=args.seed)
    stop = _stop_event(args.duration)
    print(f"robot-sim: {world.name}, transport {args.transport}", file=sys.stderr, flush=True)
    if args.transport == "ros1":
        from ..node.ros1 import run_robot_sim as run

        run(sim, params, args.laser, args.remap, stop)
    else:
        from ..node.ros2 import run_robot_sim as run2

        run2(sim, params, args.laser, args.remap, stop)
    print(json.dumps({"contacts": sim.contacts, "pose": [float(v) for v in sim.pose]}))
    return 0
