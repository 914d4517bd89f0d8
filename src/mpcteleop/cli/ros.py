"""``mpcteleop export`` and ``mpcteleop replay``: runs as ROS bags, robot bags through the MPC.

``mpcteleop export RUN_DIR OUT [--format rosbag2-mcap|rosbag2-sqlite3|ros1]
[--stamp-origin epoch|zero] [--force]`` writes the run at RUN_DIR (a ``simulate --out``
folder) as a bag: OUT is the bag folder for rosbag2 and the file for ROS 1
(:mod:`mpcteleop.ros.trace_export` lists the topics). Stamps start at a fixed date of the
run's seed (``epoch``, the default: 2024-01-01T00:00:00Z + seed s) or at 0 (``zero``).

``mpcteleop replay BAG [--assist A] [--preset P] [--params F] [--sonar-topic T]
[--pose-topic T] [--force-topic T] [--cmd-topic T] [--clutch-topic T] [--out DIR] [--force]``
runs the mapper and the assistance open loop over a recorded bag
(:mod:`mpcteleop.ros.replay`). Without ``--force-topic`` the hand force is the recorded
``/haptic/operator_wrench`` when the bag has it, else the operator's intent is derived from
``/RosAria/cmd_vel``; the command and ``replay.json`` say which. Exit status 0, 2 for bad
input (a missing topic, a wrong type, stamps or bag times that go back, a truncated bag:
the message names the bag, the topic, the message index or the offset).

The ``ros`` extra (``pip install mpcteleop[ros]``) provides rosbags, mcap and foxglove-sdk.
"""

from __future__ import annotations

import argparse
import importlib
from typing import Any

from ..errors import ConfigError
from ..outputs import output_dir
from .args import add_force_option, add_params_options, params_from_args

__all__ = ["add_export_parser", "add_replay_parser", "add_ros_option", "ros_imports"]

_FORMATS = ("rosbag2-mcap", "rosbag2-sqlite3", "ros1")
_ORIGINS = ("epoch", "zero")  # ros.topics.STAMP_ORIGINS (not imported: rosbags may be absent)
_ORIGIN_HELP = (
    "stamps from a fixed date of the run's seed, 2024-01-01T00:00:00Z + seed s (epoch, the "
    "default; ROS reads a zero stamp as unset), or from 0 (zero)"
)


def ros_imports(*modules: str) -> None:
    """Fail with a message naming the extra when a ROS library is not installed."""
    for name in modules or ("rosbags",):
        try:
            importlib.import_module(name)
        except ImportError:
            raise ConfigError(
                f"this needs {name}, of the 'ros' extra: pip install 'mpcteleop[ros]'"
            ) from None


def _export(args: argparse.Namespace) -> int:
    ros_imports()
    from ..ros.trace_export import export_trace
    from ..sim.trace import Trace

    trace = Trace.load(args.run_dir)
    count = export_trace(
        trace, args.out, args.format, force=args.force, option="OUT",
        stamp_origin=args.stamp_origin,
    )  # fmt: skip
    print(f"wrote {args.out} ({args.format}, stamps from {args.stamp_origin}, {count} messages)")
    return 0


def _replay(args: argparse.Namespace) -> int:
    ros_imports()
    from ..avoidance.registry import make_assist
    from ..ros.replay import ReplayOptions, replay_bag

    params = params_from_args(args)
    assist = make_assist(args.assist, params)
    options = ReplayOptions(
        pose_topic=args.pose_topic,
        sonar_topic=args.sonar_topic,
        force_topic=args.force_topic,
        cmd_topic=args.cmd_topic,
        clutch_topic=args.clutch_topic,
    )
    with output_dir(args.out, option="--out", force=args.force, kind="replay") as tmp:
        summary: dict[str, Any] = replay_bag(
            args.bag, tmp, params, assist, options, preset=args.preset
        )
    print(f"operator force: {summary['force_source']}")
    for note in summary["notes"]:
        print(f"note: {note}")
    print(
        f"{summary['bag']}: assist={summary['assist']} {summary['duration_s']:.1f} s, "
        f"{summary['solves']} solves, realtime_factor={summary['realtime_factor']:.1f}"
    )
    print(f"wrote {args.out}/replay.json, felt.csv, segments.json, solves.json, replay.png, "
          f"{summary['output_bag']}")  # fmt: skip
    return 0


def add_export_parser(sub: Any) -> argparse.ArgumentParser:
    """The ``export`` command."""
    p: argparse.ArgumentParser = sub.add_parser(
        "export", help="write a run folder as a ROS bag (rosbag2 MCAP or sqlite3, ROS 1)"
    )
    p.add_argument("run_dir", metavar="RUN_DIR", help="a run folder written by simulate --out")
    p.add_argument("out", metavar="OUT", help="the bag: a folder (rosbag2) or a file (ros1)")
    p.add_argument(
        "--format",
        choices=_FORMATS,
        default="rosbag2-mcap",
        help="bag format (default rosbag2-mcap)",
    )
    p.add_argument("--stamp-origin", choices=_ORIGINS, default="epoch", help=_ORIGIN_HELP)
    add_force_option(p, "bag at OUT")
    p.set_defaults(func=_export)
    return p


def add_replay_parser(sub: Any) -> argparse.ArgumentParser:
    """The ``replay`` command."""
    from ..avoidance.registry import ASSISTS

    p: argparse.ArgumentParser = sub.add_parser(
        "replay", help="run the mapper and the assistance open loop over a recorded robot bag"
    )
    p.add_argument("bag", metavar="BAG", help="a ROS 1 .bag file or a rosbag2 folder")
    p.add_argument(
        "--assist",
        default="mpc-lines",
        choices=sorted(ASSISTS),
        help="assistance run over the bag (default mpc-lines)",
    )
    p.add_argument("--sonar-topic", default="/RosAria/sonar", help="PointCloud or PointCloud2")
    p.add_argument("--pose-topic", default="/RosAria/pose", help="nav_msgs/Odometry")
    p.add_argument(
        "--force-topic",
        help="WrenchStamped hand force (default: /haptic/operator_wrench if the bag has it, "
        "else derived from --cmd-topic)",
    )
    p.add_argument("--cmd-topic", default="/RosAria/cmd_vel", help="Twist, without a force topic")
    p.add_argument(
        "--clutch-topic",
        help="std_msgs/Bool clutch of the haptic device, nothing felt while held "
        "(default: /haptic/clutch if the bag has it, else never held)",
    )
    p.add_argument("--out", default="out/replay", help="output folder (default out/replay)")
    add_force_option(p, "replay folder at --out")
    add_params_options(p)
    p.set_defaults(func=_replay)
    return p


def add_ros_option(parser: argparse.ArgumentParser) -> None:
    """``simulate``'s ``--bag OUT [--stamp-origin epoch|zero]`` and ``--foxglove
    [HOST:PORT]``."""
    parser.add_argument("--bag", metavar="OUT", help="also write the run as a rosbag2 MCAP bag")
    parser.add_argument(
        "--stamp-origin", choices=_ORIGINS, default=None, help=f"with --bag: {_ORIGIN_HELP}"
    )
    parser.add_argument(
        "--foxglove",
        nargs="?",
        const="127.0.0.1:8765",
        metavar="HOST:PORT",
        help="serve the run live to Foxglove (default 127.0.0.1:8765)",
    )
