"""The ROS 2 adapters over Cyclone DDS (no rclpy): the node and the robot simulator.

They speak DDS as ``rmw_cyclonedds_cpp`` does (:mod:`.ros2_bus`: ``rt/`` topics, ROS 2's
QoS profiles, ``ROS_DOMAIN_ID``, ``CYCLONEDDS_URI``, remapping), so ROS 2 nodes on the same
domain see them, with the IDL structs of :mod:`.ros2_msgs` (``geometry_msgs::msg::dds_::
Twist_``...). Commands and outputs go with the default profile; odometry, sonar, scans,
clouds and ranges with sensor data's (best effort), ``/tf_static`` transient local, as
ROS 2's drivers and tf2 do. The same glue as :mod:`.ros1`: one reader thread converts each
message to an input of the node's loop, the loop's outlet writes the outputs.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable
from types import SimpleNamespace
from typing import Any

import numpy as np

from ..avoidance.base import STATUS_NAMES
from ..geometry import split_point_rows
from ..params import SystemParams
from ..sonar import transducer_poses
from .convert import cloud2_xy, yaw_of, yaw_quaternion
from .core import NodeCore
from .inputs import (
    CloudIn,
    NodeOutput,
    OdomIn,
    RangeIn,
    ScanIn,
    SolveReport,
    TransformIn,
    TwistIn,
    WrenchIn,
)
from .loop import NodeLoop
from .robot_sim import LASER_PERIOD_S, LASER_POSE, LASER_RANGE_M, RobotSim
from .ros2_bus import WAIT_S, Bus, dds, domain_id
from .topics import INPUTS, OUTPUTS, SIM_TOPICS, STATUS_LEVEL

__all__ = ["Ros2Outlet", "dds", "domain_id", "run_node", "run_robot_sim"]

POSE_PERIOD_S = 0.02  # the simulator's odometry and /tf at 50 Hz, as over ROS 1


def _stamp(m: SimpleNamespace, ns: int) -> Any:
    return m.Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _header(m: SimpleNamespace, ns: int, frame: str) -> Any:
    return m.Header(stamp=_stamp(m, ns), frame_id=frame)


def _pose(m: SimpleNamespace, x: float, y: float, th: float) -> Any:
    qx, qy, qz, qw = yaw_quaternion(th)
    return m.Pose(position=m.Point(x=x, y=y), orientation=m.Quaternion(x=qx, y=qy, z=qz, w=qw))


class Ros2Outlet:
    """The node's writers (``loop.Outlet``), as :class:`~.ros1.Ros1Outlet`'s."""

    def __init__(self, bus: Bus, odom_frame: str) -> None:
        self.m, self.frame = bus.d.msg, odom_frame
        m = self.m
        self.cmd = bus.writer(OUTPUTS["cmd_vel"], m.Twist)
        self.wrench = bus.writer(OUTPUTS["felt"], m.WrenchStamped)
        self.path = bus.writer(OUTPUTS["path"], m.Path)
        self.obstacles = bus.writer(OUTPUTS["obstacles"], m.MarkerArray)
        self.status = bus.writer(OUTPUTS["status"], m.DiagnosticArray)
        self.diag = bus.writer(OUTPUTS["diagnostics"], m.DiagnosticArray)

    def command(self, v_m_s: float, omega_rad_s: float) -> None:
        """``cmd_vel``: (v [m/s], omega [rad/s])."""
        m = self.m
        self.cmd.write(m.Twist(linear=m.Vector3(x=v_m_s), angular=m.Vector3(z=omega_rad_s)))

    def felt(self, stamp_ns: int, out: NodeOutput) -> None:
        """``/haptic/felt_wrench``: f_c (3.24) [N, N, N m] in the odometry frame."""
        m, f = self.m, out.felt
        w = m.Wrench(force=m.Vector3(x=float(f[0]), y=float(f[1])),
                     torque=m.Vector3(z=float(f[2])))  # fmt: skip
        self.wrench.write(m.WrenchStamped(header=_header(m, stamp_ns, self.frame), wrench=w))

    def solve(self, stamp_ns: int, report: SolveReport) -> None:
        """The plan, the obstacle model and the status of one assistance step."""
        m = self.m
        head = _header(m, stamp_ns, self.frame)
        rows = report.predicted[np.all(np.isfinite(report.predicted), axis=1)].tolist()
        poses = [m.PoseStamped(header=head, pose=_pose(m, x, y, th)) for x, y, th in rows]
        self.path.write(m.Path(header=head, poses=poses))
        self.obstacles.write(self._markers(stamp_ns, report))
        values = {
            "status": str(report.status),
            "solve_ms": f"{report.solve_ms:.6g}",
            "active_constraints": str(report.active_constraints),
        }
        name = STATUS_NAMES.get(report.status, str(report.status))
        level = STATUS_LEVEL.get(report.status, 2)
        self.status.write(self._diag(stamp_ns, "mpc", level, name, values))

    def _markers(self, stamp_ns: int, report: SolveReport) -> Any:
        m, M = self.m, self.m.Marker
        echoes, segments = split_point_rows(report.segments)
        points = np.vstack([report.points, echoes])
        head = _header(m, stamp_ns, self.frame)
        markers = [M(header=head, action=M.DELETEALL)]
        for ns, kind, xy, rgba in (
            ("points", M.SPHERE_LIST, points, (1.0, 0.5, 0.0, 1.0)),
            ("segments", M.LINE_LIST, np.reshape(segments, (-1, 2)), (0.0, 0.8, 0.2, 1.0)),
        ):
            if len(xy):
                markers.append(M(
                    header=head, ns=ns, type=kind, action=M.ADD, pose=m.Pose(),
                    scale=m.Vector3(x=0.05, y=0.05, z=0.05), color=m.ColorRGBA(*rgba),
                    points=[m.Point(x=float(x), y=float(y)) for x, y in xy.tolist()],
                ))  # fmt: skip
        return m.MarkerArray(markers=markers)

    def _diag(self, ns: int, name: str, level: int, message: str, values: dict[str, str]) -> Any:
        m = self.m
        kv = [m.KeyValue(key=k, value=v) for k, v in values.items()]
        st = m.DiagnosticStatus(
            level=level, name=name, message=message, hardware_id="mpcteleop", values=kv
        )
        return m.DiagnosticArray(header=_header(m, ns, ""), status=[st])

    def diagnostics(self, stamp_ns: int, out: NodeOutput, counters: dict[str, Any]) -> None:
        """``/diagnostics``: the counters as JSON values; WARN while a guard holds."""
        level = 0 if out.hold == "none" else 1
        values = {k: json.dumps(v, sort_keys=True) for k, v in counters.items()}
        values["hold"] = out.hold
        values["stale_streams"] = ",".join(out.stale_streams)
        self.diag.write(self._diag(stamp_ns, "mpcteleop node", level, out.hold, values))


def _subscribe(bus: Bus, loop: NodeLoop) -> None:
    """The node's readers; each converts its message to an input of the core."""
    clock, put, m = loop.clock, loop.put, bus.d.msg

    def twist(s: Any) -> None:
        put(TwistIn(clock(), s.linear.x, s.angular.z))

    def wrench(s: Any) -> None:
        f, tq = s.wrench.force, s.wrench.torque
        put(WrenchIn(clock(), (f.x, f.y, tq.z)))

    def odom(s: Any) -> None:
        p, q = s.pose.pose.position, s.pose.pose.orientation
        th = yaw_of(q.z, q.w, q.x, q.y)
        put(OdomIn(clock(), (p.x, p.y, th), s.twist.twist.linear.x, s.twist.twist.angular.z))

    def scan(s: Any) -> None:
        put(ScanIn(clock(), INPUTS["scan"], s.header.frame_id.lstrip("/"), s.angle_min,
                   s.angle_increment, s.range_min, s.range_max,
                   np.asarray(s.ranges, dtype=float)))  # fmt: skip

    def sonar(s: Any) -> None:
        xy = np.array([(p.x, p.y) for p in s.points], dtype=float).reshape(-1, 2)
        put(CloudIn(clock(), INPUTS["sonar"], s.header.frame_id.lstrip("/"), xy, ring=True))

    def cloud(s: Any) -> None:
        fields = {f.name: (f.offset, f.datatype) for f in s.fields}
        xy = cloud2_xy(bytes(s.data), s.width * s.height, s.point_step, fields, s.is_bigendian)
        rows = xy if not isinstance(xy, str) else np.full((1, 3), np.inf)  # rejected, counted
        put(CloudIn(clock(), INPUTS["cloud"], s.header.frame_id.lstrip("/"), rows))

    def rng(s: Any) -> None:
        put(RangeIn(clock(), INPUTS["range"], s.header.frame_id.lstrip("/"), s.range,
                    s.min_range, s.max_range))  # fmt: skip

    def tf(s: Any) -> None:
        for tr in s.transforms:
            a, q = tr.transform.translation, tr.transform.rotation
            put(TransformIn(clock(), tr.header.frame_id.lstrip("/"), tr.child_frame_id.lstrip("/"),
                            (a.x, a.y, yaw_of(q.z, q.w, q.x, q.y))))  # fmt: skip

    bus.reader(INPUTS["teleop"], m.Twist, twist)
    bus.reader(INPUTS["wrench"], m.WrenchStamped, wrench)
    bus.reader(INPUTS["odom"], m.Odometry, odom, "sensor")
    bus.reader(INPUTS["scan"], m.LaserScan, scan, "sensor")
    bus.reader(INPUTS["sonar"], m.PointCloud, sonar, "sensor")
    bus.reader(INPUTS["cloud"], m.PointCloud2, cloud, "sensor")
    bus.reader(INPUTS["range"], m.Range, rng, "sensor")
    bus.reader(INPUTS["tf"], m.TFMessage, tf, "tf")
    bus.reader(INPUTS["tf_static"], m.TFMessage, tf, "static_reader")


