"""The ROS 1 adapters over Debian's rospy: the node and the robot simulator.

rospy lives in Debian's ``/usr/lib/python3/dist-packages`` (``apt-get install
python3-rospy ...``), built for Debian's Python 3.11, the venv's too. :func:`ros1` puts that
folder at the *end* of ``sys.path``, only when a ROS 1 command runs, so every package of the
venv (numpy, scipy...) is still the venv's and only what the venv lacks (rospy, genpy, the
message packages) comes from Debian. Remapping is rospy's own: ``FROM:=TO`` arguments.
"""

from __future__ import annotations

import importlib
import json
import sys
import threading
import time
from types import SimpleNamespace
from typing import Any

import numpy as np

from ..avoidance.base import STATUS_NAMES
from ..errors import ConfigError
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
from .topics import INPUTS, OUTPUTS, SIM_TOPICS, STATUS_LEVEL

__all__ = ["ros1", "run_node", "run_robot_sim"]

DEBIAN_DIST = "/usr/lib/python3/dist-packages"
POSE_PERIOD_S = 0.02  # the simulator's odometry and /tf at 50 Hz


def ros1() -> SimpleNamespace:
    """rospy and the message modules, imported from Debian's packages (module notes).

    Raises
    ------
    ConfigError
        Naming the packages to install when rospy cannot be imported.
    """
    if DEBIAN_DIST not in sys.path:
        sys.path.append(DEBIAN_DIST)  # last: the venv's packages win
    names = {
        "rospy": "rospy", "genpy": "genpy", "geometry": "geometry_msgs.msg",
        "sensor": "sensor_msgs.msg", "nav": "nav_msgs.msg", "std": "std_msgs.msg",
        "tf2": "tf2_msgs.msg", "diagnostic": "diagnostic_msgs.msg", "vis": "visualization_msgs.msg",
    }  # fmt: skip
    try:  # by name: Debian's modules have no stubs, and load only when ROS 1 is asked for
        modules = {key: importlib.import_module(name) for key, name in names.items()}
    except ImportError as exc:
        raise ConfigError(
            f"--transport ros1: cannot import rospy ({exc}); install python3-rospy "
            "python3-rosmaster python3-geometry-msgs python3-sensor-msgs python3-nav-msgs "
            "python3-std-msgs python3-tf2-msgs python3-diagnostic-msgs "
            "python3-visualization-msgs (Debian)"
        ) from None
    return SimpleNamespace(**modules)


