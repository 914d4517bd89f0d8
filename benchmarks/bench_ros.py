"""Speed of the ROS export and of the replay, against the simulated or recorded time.

Export: a simulated run (arena, mpc-lines, default preset) written as a bag in each format;
the ratio is simulated seconds per wall-clock second of the export (target >= 20).

Replay: a 10-minute robot bag, as a user would record it (RosAria names, PointCloud2 sonar
from the project's sonar model, cmd_vel and no force topic, written with rosbags' own
writer): a P3-DX patrolling a square corridor. ``mpcteleop replay --assist mpc-lines`` runs
over it in-process; the ratio is recorded seconds per wall-clock second of the whole replay
(reading, mapping, solving, writing the outputs and the bag; target >= 1).

    python benchmarks/bench_ros.py [--export-duration 60] [--replay-duration 600] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
import time
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from mpcteleop.avoidance.registry import make_assist
from mpcteleop.config import preset
from mpcteleop.ros.frames import to_base
from mpcteleop.ros.replay import ReplayOptions, replay_bag
from mpcteleop.ros.trace_export import export_trace
from mpcteleop.sim.session import RunSpec, simulate
from mpcteleop.sonar import SonarRing

# Square corridor: outer walls at +-3 m, inner block at +-2 m; the robot drives the square
# of half-side 2.5 m at 0.4 m/s, turning on the spot at the corners.
_OUTER, _INNER, _LANE, _SPEED, _TURN = 3.0, 2.0, 2.5, 0.4, 1.0


def _square(h: float) -> np.ndarray:
    c = [(-h, -h), (h, -h), (h, h), (-h, h)]
    return np.array([(*c[i], *c[(i + 1) % 4]) for i in range(4)], dtype=float)


def _patrol(t: np.ndarray) -> np.ndarray:
    """(N, 3) poses of the patrol at times t [s] (counter-clockwise from (-2.5, -2.5))."""
    side, turn = 2 * _LANE / _SPEED, (math.pi / 2) / _TURN
    leg = side + turn
    out = np.zeros((len(t), 3))
    corners = np.array([(-_LANE, -_LANE), (_LANE, -_LANE), (_LANE, _LANE), (-_LANE, _LANE)])
    for i, ti in enumerate(t):
        k, r = divmod(ti, leg)
        e = int(k) % 4
        heading = e * math.pi / 2
        start = corners[e]
        if r < side:
            out[i] = (
                *(start + _SPEED * r * np.array([math.cos(heading), math.sin(heading)])),
                heading,
            )
        else:
            out[i] = (*corners[(e + 1) % 4], heading + _TURN * (r - side))
    out[:, 2] = np.angle(np.exp(1j * out[:, 2]))
    return out


def write_patrol_bag(path: Path, duration_s: float) -> None:
    """The 10-minute robot bag of the replay benchmark."""
    params = preset("default")
    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    walls = np.vstack((_square(_OUTER), _square(_INNER)))
    ring, rng = SonarRing(params.sonar), np.random.default_rng(0)
    state = ring.initial_state()
    dt_pose, dt_sonar = 0.01, params.sim.sonar_period_ticks * params.sim.tick_s
    t_pose = np.arange(0.0, duration_s + 1e-9, dt_pose)
    poses = _patrol(t_pose)
    vel = np.gradient(poses[:, :2], dt_pose, axis=0)
    w = np.gradient(np.unwrap(poses[:, 2]), dt_pose)
    v = np.hypot(vel[:, 0], vel[:, 1])
    Vec, Time, Hdr = (
        T["geometry_msgs/msg/Vector3"],
        T["builtin_interfaces/msg/Time"],
        T["std_msgs/msg/Header"],
    )
    fields = [
        T["sensor_msgs/msg/PointField"](name=n, offset=4 * i, datatype=7, count=1)
        for i, n in enumerate("xyz")
    ]
    cov = np.zeros(36)

    def header(ns: int, frame: str) -> object:
        return Hdr(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id=frame)

    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as bag:
        c_pose = bag.add_connection("/RosAria/pose", "nav_msgs/msg/Odometry", typestore=ts)
        c_sonar = bag.add_connection("/RosAria/sonar", "sensor_msgs/msg/PointCloud2", typestore=ts)
        c_cmd = bag.add_connection("/RosAria/cmd_vel", "geometry_msgs/msg/Twist", typestore=ts)
        every = round(dt_sonar / dt_pose)
        for k, (t, p) in enumerate(zip(t_pose, poses, strict=True)):
            ns = round(t * 1e9)
            twist = T["geometry_msgs/msg/Twist"](
                linear=Vec(x=v[k], y=0.0, z=0.0), angular=Vec(x=0.0, y=0.0, z=w[k])
            )
            pose = T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=p[0], y=p[1], z=0.0),
                orientation=T["geometry_msgs/msg/Quaternion"](
                    x=0.0, y=0.0, z=math.sin(p[2] / 2), w=math.cos(p[2] / 2)
                ),
            )
            odo = T["nav_msgs/msg/Odometry"](
                header=header(ns, "odom"), child_frame_id="base_link",
                pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=cov),
                twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=cov),
            )  # fmt: skip
            bag.write(c_pose, ns, ts.serialize_cdr(odo, "nav_msgs/msg/Odometry"))
            bag.write(c_cmd, ns, ts.serialize_cdr(twist, "geometry_msgs/msg/Twist"))
            if k % every == 0:
                state, sweep = ring.sweep(state, p, walls, rng)
                base = to_base(p, sweep.points)
                base[~np.isfinite(base).all(axis=1)] = 5.0  # ARIA's maximum range: no echo
                xyz = np.zeros((len(base), 3), dtype="<f4")
                xyz[:, :2] = base
                cloud = T["sensor_msgs/msg/PointCloud2"](
                    header=header(ns, "base_link"), height=1, width=len(base), fields=fields,
                    is_bigendian=False, point_step=12, row_step=12 * len(base),
                    data=np.frombuffer(xyz.tobytes(), dtype=np.uint8), is_dense=True,
                )  # fmt: skip
                bag.write(c_sonar, ns, ts.serialize_cdr(cloud, "sensor_msgs/msg/PointCloud2"))


def bench_export(duration_s: float, tmp: Path) -> dict[str, float]:
    trace = simulate(
        RunSpec(scenario="arena", assist="mpc-lines", duration_s=duration_s), preset("default")
    )
    out: dict[str, float] = {}
    for fmt in ("rosbag2-mcap", "rosbag2-sqlite3", "ros1"):
        best = math.inf
        for k in range(2):
            t0 = time.perf_counter()
            export_trace(trace, tmp / f"{fmt}-{k}", fmt)  # type: ignore[arg-type]
            best = min(best, time.perf_counter() - t0)
        out[fmt] = duration_s / best
        print(
            f"export {fmt:16s} {duration_s:6.0f} s simulated in {best:6.2f} s: "
            f"{duration_s / best:6.1f}x (target >= 20x)"
        )
    return out


def bench_replay(duration_s: float, tmp: Path) -> dict[str, float]:
    bag = tmp / "patrol"
    t0 = time.perf_counter()
    write_patrol_bag(bag, duration_s)
    print(f"wrote the {duration_s:.0f} s patrol bag in {time.perf_counter() - t0:.1f} s")
    params = preset("default")
    assist = make_assist("mpc-lines", params)
    out = tmp / "replay"
    out.mkdir()
    t0 = time.perf_counter()
    summary = replay_bag(bag, out, params, assist, ReplayOptions(), preset="default")
    wall = time.perf_counter() - t0
    stats = json.loads((out / "solves.json").read_text())
    ratio = duration_s / wall
    print(
        f"replay mpc-lines    {duration_s:6.0f} s recorded in {wall:6.2f} s: "
        f"{ratio:6.1f}x real time (target >= 1x); open loop alone "
        f"{summary['realtime_factor']:.1f}x; {stats['solves']} solves, "
        f"{stats['status_counts']}, mean {stats['solve_ms']['mean']:.2f} ms"
    )
    return {"replay_x_realtime": ratio, "open_loop_x_realtime": float(summary["realtime_factor"])}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--export-duration", type=float, default=60.0)
    ap.add_argument("--replay-duration", type=float, default=600.0)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        results = {"export_x": bench_export(args.export_duration, Path(tmp))}
        results.update(bench_replay(args.replay_duration, Path(tmp)))
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