def run_node(
    core: NodeCore,
    remaps: list[str],
    stop: threading.Event,
    on_output: Callable[[NodeOutput, float], None] | None = None,
) -> NodeLoop:
    """Run ``core`` as a ROS 2 node on ``ROS_DOMAIN_ID`` until ``stop`` is set.

    ``on_output`` is :class:`~.loop.NodeLoop`'s hook (the latency benchmark's).
    """
    bus = Bus(dds(), remaps)
    outlet = Ros2Outlet(bus, core.node.odom_frame)
    loop = NodeLoop(core, outlet, on_output=on_output)
    _subscribe(bus, loop)
    bus.start(stop, core.rejections._warn or (lambda text: None))
    try:
        loop.run(stop)
    finally:
        outlet.command(0.0, 0.0)  # a node that goes away leaves the robot still
        stop.set()
        if bus.thread is not None:
            bus.thread.join(timeout=2.0 * WAIT_S + 1.0)
    return loop


def _transform(
    m: SimpleNamespace, ns: int, parent: str, child: str, pose: tuple[float, ...]
) -> Any:
    qx, qy, qz, qw = yaw_quaternion(pose[2])
    return m.TransformStamped(
        header=_header(m, ns, parent), child_frame_id=child,
        transform=m.Transform(translation=m.Vector3(x=pose[0], y=pose[1]),
                              rotation=m.Quaternion(x=qx, y=qy, z=qz, w=qw)),
    )  # fmt: skip


