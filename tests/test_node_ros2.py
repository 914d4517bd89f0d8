"""``mpcteleop node`` and ``mpcteleop robot-sim`` over ROS 2 (Cyclone DDS), end to end.

The simulated P3-DX in the ``wall`` scenario (a wall 3 m ahead) and the node run as
subprocesses on a private ``ROS_DOMAIN_ID``, Cyclone DDS held to the loopback interface by
a configuration of this file. The operator and every reader of results are this test's own:
plain Cyclone DDS entities on IDL types written below (ROS 2's DDS names), not the project's.
No ``from __future__ import annotations``: cyclonedds reads the field types at run time.
"""

import json
import math
import os
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import pytest
from node_procs import SRC, Procs, procs

dds_domain = pytest.importorskip("cyclonedds.domain")
from cyclonedds.idl import IdlStruct  # noqa: E402
from cyclonedds.idl import types as t  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.qos import Policy, Qos  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from cyclonedds.util import duration  # noqa: E402

LOOPBACK = (
    "<CycloneDDS><Domain Id='any'><General><Interfaces><NetworkInterface name='lo'/>"
    "</Interfaces><AllowMulticast>false</AllowMulticast></General><Discovery>"
    "<ParticipantIndex>auto</ParticipantIndex><MaxAutoParticipantIndex>30"
    "</MaxAutoParticipantIndex><Peers><Peer Address='127.0.0.1'/></Peers></Discovery>"
    "</Domain></CycloneDDS>"
)
DOMAIN = 120 + os.getpid() % 100  # private: not 0, and not another run's


# ROS 2's messages as DDS sees them (the fields of the Humble .msg files, in order)
def _cov() -> list[float]:
    return [0.0] * 36


