"""``mpcteleop drive``: the browser cockpit (see :mod:`mpcteleop.cockpit`)."""

from __future__ import annotations

import argparse
import socket
import sys
import threading
import webbrowser
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError
from .args import add_params_options, params_from_args, start_pose

__all__ = ["add_drive_parser", "run_drive"]

_LOCAL_HOSTS = ("127.0.0.1", "localhost", "::1")
FOXGLOVE_ADDRESS = "127.0.0.1:8766"  # beside the cockpit's own default port


def _start_deg(text: str) -> tuple[float, float, float]:
    """``X,Y,THETA_DEG`` checked as ``simulate`` checks it, kept in degrees (for replays)."""
    start_pose(text)
    x, y, th = (float(v) for v in text.split(","))
    return (x, y, th)


def _port(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"must be in [0, 65535] (0: any free port), got {text!r}")
    return value


def add_drive_parser(sub: Any) -> argparse.ArgumentParser:
    """Add the ``drive`` command to the subparsers ``sub``; returns its parser."""
    from ..avoidance.registry import ASSISTS

    p: argparse.ArgumentParser = sub.add_parser(
        "drive", help="drive the robot yourself in a browser cockpit (virtual haptic handle)"
    )
    where = p.add_mutually_exclusive_group()
    where.add_argument("--scenario", help="a built-in scenario (default corridor)")
    where.add_argument("--world", help="a world file: .yaml/.yml/.json or a MobileSim .map")
    p.add_argument("--start", type=_start_deg, help="start pose X,Y,THETA_DEG [m, m, deg]")
    p.add_argument(
        "--assist",
        default="mpc-lines",
        choices=sorted(ASSISTS),
        help="assistance at the start; the page can switch it (default mpc-lines)",
    )
    add_params_options(p)
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument("--port", type=_port, default=8765, help="port (default 8765; 0: any free)")
    p.add_argument("--out", default="out/drive", help="folder for recordings (default out/drive)")
    p.add_argument("--open", action="store_true", help="open the page in the default browser")
    p.add_argument(
        "--foxglove",
        nargs="?",
        const=FOXGLOVE_ADDRESS,
        metavar="HOST:PORT",
        help=f"also serve the drive live to Foxglove (default {FOXGLOVE_ADDRESS}: the cockpit "
        "holds 8765)",
    )
    p.set_defaults(func=run_drive)
    return p


def _bind(host: str, port: int) -> socket.socket:
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
    except OSError as exc:
        sock.close()
        raise ConfigError(
            f"--host {host} --port {port}: cannot listen there: {exc.strerror}"
        ) from None
    except socket.gaierror as exc:
        sock.close()
        raise ConfigError(f"--host {host}: not an address of this machine: {exc}") from None
    sock.listen(16)
    return sock


def run_drive(args: argparse.Namespace) -> int:
    """Run ``mpcteleop drive``: serve the cockpit until Ctrl-C, then stop the simulation.

    Returns 0. Bad input (a world file, a scenario, an address, a missing extra) raises a
    :class:`~mpcteleop.errors.MpcteleopError` (exit code 2) before anything is served.
    """
    try:
        import uvicorn

        from ..cockpit.hosts import WILDCARD_HOSTS, host_names
        from ..cockpit.server import Hub, build_app
        from ..cockpit.session import DriveSession, DriveSetup, WorldChoice
    except ImportError as exc:
        raise ConfigError(
            f"drive needs the cockpit extra (pip install 'mpcteleop[cockpit]'): {exc}"
        ) from None
    from ..sim.scenarios import SCENARIOS
    from ..sim.session import resolve_world

    params = params_from_args(args)
    worlds: dict[str, WorldChoice] = {name: WorldChoice(scenario=name) for name in SCENARIOS}
    if args.world is not None:
        first = WorldChoice(world_file=args.world, start_deg=args.start)
        # Errors name the file, or the start pose and the wall it overlaps, before serving.
        _, _, label = resolve_world(first.spec(), params)
        label = label if label not in worlds else f"{label} ({Path(args.world).name})"
        worlds = {label: first, **worlds}
    else:
        label = args.scenario or "corridor"
        if label not in SCENARIOS:
            raise ConfigError(f"--scenario {label!r}: unknown; known: {', '.join(SCENARIOS)}")
        worlds[label] = WorldChoice(scenario=label, start_deg=args.start)
        resolve_world(worlds[label].spec(), params)  # a --start inside a wall, before serving
    preset_args = ["--preset", args.preset] + (["--params", args.params] if args.params else [])
    live = _live_view(args, params)
    setup = DriveSetup(
        params=params,
        worlds=worlds,
        world=label,
        assist=args.assist,
        out_dir=Path(args.out),
        preset_args=preset_args,
        live=live,
    )
    if args.host not in _LOCAL_HOSTS:
        print(
            f"mpcteleop drive: warning: --host {args.host} makes the cockpit reachable from "
            "other machines; anyone who can reach it can drive",
            file=sys.stderr,
        )
    sock = _bind(args.host, args.port)
    port = sock.getsockname()[1]
    hub = Hub()
    session = DriveSession(setup, hub.broadcast_threadsafe)
    print("mpcteleop drive: preparing the simulation ...", file=sys.stderr, flush=True)
    session.start()
    app = build_app(session, hub, args.host, port)
    shown = f"[{args.host}]" if ":" in args.host else args.host
    url = f"http://{shown}:{port}/"
    config = uvicorn.Config(app, log_level="warning", ws_max_size=65536, lifespan="on")
    server = uvicorn.Server(config)
    print(f"mpcteleop drive: cockpit at {url} (Ctrl-C to stop)", flush=True)
    if args.host.strip("[]") in WILDCARD_HOSTS:  # the addresses another machine would use
        for name in sorted(n for n in host_names(args.host) if n not in _LOCAL_HOSTS):
            if name not in WILDCARD_HOSTS:
                print(f"  also at http://{f'[{name}]' if ':' in name else name}:{port}/")
    if args.open:
        threading.Timer(0.5, webbrowser.open, args=(url,)).start()
    try:
        server.run(sockets=[sock])
    finally:
        session.stop()
        if live is not None:
            live.close()
    return 0


def _live_view(args: argparse.Namespace, params: Any) -> Any:
    """The Foxglove server ``--foxglove`` asks for (walls come with each world), or None."""
    if args.foxglove is None:
        return None
    from .bags import ros_imports

    ros_imports("foxglove")
    from ..ros.live import LiveView, parse_address

    host, port = parse_address(args.foxglove)
    live = LiveView(params, np.zeros((0, 4)), host=host, port=port, pace=False)
    print(f"mpcteleop drive: serving the drive to Foxglove at ws://{live.address}", flush=True)
    return live