def run_robot_sim(
    sim: RobotSim, params: SystemParams, laser: bool, remaps: list[str], stop: threading.Event
) -> None:
    """Run ``sim`` on RosAria's topics over ROS 2 until ``stop`` (as :mod:`.ros1` does)."""
    bus = Bus(dds(), remaps)
    m = bus.d.msg
    pose_pub = bus.writer(SIM_TOPICS["pose"], m.Odometry, "sensor")
    sonar_pub = bus.writer(SIM_TOPICS["sonar"], m.PointCloud, "sensor")
    tf_pub = bus.writer(SIM_TOPICS["tf"], m.TFMessage, "tf")
    static_pub = bus.writer(SIM_TOPICS["tf_static"], m.TFMessage, "static_writer")
    scan_pub = bus.writer(SIM_TOPICS["scan"], m.LaserScan, "sensor") if laser else None
    contact_pub = bus.writer(SIM_TOPICS["contact"], m.String, "static_writer")  # latched
    t0 = time.monotonic()
    lock = threading.Lock()  # the reader thread commands, this one integrates

    def cmd(s: Any) -> None:
        with lock:
            sim.command(time.monotonic() - t0, s.linear.x, s.angular.z)

    sonar_on = threading.Event()
    sonar_on.set()

    def switch(s: Any) -> None:  # a fault at run time: the ring falls silent, or comes back
        (sonar_on.set if s.data else sonar_on.clear)()

    bus.reader(SIM_TOPICS["cmd_vel"], m.Twist, cmd)
    bus.reader(SIM_TOPICS["sonar_enabled"], m.Bool, switch)
    bus.start(stop, lambda text: print(f"robot-sim: warning: {text}", flush=True))
    ns0 = time.time_ns()
    statics = [_transform(m, ns0, "base_link", f"sonar_{i}", tuple(u))
               for i, u in enumerate(transducer_poses(params.sonar.units))]  # fmt: skip
    if laser:
        statics.append(_transform(m, ns0, "base_link", "laser", LASER_POSE))
    static_pub.write(m.TFMessage(transforms=statics))
    next_pose = next_sonar = next_scan = 0.0
    while not stop.is_set():
        now = time.monotonic() - t0
        with lock:
            events = sim.advance(now)
        for ev in events:
            contact_pub.write(m.String(data=json.dumps(
                {"t_s": ev.t_s, "pose": list(ev.pose), "contacts": ev.contacts})))  # fmt: skip
        ns = time.time_ns()
        x, y, th = (float(c) for c in sim.pose)
        if now >= next_pose:
            next_pose += POSE_PERIOD_S
            twist = m.Twist(linear=m.Vector3(x=sim.state.v), angular=m.Vector3(z=sim.state.omega))
            pose_pub.write(m.Odometry(
                header=_header(m, ns, "odom"), child_frame_id="base_link",
                pose=m.PoseWithCovariance(pose=_pose(m, x, y, th)),
                twist=m.TwistWithCovariance(twist=twist),
            ))  # fmt: skip
            tf_pub.write(
                m.TFMessage(transforms=[_transform(m, ns, "odom", "base_link", (x, y, th))])
            )
        if now >= next_sonar:
            next_sonar += sim.sonar_period_s
            echoes = sim.sonar()  # the ring fires (its noise and state move on) ...
            if sonar_on.is_set():  # ... and reports, unless silenced
                pts = [m.Point32(x=float(px), y=float(py)) for px, py in echoes.tolist()]
                sonar_pub.write(m.PointCloud(header=_header(m, time.time_ns(), "base_link"),
                                             points=pts))  # fmt: skip
        if scan_pub is not None and now >= next_scan:
            next_scan += LASER_PERIOD_S
            a0, inc, ranges = sim.laser()
            scan_pub.write(m.LaserScan(
                header=_header(m, ns, "laser"), angle_min=a0, angle_increment=inc,
                angle_max=a0 + inc * (len(ranges) - 1), scan_time=LASER_PERIOD_S,
                range_min=0.05, range_max=LASER_RANGE_M, ranges=[float(v) for v in ranges],
            ))  # fmt: skip
        time.sleep(max(0.0, min(next_pose, next_sonar) - (time.monotonic() - t0)))
    stop.set()
    if bus.thread is not None:
        bus.thread.join(timeout=2.0 * WAIT_S + 1.0)