def _stamp(r: SimpleNamespace, ns: int) -> Any:
    return r.genpy.Time(ns // 1_000_000_000, ns % 1_000_000_000)


def _header(r: SimpleNamespace, ns: int, frame: str) -> Any:
    h = r.std.Header()
    h.stamp, h.frame_id = _stamp(r, ns), frame
    return h


def _pose(r: SimpleNamespace, x: float, y: float, th: float) -> Any:
    p = r.geometry.Pose()
    p.position.x, p.position.y = x, y
    q = yaw_quaternion(th)
    p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = q
    return p


class Ros1Outlet:
    """The node's publishers (``loop.Outlet``)."""

    def __init__(self, r: SimpleNamespace, odom_frame: str) -> None:
        self.r, self.frame = r, odom_frame
        pub = r.rospy.Publisher
        g, n, d, v = r.geometry, r.nav, r.diagnostic, r.vis
        self.cmd = pub(OUTPUTS["cmd_vel"], g.Twist, queue_size=10)
        self.wrench = pub(OUTPUTS["felt"], g.WrenchStamped, queue_size=10)
        self.path = pub(OUTPUTS["path"], n.Path, queue_size=2)
        self.obstacles = pub(OUTPUTS["obstacles"], v.MarkerArray, queue_size=2)
        self.status = pub(OUTPUTS["status"], d.DiagnosticArray, queue_size=10)
        self.diag = pub(OUTPUTS["diagnostics"], d.DiagnosticArray, queue_size=2)

    def command(self, v_m_s: float, omega_rad_s: float) -> None:
        """``cmd_vel``: (v [m/s], omega [rad/s])."""
        t = self.r.geometry.Twist()
        t.linear.x, t.angular.z = v_m_s, omega_rad_s
        self.cmd.publish(t)

    def felt(self, stamp_ns: int, out: NodeOutput) -> None:
        """``/haptic/felt_wrench``: f_c (3.24) [N, N, N m] in the odometry frame."""
        w = self.r.geometry.WrenchStamped()
        w.header = _header(self.r, stamp_ns, self.frame)
        w.wrench.force.x, w.wrench.force.y = float(out.felt[0]), float(out.felt[1])
        w.wrench.torque.z = float(out.felt[2])
        self.wrench.publish(w)

    def solve(self, stamp_ns: int, report: SolveReport) -> None:
        """The plan, the obstacle model and the status of one assistance step."""
        r = self.r
        path = r.nav.Path()
        path.header = _header(r, stamp_ns, self.frame)
        for x, y, th in report.predicted[np.all(np.isfinite(report.predicted), axis=1)].tolist():
            ps = r.geometry.PoseStamped()
            ps.header, ps.pose = path.header, _pose(r, x, y, th)
            path.poses.append(ps)
        self.path.publish(path)
        self.obstacles.publish(self._markers(stamp_ns, report))
        values = {
            "status": str(report.status),
            "solve_ms": f"{report.solve_ms:.6g}",
            "active_constraints": str(report.active_constraints),
        }
        name = STATUS_NAMES.get(report.status, str(report.status))
        self.status.publish(
            self._diag(stamp_ns, "mpc", STATUS_LEVEL.get(report.status, 2), name, values)
        )

    def _markers(self, stamp_ns: int, report: SolveReport) -> Any:
        r, M = self.r, self.r.vis.Marker
        echoes, segments = split_point_rows(report.segments)
        points = np.vstack([report.points, echoes])
        out = r.vis.MarkerArray()
        clear = M()
        clear.header, clear.action = _header(r, stamp_ns, self.frame), M.DELETEALL
        out.markers.append(clear)
        for ns, kind, xy, rgba in (
            ("points", M.SPHERE_LIST, points, (1.0, 0.5, 0.0, 1.0)),
            ("segments", M.LINE_LIST, np.reshape(segments, (-1, 2)), (0.0, 0.8, 0.2, 1.0)),
        ):
            if not len(xy):
                continue
            m = M()
            m.header, m.ns, m.type, m.action = _header(r, stamp_ns, self.frame), ns, kind, M.ADD
            m.pose.orientation.w = 1.0
            m.scale.x = m.scale.y = m.scale.z = 0.05
            m.color.r, m.color.g, m.color.b, m.color.a = rgba
            m.points = [r.geometry.Point(float(x), float(y), 0.0) for x, y in xy.tolist()]
            out.markers.append(m)
        return out

    def _diag(self, ns: int, name: str, level: int, message: str, values: dict[str, str]) -> Any:
        d = self.r.diagnostic
        st = d.DiagnosticStatus(level=level, name=name, message=message, hardware_id="mpcteleop")
        st.values = [d.KeyValue(key=k, value=v) for k, v in values.items()]
        arr = d.DiagnosticArray()
        arr.header, arr.status = _header(self.r, ns, ""), [st]
        return arr

    def diagnostics(self, stamp_ns: int, out: NodeOutput, counters: dict[str, Any]) -> None:
        """``/diagnostics``: the counters as JSON values; WARN while a guard holds."""
        level = 0 if out.hold == "none" else 1
        values = {k: json.dumps(v, sort_keys=True) for k, v in counters.items()}
        values["hold"] = out.hold
        values["stale_streams"] = ",".join(out.stale_streams)
        self.diag.publish(self._diag(stamp_ns, "mpcteleop node", level, out.hold, values))


def _subscribe(r: SimpleNamespace, loop: NodeLoop) -> list[Any]:
    """The node's subscribers; each converts its message to an input of the core."""
    clock, put, sub = loop.clock, loop.put, r.rospy.Subscriber
    g, s, n, t = r.geometry, r.sensor, r.nav, r.tf2

    def twist(m: Any) -> None:
        put(TwistIn(clock(), m.linear.x, m.angular.z))

    def wrench(m: Any) -> None:
        put(WrenchIn(clock(), (m.wrench.force.x, m.wrench.force.y, m.wrench.torque.z)))

    def odom(m: Any) -> None:
        p, q = m.pose.pose.position, m.pose.pose.orientation
        th = yaw_of(q.z, q.w, q.x, q.y)
        put(OdomIn(clock(), (p.x, p.y, th), m.twist.twist.linear.x, m.twist.twist.angular.z))

    def scan(m: Any) -> None:
        frame, ranges = m.header.frame_id.lstrip("/"), np.asarray(m.ranges, dtype=float)
        put(ScanIn(clock(), INPUTS["scan"], frame, m.angle_min, m.angle_increment,
                   m.range_min, m.range_max, ranges))  # fmt: skip

    def sonar(m: Any) -> None:
        xy = np.array([(p.x, p.y) for p in m.points], dtype=float).reshape(-1, 2)
        put(CloudIn(clock(), INPUTS["sonar"], m.header.frame_id.lstrip("/"), xy, ring=True))

    def cloud(m: Any) -> None:
        fields = {f.name: (f.offset, f.datatype) for f in m.fields}
        xy = cloud2_xy(bytes(m.data), m.width * m.height, m.point_step, fields, m.is_bigendian)
        frame = m.header.frame_id.lstrip("/")
        put(
            CloudIn(
                clock(),
                INPUTS["cloud"],
                frame,
                xy if not isinstance(xy, str) else np.full((1, 3), np.inf),
            )
        )

    def rng(m: Any) -> None:
        put(
            RangeIn(
                clock(),
                INPUTS["range"],
                m.header.frame_id.lstrip("/"),
                m.range,
                m.min_range,
                m.max_range,
            )
        )

    def tf(m: Any) -> None:
        for tr in m.transforms:
            a, q = tr.transform.translation, tr.transform.rotation
            put(TransformIn(clock(), tr.header.frame_id.lstrip("/"), tr.child_frame_id.lstrip("/"),
                            (a.x, a.y, yaw_of(q.z, q.w, q.x, q.y))))  # fmt: skip

    return [
        sub(INPUTS["teleop"], g.Twist, twist, queue_size=20),
        sub(INPUTS["wrench"], g.WrenchStamped, wrench, queue_size=20),
        sub(INPUTS["odom"], n.Odometry, odom, queue_size=20),
        sub(INPUTS["scan"], s.LaserScan, scan, queue_size=5),
        sub(INPUTS["sonar"], s.PointCloud, sonar, queue_size=5),
        sub(INPUTS["cloud"], s.PointCloud2, cloud, queue_size=5),
        sub(INPUTS["range"], s.Range, rng, queue_size=20),
        sub(INPUTS["tf"], t.TFMessage, tf, queue_size=20),
        sub(INPUTS["tf_static"], t.TFMessage, tf, queue_size=20),
    ]


def run_node(core: NodeCore, remaps: list[str], stop: threading.Event) -> NodeLoop:
    """Run ``core`` as the ROS 1 node ``mpcteleop_node`` until ``stop`` is set."""
    r = ros1()
    r.rospy.init_node("mpcteleop_node", argv=["mpcteleop", *remaps], disable_signals=True)
    outlet = Ros1Outlet(r, core.node.odom_frame)
    loop = NodeLoop(core, outlet)
    core.rejections._warn = r.rospy.logwarn
    _subscribe(r, loop)
    try:
        loop.run(stop)
    finally:
        outlet.command(0.0, 0.0)  # a node that goes away leaves the robot still
        r.rospy.signal_shutdown("mpcteleop node stopped")
    return loop


def _transform(
    r: SimpleNamespace, ns: int, parent: str, child: str, pose: tuple[float, ...]
) -> Any:
    t = r.geometry.TransformStamped()
    t.header, t.child_frame_id = _header(r, ns, parent), child
    t.transform.translation.x, t.transform.translation.y = pose[0], pose[1]
    q = yaw_quaternion(pose[2])
    rot = t.transform.rotation
    rot.x, rot.y, rot.z, rot.w = q
    return t


def run_robot_sim(
    sim: RobotSim, params: SystemParams, laser: bool, remaps: list[str], stop: threading.Event
) -> None:
    """Run ``sim`` as the ROS 1 node ``robot_sim``, speaking RosAria's topics, until ``stop``."""
    r = ros1()
    rospy = r.rospy
    rospy.init_node("robot_sim", argv=["robot_sim", *remaps], disable_signals=True)
    g, s, n = r.geometry, r.sensor, r.nav
    pose_pub = rospy.Publisher(SIM_TOPICS["pose"], n.Odometry, queue_size=10)
    sonar_pub = rospy.Publisher(SIM_TOPICS["sonar"], s.PointCloud, queue_size=5)
    tf_pub = rospy.Publisher(SIM_TOPICS["tf"], r.tf2.TFMessage, queue_size=10)
    static_pub = rospy.Publisher(SIM_TOPICS["tf_static"], r.tf2.TFMessage, queue_size=1, latch=True)
    scan_pub = rospy.Publisher(SIM_TOPICS["scan"], s.LaserScan, queue_size=5) if laser else None
    contact_pub = rospy.Publisher(SIM_TOPICS["contact"], r.std.String, queue_size=10, latch=True)
    t0 = time.monotonic()

    def cmd(m: Any) -> None:
        sim.command(time.monotonic() - t0, m.linear.x, m.angular.z)

    rospy.Subscriber(SIM_TOPICS["cmd_vel"], g.Twist, cmd, queue_size=10)
    sonar_on = threading.Event()
    sonar_on.set()

    def switch(m: Any) -> None:  # a fault at run time: the ring falls silent, or comes back
        (sonar_on.set if m.data else sonar_on.clear)()

    rospy.Subscriber(SIM_TOPICS["sonar_enabled"], r.std.Bool, switch, queue_size=1)
    units = transducer_poses(params.sonar.units)
    statics = [
        _transform(r, time.time_ns(), "base_link", f"sonar_{i}", tuple(u))
        for i, u in enumerate(units)
    ]
    if laser:
        statics.append(_transform(r, time.time_ns(), "base_link", "laser", LASER_POSE))
    static_pub.publish(r.tf2.TFMessage(transforms=statics))
    next_pose = next_sonar = next_scan = 0.0
    while not stop.is_set() and not rospy.is_shutdown():
        now = time.monotonic() - t0
        for ev in sim.advance(now):
            contact_pub.publish(r.std.String(data=json.dumps(
                {"t_s": ev.t_s, "pose": list(ev.pose), "contacts": ev.contacts})))  # fmt: skip
        ns = time.time_ns()
        x, y, th = (float(c) for c in sim.pose)
        if now >= next_pose:
            next_pose += POSE_PERIOD_S
            o = n.Odometry()
            o.header, o.child_frame_id = _header(r, ns, "odom"), "base_link"
            o.pose.pose = _pose(r, x, y, th)
            o.twist.twist.linear.x, o.twist.twist.angular.z = sim.state.v, sim.state.omega
            pose_pub.publish(o)
            tf_pub.publish(
                r.tf2.TFMessage(transforms=[_transform(r, ns, "odom", "base_link", (x, y, th))])
            )
        if now >= next_sonar:
            next_sonar += sim.sonar_period_s
            echoes = sim.sonar()  # the ring fires (its noise and state move on) ...
            if sonar_on.is_set():  # ... and reports, unless silenced
                cloud = s.PointCloud()
                cloud.header = _header(r, ns, "base_link")
                cloud.points = [g.Point32(float(px), float(py), 0.0) for px, py in echoes.tolist()]
                sonar_pub.publish(cloud)
        if scan_pub is not None and now >= next_scan:
            next_scan += LASER_PERIOD_S
            a0, inc, ranges = sim.laser()
            sc = s.LaserScan()
            sc.header, sc.angle_min, sc.angle_increment = _header(r, ns, "laser"), a0, inc
            sc.angle_max = a0 + inc * (len(ranges) - 1)
            sc.scan_time, sc.range_min, sc.range_max = LASER_PERIOD_S, 0.05, LASER_RANGE_M
            sc.ranges = [float(v) for v in ranges]
            scan_pub.publish(sc)
        time.sleep(max(0.0, min(next_pose, next_sonar) - (time.monotonic() - t0)))
    rospy.signal_shutdown("robot_sim stopped")
