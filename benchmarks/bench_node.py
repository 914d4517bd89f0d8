"""The live node over ROS 2 (Cyclone DDS, on loopback): latency, CPU share, closed loop.

1. Latency: ``mpcteleop robot-sim --transport ros2 --scenario wall`` in a subprocess, the
   node (mpc-lines, default preset) in this process behind the ROS 2 adapter, a joystick
   driving toward the wall and back (0.4 m/s, 5 s each way). For each sonar sweep the node
   takes, the time from the sweep's stamp (the simulator's wall clock just before it writes)
   to the node writing the ``cmd_vel`` of the first step that saw it (``NodeLoop``'s
   ``on_output`` hook finds the step; the write is timed at ``Ros2Outlet.command``):
   p50/p95/p99, split at the node's reader thread, beside the solve times of the same run.
   Target: p95 at most 5 ms beyond the solve time's p95.
2. CPU: this process's (the node, plus the benchmark's joystick and sonar reader) and the
   simulator's, as a share of one core over the same run (psutil).
3. Closed loop on generated cases (:func:`~mpcteleop.bench.cases.draw_case`): the robot
   simulator on the case's world and the node, over ROS 2 (both in subprocesses), beside
   the in-process loop (the same :class:`~mpcteleop.node.core.NodeCore` and
   :class:`~mpcteleop.node.robot_sim.RobotSim` stepped on a virtual clock, no transport).
   The operator of both is a joystick that pursues the case's intended path (0.4 m/s, a
   0.6 m look-ahead): the node has no simulated haptic handle, so the drawn hand-force
   operators of ``bench closed-loop`` do not apply. Collisions and goals reached; target:
   the same collisions, goals within 2.

    python benchmarks/bench_node.py [--duration 60] [--cases 20] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import psutil  # type: ignore[import-untyped]

from mpcteleop.avoidance.registry import make_assist
from mpcteleop.bench.cases import draw_case
from mpcteleop.bench.closed_loop import auto_duration_s
from mpcteleop.config import preset
from mpcteleop.node import ros2
from mpcteleop.node.core import NodeCore
from mpcteleop.node.inputs import CloudIn, NodeOutput, OdomIn, TransformIn, TwistIn
from mpcteleop.node.params import NodeParams
from mpcteleop.node.robot_sim import RobotSim
from mpcteleop.node.ros2 import run_node
from mpcteleop.node.ros2_bus import Bus, dds, loopback_config
from mpcteleop.node.topics import INPUTS
from mpcteleop.sim.generator import KINDS
from mpcteleop.sim.world import world_to_mapping
from mpcteleop.sonar import transducer_poses

SPEED_M_S, LOOKAHEAD_M, GOAL_TOL_M, OP_PERIOD_S = 0.4, 0.6, 0.3, 0.05
SRC = str(Path(__file__).resolve().parents[1] / "src")


def _env(tmp: Path) -> dict[str, str]:
    cfg = tmp / "cyclonedds.xml"
    cfg.write_text(loopback_config())
    return {"CYCLONEDDS_URI": f"file://{cfg}", "ROS_DOMAIN_ID": str(150 + os.getpid() % 80)}


def _spawn(args: list[str], log: Path) -> subprocess.Popen[bytes]:
    env = {**os.environ, "PYTHONPATH": SRC}
    return subprocess.Popen([sys.executable, "-m", "mpcteleop.cli", *args], env=env,
                            stdout=log.open("wb"), stderr=subprocess.STDOUT,
                            start_new_session=True)  # fmt: skip


def _end(p: subprocess.Popen[bytes]) -> None:
    if p.poll() is None:
        p.terminate()
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=10)


def _wait_for(log: Path, text: str, timeout_s: float) -> None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if log.exists() and text in log.read_text(errors="replace"):
            return
        time.sleep(0.2)
    raise RuntimeError(f"{log.name}: no {text!r} in {timeout_s} s")


def _pct(xs: list[float]) -> dict[str, float]:
    a = np.asarray(xs, dtype=float)
    if not a.size:
        return {"n": 0}
    p = np.percentile(a, [50, 95, 99])
    return {"n": int(a.size), "p50": float(p[0]), "p95": float(p[1]), "p99": float(p[2])}


def latency(duration_s: float, tmp: Path) -> dict[str, Any]:
    """Part 1 and 2 (module notes)."""
    sim = _spawn(["robot-sim", "--transport", "ros2", "--scenario", "wall"], tmp / "sim.log")
    d = dds()
    bus = Bus(d, [])
    stamps: list[int] = []  # sonar header stamps [ns], as they arrive here
    bus.reader("/RosAria/sonar", d.msg.PointCloud,
               lambda s: stamps.append(s.header.stamp.sec * 10**9 + s.header.stamp.nanosec),
               "sensor")  # fmt: skip
    joy = bus.writer("/cmd_vel_teleop", d.msg.Twist)
    params = preset("default")
    core = NodeCore(params, NodeParams(), make_assist("mpc-lines", params), lambda t: None)
    events: list[tuple[float, int]] = []  # (arrival at the node, cmd_vel written) [ns]
    solve_ms: list[float] = []
    offset_ns = time.time_ns() - time.monotonic_ns()
    seen = [-math.inf]

    written = [0]  # when the node last wrote cmd_vel [ns]
    command = ros2.Ros2Outlet.command

    def timed(outlet: ros2.Ros2Outlet, v_m_s: float, omega_rad_s: float) -> None:
        command(outlet, v_m_s, omega_rad_s)
        written[0] = time.time_ns()

    ros2.Ros2Outlet.command = timed  # type: ignore[method-assign,assignment]  # timed here

    def hook(out: NodeOutput, _t: float) -> None:
        wall = written[0]
        if out.solve is not None:
            solve_ms.append(out.solve.solve_ms)
        clock = core.sensing.streams.get(INPUTS["sonar"])
        if clock is None or clock.last_s == seen[0]:
            return
        seen[0] = clock.last_s
        events.append((clock.last_s * 1e9 + offset_ns, wall))  # matched after the run

    stop = threading.Event()
    node = threading.Thread(target=run_node, args=(core, [], stop, hook), daemon=True)
    try:
        _wait_for(tmp / "sim.log", "robot-sim:", 120)
        bus.start(stop, print)
        node.start()
        time.sleep(2.0)  # discovery
        me, child = psutil.Process(), psutil.Process(sim.pid)
        me.cpu_percent()  # the first call starts psutil's interval
        child.cpu_percent()
        events.clear()
        solve_ms.clear()
        t0 = time.monotonic()
        while (t := time.monotonic() - t0) < duration_s:
            v = SPEED_M_S if (t % 10.0) < 5.0 else -SPEED_M_S
            joy.write(d.msg.Twist(linear=d.msg.Vector3(x=v)))
            time.sleep(OP_PERIOD_S)
        cpu = {"node_process_pct": me.cpu_percent(), "robot_sim_pct": child.cpu_percent()}
    finally:
        stop.set()
        node.join(timeout=5)
        _end(sim)
    sent = np.asarray(stamps, dtype=float)
    lat_ms: list[float] = []
    split_ms: list[tuple[float, float]] = []  # (sweep written to the node's reader, to cmd_vel)
    for arrival, wall in events:  # the sweep the node took: the latest stamped before
        k = int(np.searchsorted(sent, arrival + 1e6, side="right")) - 1
        if k >= 0:
            lat_ms.append((wall - sent[k]) * 1e-6)
            split_ms.append(((arrival - sent[k]) * 1e-6, (wall - arrival) * 1e-6))
    lat, sol = _pct(lat_ms), _pct(solve_ms)
    dds_in, node_ms = ([r[i] for r in split_ms] for i in (0, 1))
    beyond = lat.get("p95", math.nan) - sol.get("p95", math.nan)
    ros2.Ros2Outlet.command = command  # type: ignore[method-assign]
    return {"latency_ms": lat, "solve_ms": sol, "p95_beyond_solve_ms": beyond,
            "dds_in_ms": _pct(dds_in), "reader_to_cmd_vel_ms": _pct(node_ms),
            "cpu_share_of_one_core": cpu, "steps_counted": core.counters()}  # fmt: skip


def _pursuit(pose: np.ndarray, path: np.ndarray, goal: np.ndarray) -> tuple[float, float]:
    """A joystick (v [m/s], omega [rad/s]) toward the look-ahead point of ``path``."""
    x, y, th = (float(c) for c in pose)
    if math.hypot(goal[0] - x, goal[1] - y) <= GOAL_TOL_M:
        return 0.0, 0.0
    d = np.hypot(path[:, 0] - x, path[:, 1] - y)
    i = int(np.argmin(d))
    ahead = [j for j in range(i, len(path)) if d[j] >= LOOKAHEAD_M]
    tx, ty = path[ahead[0]] if ahead else path[-1]
    a = math.remainder(math.atan2(ty - y, tx - x) - th, 2 * math.pi)
    v = SPEED_M_S * max(0.0, math.cos(a)) if abs(a) < 1.0 else 0.0
    return v, max(-0.8, min(0.8, 1.5 * a))


def _case_world(seed: int) -> Any:
    case = draw_case(seed, KINDS, (), preset("default").operator)
    return case.world()


def in_process(seed: int) -> dict[str, Any]:
    """One case with the node core and the simulator stepped on a virtual clock."""
    gw = _case_world(seed)
    w, params, node = gw.world, preset("default"), NodeParams()
    sim = RobotSim(w, params, seed=seed)
    core = NodeCore(params, node, make_assist("mpc-lines", params), lambda t: None)
    path, goal = np.asarray(w.path, dtype=float), np.asarray(w.goal, dtype=float)[:2]
    for i, u in enumerate(transducer_poses(params.sonar.units)):
        core.take(TransformIn(0.0, "base_link", f"sonar_{i}", (u[0], u[1], u[2])))
    dt, limit = node.control_period_s, auto_duration_s(gw.path_length_m)
    next_son = next_op = 0.0
    cmd = (0.0, 0.0)
    t = 0.0
    while t < limit and math.hypot(*(sim.pose[:2] - goal)) > GOAL_TOL_M:
        sim.advance(t)
        pose = sim.pose
        core.take(OdomIn(t, (pose[0], pose[1], pose[2]), sim.state.v, sim.state.omega))
        if t >= next_son:
            next_son += sim.sonar_period_s
            core.take(CloudIn(t, INPUTS["sonar"], "base_link", sim.sonar(), ring=True))
        if t >= next_op:
            next_op += OP_PERIOD_S
            core.take(TwistIn(t, *_pursuit(pose, path, goal)))
        cmd = core.step(t).cmd
        sim.command(t, *cmd)
        t += dt
    left = math.hypot(*(sim.pose[:2] - goal))
    return {"seed": seed, "kind": gw.kind, "contacts": sim.contacts,
            "goal": bool(left <= GOAL_TOL_M), "goal_distance_m": round(left, 3)}  # fmt: skip


def over_ros2(seed: int, tmp: Path, d: Any) -> dict[str, Any]:
    """One case with robot-sim and the node in subprocesses, the joystick here."""
    gw = _case_world(seed)
    w = gw.world
    wf = tmp / f"case{seed}.json"
    wf.write_text(json.dumps(world_to_mapping(w)))
    sim = _spawn(["robot-sim", "--transport", "ros2", "--world", str(wf), "--seed", str(seed)],
                 tmp / f"sim{seed}.log")  # fmt: skip
    node = _spawn(["node", "--transport", "ros2", "--assist", "mpc-lines"], tmp / f"node{seed}.log")
    bus = Bus(d, [])
    latest: list[Any] = [None]
    contacts: list[str] = []
    bus.reader("/RosAria/pose", d.msg.Odometry, lambda s: latest.__setitem__(0, s), "sensor")
    bus.reader("/robot_sim/contact", d.msg.String, lambda s: contacts.append(s.data),
               "static_reader")  # fmt: skip
    joy = bus.writer("/cmd_vel_teleop", d.msg.Twist)
    stop = threading.Event()
    path, goal = np.asarray(w.path, dtype=float), np.asarray(w.goal, dtype=float)[:2]
    pose = np.asarray(w.start, dtype=float)
    try:
        _wait_for(tmp / f"node{seed}.log", "ready after", 300)
        _wait_for(tmp / f"sim{seed}.log", "robot-sim:", 60)
        bus.start(stop, print)
        time.sleep(2.0)
        t0, limit = time.monotonic(), auto_duration_s(gw.path_length_m)
        while time.monotonic() - t0 < limit:
            s = latest[0]
            if s is not None:
                q = s.pose.pose.orientation
                pose = np.array([s.pose.pose.position.x, s.pose.pose.position.y,
                                 2.0 * math.atan2(q.z, q.w)])  # fmt: skip
            if math.hypot(*(pose[:2] - goal)) <= GOAL_TOL_M:
                break
            v, om = _pursuit(pose, path, goal)
            joy.write(d.msg.Twist(linear=d.msg.Vector3(x=v), angular=d.msg.Vector3(z=om)))
            time.sleep(OP_PERIOD_S)
    finally:
        stop.set()
        _end(node)
        _end(sim)
    n = max((json.loads(c)["contacts"] for c in contacts), default=0)
    left = math.hypot(*(pose[:2] - goal))
    return {"seed": seed, "kind": gw.kind, "contacts": int(n),
            "goal": bool(left <= GOAL_TOL_M), "goal_distance_m": round(left, 3)}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0, help="latency run [s]")
    ap.add_argument("--cases", type=int, default=20, help="closed-loop cases (seeds 0..N-1)")
    ap.add_argument("--json", help="write the figures here too")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        os.environ.update(_env(tmp))  # before any participant: this process and its children
        out: dict[str, Any] = {"uptime": os.getloadavg(), "latency": latency(args.duration, tmp)}
        print(json.dumps(out["latency"], indent=1), flush=True)
        d = dds()
        rows = []
        for seed in range(args.cases):
            a, b = in_process(seed), over_ros2(seed, tmp, d)
            rows.append({"in_process": a, "ros2": b})
            print(json.dumps(rows[-1]), flush=True)
        out["closed_loop"] = {
            "cases": args.cases,
            "in_process": {"collisions": sum(r["in_process"]["contacts"] > 0 for r in rows),
                           "goals": sum(r["in_process"]["goal"] for r in rows)},
            "ros2": {"collisions": sum(r["ros2"]["contacts"] > 0 for r in rows),
                     "goals": sum(r["ros2"]["goal"] for r in rows)},
            "rows": rows,
        }  # fmt: skip
    print(json.dumps({k: v for k, v in out["closed_loop"].items() if k != "rows"}), flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