@dataclass
class TTime(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: t.int32 = 0
    nanosec: t.uint32 = 0


@dataclass
class THeader(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: TTime = field(default_factory=TTime)
    frame_id: str = ""


@dataclass
class TVector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    x: t.float64 = 0.0
    y: t.float64 = 0.0
    z: t.float64 = 0.0


@dataclass
class TTwist(IdlStruct, typename="geometry_msgs::msg::dds_::Twist_"):
    linear: TVector3 = field(default_factory=TVector3)
    angular: TVector3 = field(default_factory=TVector3)


@dataclass
class TWrench(IdlStruct, typename="geometry_msgs::msg::dds_::Wrench_"):
    force: TVector3 = field(default_factory=TVector3)
    torque: TVector3 = field(default_factory=TVector3)


@dataclass
class TWrenchStamped(IdlStruct, typename="geometry_msgs::msg::dds_::WrenchStamped_"):
    header: THeader = field(default_factory=THeader)
    wrench: TWrench = field(default_factory=TWrench)


@dataclass
class TPoint(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    x: t.float64 = 0.0
    y: t.float64 = 0.0
    z: t.float64 = 0.0


@dataclass
class TQuaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: t.float64 = 0.0
    y: t.float64 = 0.0
    z: t.float64 = 0.0
    w: t.float64 = 1.0


@dataclass
class TPose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    position: TPoint = field(default_factory=TPoint)
    orientation: TQuaternion = field(default_factory=TQuaternion)


@dataclass
class TPoseCov(IdlStruct, typename="geometry_msgs::msg::dds_::PoseWithCovariance_"):
    pose: TPose = field(default_factory=TPose)
    covariance: t.array[t.float64, 36] = field(default_factory=_cov)


@dataclass
class TTwistCov(IdlStruct, typename="geometry_msgs::msg::dds_::TwistWithCovariance_"):
    twist: TTwist = field(default_factory=TTwist)
    covariance: t.array[t.float64, 36] = field(default_factory=_cov)


@dataclass
class TOdometry(IdlStruct, typename="nav_msgs::msg::dds_::Odometry_"):
    header: THeader = field(default_factory=THeader)
    child_frame_id: str = ""
    pose: TPoseCov = field(default_factory=TPoseCov)
    twist: TTwistCov = field(default_factory=TTwistCov)


@dataclass
class TKeyValue(IdlStruct, typename="diagnostic_msgs::msg::dds_::KeyValue_"):
    key: str = ""
    value: str = ""


@dataclass
class TStatus(IdlStruct, typename="diagnostic_msgs::msg::dds_::DiagnosticStatus_"):
    level: t.byte = 0
    name: str = ""
    message: str = ""
    hardware_id: str = ""
    values: t.sequence[TKeyValue] = field(default_factory=list)


@dataclass
class TDiagnostics(IdlStruct, typename="diagnostic_msgs::msg::dds_::DiagnosticArray_"):
    header: THeader = field(default_factory=THeader)
    status: t.sequence[TStatus] = field(default_factory=list)


@dataclass
class TString(IdlStruct, typename="std_msgs::msg::dds_::String_"):
    data: str = ""


@dataclass
class TBool(IdlStruct, typename="std_msgs::msg::dds_::Bool_"):
    data: bool = False


RELIABLE = Qos(Policy.Reliability.Reliable(duration(milliseconds=100)),
               Policy.History.KeepLast(10), Policy.Durability.Volatile)  # fmt: skip
BEST_EFFORT = Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(10))
LATCHED = Qos(Policy.Reliability.Reliable(duration(milliseconds=100)),
              Policy.History.KeepLast(10), Policy.Durability.TransientLocal)  # fmt: skip


class Bus:
    """The test's participant: writers, and readers that record (receipt time, sample)."""

    def __init__(self) -> None:
        self.domain = dds_domain.Domain(DOMAIN, LOOPBACK)
        self.dp = dds_domain.DomainParticipant(DOMAIN)
        self.topics: dict[str, Topic[Any]] = {}
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []

    def _topic(self, name: str, kind: type) -> Topic[Any]:
        if name not in self.topics:
            self.topics[name] = Topic(self.dp, "rt" + name, kind)
        return self.topics[name]

    def writer(self, name: str, kind: type, qos: Qos = RELIABLE) -> DataWriter[Any]:
        return DataWriter(self.dp, self._topic(name, kind), qos)

    def record(self, name: str, kind: type, qos: Qos = RELIABLE) -> list[tuple[float, Any]]:
        """A list that fills with (time.time(), sample) of ``name`` until :meth:`close`."""
        reader = DataReader(self.dp, self._topic(name, kind), qos)
        rows: list[tuple[float, Any]] = []

        def poll() -> None:
            while not self._stop.is_set():
                for s in reader.take(N=100):
                    if isinstance(s, kind):
                        rows.append((time.time(), s))
                time.sleep(0.005)

        th = threading.Thread(target=poll, daemon=True)
        th.start()
        self._threads.append(th)
        return rows

    def close(self) -> None:
        self._stop.set()
        for th in self._threads:
            th.join(timeout=2)


class Operator:
    """A joystick at 20 Hz on ``cmd_vel_teleop`` until :meth:`stop` (the last send's time)."""

    def __init__(self, bus: Bus, v: float, w: float) -> None:
        self._w = bus.writer("/cmd_vel_teleop", TTwist)
        self._stop, self.last = threading.Event(), 0.0
        msg = TTwist(linear=TVector3(x=v), angular=TVector3(z=w))

        def run() -> None:
            while not self._stop.is_set():
                self._w.write(msg)
                self.last = time.time()
                time.sleep(0.05)

        self._th = threading.Thread(target=run, daemon=True)
        self._th.start()

    def stop(self) -> float:
        self._stop.set()
        self._th.join(timeout=2)
        return self.last


@pytest.fixture(scope="module")
def ros2(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Procs, Bus]]:
    logs = tmp_path_factory.mktemp("ros2")
    (logs / "cyclonedds.xml").write_text(LOOPBACK)
    env = {"ROS_DOMAIN_ID": str(DOMAIN), "CYCLONEDDS_URI": f"file://{logs / 'cyclonedds.xml'}"}
    bus = Bus()
    try:
        with procs(env, logs) as group:
            group.mpcteleop("sim", ["robot-sim", "--transport", "ros2", "--scenario", "wall",
                                    "--duration", "300"])  # fmt: skip
            group.mpcteleop("node", ["node", "--transport", "ros2", "--assist", "mpc-lines",
                                     "--duration", "300"])  # fmt: skip
            group.wait_for("node", "ready after", 300)
            group.wait_for("sim", "robot-sim: wall", 60)
            time.sleep(2.0)  # discovery
            yield group, bus
    finally:
        bus.close()


def _wait(rows: list[tuple[float, Any]], ok: Callable[[], bool], timeout_s: float) -> None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end and not ok():
        time.sleep(0.1)


def _x(s: TOdometry) -> float:
    return s.pose.pose.position.x


def _yaw(s: TOdometry) -> float:
    q = s.pose.pose.orientation
    return 2.0 * math.atan2(q.z, q.w)


def test_the_node_drives_the_robot_safely_over_ros2(ros2: tuple[Procs, Bus]) -> None:
    group, bus = ros2
    poses = bus.record("/RosAria/pose", TOdometry, BEST_EFFORT)
    felt = bus.record("/haptic/felt_wrench", TWrenchStamped)
    cmds = bus.record("/RosAria/cmd_vel", TTwist)
    diag = bus.record("/diagnostics", TDiagnostics)
    contact = bus.record("/robot_sim/contact", TString, LATCHED)
    _wait(poses, lambda: len(poses) > 10, 30)
    assert poses, group.log("sim")

    # 1. straight at the wall at 0.5 m/s: stopped short, no contact, a push on the hand
    op = Operator(bus, 0.5, 0.0)

    def held() -> bool:
        recent = [_x(s) for tr, s in poses if tr > time.time() - 2.0]
        return len(recent) > 20 and recent[-1] > 1.0 and max(recent) - min(recent) < 0.05

    _wait(poses, held, 30)
    op.stop()
    xs = [_x(s) for tr, s in poses if tr > time.time() - 2.0]
    assert 1.0 < xs[-1] < 3.0 - 0.25 and max(xs) - min(xs) < 0.05, xs  # held short
    assert min(s.wrench.force.x for _, s in felt) < -1.0  # pushed back [N]

    # 2. a turn there: the robot turns away
    yaw0 = _yaw(poses[-1][1])
    op = Operator(bus, 0.0, 0.8)
    time.sleep(3.0)
    op.stop()
    assert abs(math.remainder(_yaw(poses[-1][1]) - yaw0, 2 * math.pi)) > math.radians(60)

    # 3. a silent operator: cmd_vel is zero within 0.3 s of the last message
    time.sleep(1.0)
    op = Operator(bus, 0.0, 0.6)  # a turn in place: no guard limits it (see test_node_ros1)
    t_start = time.time()
    time.sleep(2.5)
    t_last = op.stop()
    time.sleep(1.5)
    late = [s for tr, s in cmds if tr > t_last + 0.3]
    early = [s for tr, s in cmds if t_start < tr < t_last + 0.2]
    assert late and all(s.linear.x == 0.0 and s.angular.z == 0.0 for s in late)
    assert early and max(s.angular.z for s in early) > 0.1  # it was turning until then

    # 4. NaN and out-of-range messages: rejected, counted, the node runs on
    w = bus.writer("/cmd_vel_teleop", TTwist)
    for bad in (math.nan, 1e6):
        w.write(TTwist(linear=TVector3(x=bad)))
        time.sleep(0.1)

    def rejected() -> int:
        for _, arr in reversed(diag):
            for st in arr.status:
                values = {kv.key: kv.value for kv in st.values}
                if "rejected" in values:
                    return int(json.loads(values["rejected"]).get("operator twist", 0))
        return 0

    _wait(diag, lambda: rejected() >= 2, 5)
    assert rejected() >= 2, [s for _, s in diag[-1:]]
    node = next(p for name, p, _ in group.procs if name == "node")
    assert node.poll() is None

    # 5. the sonar falls silent: no translation, turning stays free
    bus.writer("/robot_sim/sonar_enabled", TBool).write(TBool(data=False))
    time.sleep(1.0)  # beyond 3 sonar periods (0.6 s)
    t0 = time.time()
    op = Operator(bus, 0.3, 0.5)
    time.sleep(2.5)
    op.stop()
    turning = [s for tr, s in cmds if tr > t0 and s.angular.z != 0.0]  # the operator's
    assert turning and all(s.linear.x <= 0.0 for s in turning)
    assert max(s.angular.z for s in turning) > 0.3
    assert "Traceback" not in group.log("node")
    assert not contact, [s.data for _, s in contact]


def test_ros_names_become_rt_topics_after_remapping() -> None:
    from mpcteleop.node.ros2_bus import Names

    names = Names(["/scan:=/base_scan", "cmd_vel_teleop:=/joy/cmd_vel"])
    assert names.topic("/scan") == "rt/base_scan"
    assert names.topic("cmd_vel_teleop") == "rt/joy/cmd_vel"  # relative: the root namespace
    assert names.topic("/RosAria/pose") == "rt/RosAria/pose"  # not remapped


def _cli(
    args: list[str], env: dict[str, str], prelude: str = ""
) -> subprocess.CompletedProcess[str]:
    code = f"{prelude}import sys; from mpcteleop.cli import main; sys.exit(main({args!r}))"
    full = {**os.environ, "PYTHONPATH": SRC, **env}
    return subprocess.run([sys.executable, "-c", code], env=full, capture_output=True,
                          text=True, timeout=120)  # fmt: skip


@pytest.mark.parametrize("value", ["300", "-1", "ten"])
def test_a_bad_ros_domain_id_exits_2_naming_it(value: str) -> None:
    run = _cli(["node", "--transport", "ros2"], {"ROS_DOMAIN_ID": value})
    assert run.returncode == 2 and "ROS_DOMAIN_ID" in run.stderr and value in run.stderr
    assert "Traceback" not in run.stderr


def test_without_cyclonedds_ros2_exits_2_saying_what_to_install() -> None:
    hide = "import sys; sys.modules['cyclonedds'] = None; "  # as if the extra were missing
    run = _cli(["robot-sim", "--transport", "ros2", "--scenario", "wall"], {}, hide)
    assert run.returncode == 2 and "mpcteleop[ros2]" in run.stderr, run.stderr
    assert "Traceback" not in run.stderr
