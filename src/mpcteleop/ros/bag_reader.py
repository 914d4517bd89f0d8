"""A recorded robot bag as arrays for the open-loop replay, checked on the way in.

Reads ROS 1 bags and rosbag2 bags (MCAP or sqlite3) through ``rosbags``' ``AnyReader``:
odometry (``nav_msgs/Odometry``), sonar (``sensor_msgs/PointCloud`` as RosAria publishes
it, or ``PointCloud2`` with float ``x``, ``y`` fields), and the hand force
(``geometry_msgs/WrenchStamped``: the recorded ``/haptic/operator_wrench`` by default, when
the bag has it) or, without one, the command (``geometry_msgs/Twist``), and the haptic
device's clutch (``std_msgs/Bool``, ``/haptic/clutch``) when the bag has it. Stamps are the
messages' header stamps (the bag time for the unstamped Twist and Bool).

Every problem a user can fix is a :class:`~mpcteleop.errors.BagError` naming the bag and
the topic: a file or folder that is not a bag (another suffix, a folder without
``metadata.yaml``, contents rosbags cannot parse), a missing topic (with the topics the bag
has), a wrong type, a stamp earlier than the one before it (with its index), a bag time
(the record log time) earlier than the one written before it in its topic (with its index;
``rosbags`` would re-sort it silently), a bag that cannot be read to its end (the message
count reached, the storage's own message).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.highlevel import AnyReader

from ..errors import BagError
from ..geometry import FloatArray, robot_to_world
from ..params import SystemParams
from ..teleop import operator_force_for_command
from .frames import to_base, yaw_of
from .messages import ros2_typestore
from .replay_times import format_ns, written_times

__all__ = ["CLUTCH_TOPIC", "FORCE_TOPIC", "Recording", "open_reader", "read_recording"]

FORCE_TOPIC = "/haptic/operator_wrench"  # the project's recorded hand force f_m
CLUTCH_TOPIC = "/haptic/clutch"  # the haptic device's clutch (True: held, indexing)

_WORLD_FRAMES = frozenset({"odom", "map", "world"})
_POSE_TYPES = ("nav_msgs/msg/Odometry",)
_SONAR_TYPES = ("sensor_msgs/msg/PointCloud", "sensor_msgs/msg/PointCloud2")
_FORCE_TYPES = ("geometry_msgs/msg/WrenchStamped",)
_CMD_TYPES = ("geometry_msgs/msg/Twist", "geometry_msgs/msg/TwistStamped")
_CLUTCH_TYPES = ("std_msgs/msg/Bool",)
_PC2_FLOATS = {7: "f4", 8: "f8"}  # sensor_msgs/PointField FLOAT32, FLOAT64
_BAG_SUFFIXES = (".bag", ".mcap", ".db3")  # the files rosbags' AnyReader opens by themselves


@dataclass(frozen=True)
class Recording:
    """What the replay needs from a bag, in SI, with stamps in ns.

    Attributes
    ----------
    source : the bag's path
    pose_ns : (P,) odometry stamps, non-decreasing; pose : (P, 3) x [m], y [m], theta [rad]
    xd : (P, 3) task velocity in the world frame [m/s, m/s, rad/s]
    sweep_ns : (M,) sonar stamps; sweeps : (M, U, 2) echoes in the robot frame [m], one row
        per transducer of the parameters, NaN for no echo
    force_ns : (F,) hand-force stamps; force : (F, 3) f_m [N, N, N m]
    force_source : how the force was obtained (a topic, or derived from cmd_vel)
    force_topic : the topic it was read from; force_recorded : True for a recorded hand
        force (WrenchStamped), False for one derived from cmd_vel
    clutch_topic : the clutch's topic, None if the bag has none (never held, then);
        clutch_ns : (C,) its stamps; clutch : (C,) bool, held from each stamp to the next
    t0_ns : the first stamp of the messages read (the replay's time origin)
    notes : what the reader assumed, for the user
    """

    source: str
    pose_ns: np.ndarray
    pose: FloatArray
    xd: FloatArray
    sweep_ns: np.ndarray
    sweeps: FloatArray
    force_ns: np.ndarray
    force: FloatArray
    force_source: str
    force_topic: str = FORCE_TOPIC
    force_recorded: bool = True
    clutch_topic: str | None = None
    clutch_ns: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    clutch: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    t0_ns: int = 0
    notes: tuple[str, ...] = ()


def open_reader(path: str | Path) -> AnyReader:
    """An open ``AnyReader`` on a ROS 1 bag file or a rosbag2 folder; BagError if not one."""
    p = Path(path)
    if not p.exists():
        raise BagError(f"{p}: no such bag")
    if p.is_dir() and not (p / "metadata.yaml").is_file():
        held = ", ".join(sorted(f.name for f in p.iterdir())[:5]) or "nothing"
        raise BagError(f"{p}: not a rosbag2 folder (no metadata.yaml; it holds {held})")
    if p.is_file() and p.suffix not in _BAG_SUFFIXES:
        raise BagError(
            f"{p}: not a bag (a ROS 1 bag is a .bag file, a rosbag2 bag a folder with "
            "metadata.yaml or one .mcap or .db3 file)"
        )
    try:
        # Constructing the reader already reads (a rosbag2 folder's metadata.yaml).
        reader = AnyReader([p], default_typestore=ros2_typestore())
        reader.open()
    except Exception as exc:  # rosbags raises several kinds for files it cannot parse
        files = [p] if p.is_file() else sorted(f for f in p.iterdir() if f.suffix != ".yaml")
        ends = ", ".join(f"{f.name} ends at byte {f.stat().st_size}" for f in files) or "none"
        raise BagError(
            f"{p}: cannot be read as a bag ({ends}; truncated or not a bag?): {exc}"
        ) from None
    return reader


def _connections(reader: AnyReader, bag: Path, topic: str, allowed: tuple[str, ...]) -> list[Any]:
    conns = [c for c in reader.connections if c.topic == topic]
    if not conns:
        have = ", ".join(sorted({c.topic for c in reader.connections})) or "none"
        raise BagError(f"{bag}: topic {topic} not found; the bag has: {have}")
    for c in conns:
        if c.msgtype not in allowed:
            raise BagError(
                f"{bag}: topic {topic} has type {c.msgtype}; expected {' or '.join(allowed)}"
            )
    return conns


def _check_bag_times(bag: Path, topic: str, conns: list[Any]) -> None:
    """Refuse a topic whose bag times go back in the order its messages were written."""
    try:
        ns = written_times(conns)
    except Exception as exc:  # a storage that cannot be scanned to its end
        raise BagError(
            f"{bag}: topic {topic}: the bag cannot be read (truncated or corrupt): {exc}"
        ) from None
    if ns is None:
        return
    back = np.flatnonzero(np.diff(ns) < 0)
    if back.size:
        i = int(back[0]) + 1
        raise BagError(
            f"{bag}: topic {topic}: bag times go back at message {i}: "
            f"{format_ns(int(ns[i]))} after {format_ns(int(ns[i - 1]))} "
            "(the record log times, as written; the bag is out of order)"
        )


def _messages(reader: AnyReader, bag: Path, conns: list[Any]) -> Iterator[tuple[int, Any]]:
    """(bag time [ns], message) of ``conns``; a read that fails names the message reached,
    bag times that go back as written are refused (:func:`_check_bag_times`)."""
    count = 0
    topic = conns[0].topic
    _check_bag_times(bag, topic, conns)
    it = reader.messages(connections=conns)
    while True:
        try:
            conn, ns, raw = next(it)
            msg = reader.deserialize(raw, conn.msgtype)
        except StopIteration:
            return
        except Exception as exc:  # truncated chunks and records surface as many kinds
            raise BagError(
                f"{bag}: topic {topic}: the bag cannot be read past message {count} "
                f"(truncated or corrupt): {exc}"
            ) from None
        count += 1
        yield ns, msg


def _stamp(msg: Any) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def _check_order(bag: Path, topic: str, ns: np.ndarray) -> None:
    back = np.flatnonzero(np.diff(ns) < 0)
    if back.size:
        i = int(back[0]) + 1
        raise BagError(
            f"{bag}: topic {topic}: stamps go back at message {i}: "
            f"{format_ns(int(ns[i]))} after {format_ns(int(ns[i - 1]))}"
        )


def _cloud_xy(msg: Any, typename: str, bag: Path, topic: str) -> FloatArray:
    if typename == "sensor_msgs/msg/PointCloud":
        return np.array([(p.x, p.y) for p in msg.points], dtype=float).reshape(-1, 2)
    fields = {f.name: f for f in msg.fields}
    if "x" not in fields or "y" not in fields:
        raise BagError(f"{bag}: topic {topic}: PointCloud2 without x and y fields")
    order = ">" if msg.is_bigendian else "<"
    formats = []
    for name in ("x", "y"):
        code = _PC2_FLOATS.get(int(fields[name].datatype))
        if code is None:
            raise BagError(
                f"{bag}: topic {topic}: field {name} is not a float "
                f"(datatype {fields[name].datatype})"
            )
        formats.append(order + code)
    offsets = [fields["x"].offset, fields["y"].offset]
    layout: dict[str, Any] = {"names": ["x", "y"], "formats": formats, "offsets": offsets}
    dtype = np.dtype({**layout, "itemsize": int(msg.point_step)})  # type: ignore[call-overload]
    n = int(msg.width) * int(msg.height)
    data = np.asarray(msg.data, dtype=np.uint8)
    if n * int(msg.point_step) > data.size:
        raise BagError(f"{bag}: topic {topic}: PointCloud2 holds {data.size} bytes for {n} points")
    cloud = np.frombuffer(data.tobytes(), dtype=dtype, count=n)
    return np.column_stack((cloud["x"], cloud["y"])).astype(float)


def _fit(xy: FloatArray, n_units: int) -> FloatArray:
    """One row per transducer: the first ``n_units`` points (RosAria's order: the front ring
    first), NaN rows when the cloud has fewer."""
    out = np.full((n_units, 2), np.nan)
    k = min(n_units, xy.shape[0])
    out[:k] = xy[:k]
    return out


def read_recording(
    path: str | Path,
    params: SystemParams,
    *,
    pose_topic: str = "/RosAria/pose",
    sonar_topic: str = "/RosAria/sonar",
    force_topic: str | None = None,
    cmd_topic: str = "/RosAria/cmd_vel",
    clutch_topic: str | None = None,
) -> Recording:
    """Read the robot's odometry, sonar and hand force (or cmd_vel) from the bag at ``path``.

    The hand force is read from ``force_topic``, or without one from :data:`FORCE_TOPIC`
    when the bag has it (the force the loop recorded: what the MPC saw). Failing both, the
    operator's intent is derived from ``cmd_topic`` through
    :func:`~mpcteleop.teleop.operator_force_for_command` at the heading of the latest pose,
    and :attr:`Recording.force_source` says so. The clutch is read the same way from
    ``clutch_topic`` or :data:`CLUTCH_TOPIC` (none: never held). Echoes farther from the
    robot centre than the sonar's range plus the transducer offset are taken as no echo
    (ARIA reports its maximum range when nothing answers).
    """
    bag = Path(path)
    reader = open_reader(bag)
    notes: list[str] = []
    try:
        pose_conns = _connections(reader, bag, pose_topic, _POSE_TYPES)
        sonar_conns = _connections(reader, bag, sonar_topic, _SONAR_TYPES)
        have = {c.topic for c in reader.connections}
        if force_topic is None and FORCE_TOPIC in have:
            force_topic = FORCE_TOPIC
        if force_topic is not None:
            force_conns = _connections(reader, bag, force_topic, _FORCE_TYPES)
        else:
            force_conns = _connections(reader, bag, cmd_topic, _CMD_TYPES)
        if clutch_topic is None and CLUTCH_TOPIC in have:
            clutch_topic = CLUTCH_TOPIC
        clutch_conns = (
            None if clutch_topic is None else _connections(reader, bag, clutch_topic, _CLUTCH_TYPES)
        )

        pose_ns, pose, xd = [], [], []
        for _, msg in _messages(reader, bag, pose_conns):
            pose_ns.append(_stamp(msg))
            p, q, tw = msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist
            th = yaw_of(q.z, q.w, q.x, q.y)
            pose.append((p.x, p.y, th))
            # The twist is in the child frame (base_link, REP 105): rotate it to the world.
            vx, vy = robot_to_world(math.cos(th), math.sin(th), tw.linear.x, tw.linear.y)
            xd.append((vx, vy, tw.angular.z))
        if not pose_ns:
            raise BagError(f"{bag}: topic {pose_topic} has no messages")
        pose_ns_a = np.asarray(pose_ns, dtype=np.int64)
        _check_order(bag, pose_topic, pose_ns_a)
        pose_a = np.asarray(pose, dtype=float)

        n_units = len(params.sonar.units)
        reach = params.sonar.max_range_m + max(math.hypot(x, y) for x, y, _ in params.sonar.units)
        sweep_ns, sweeps = [], []
        for _, msg in _messages(reader, bag, sonar_conns):
            s_ns = _stamp(msg)
            xy = _cloud_xy(msg, sonar_conns[0].msgtype, bag, sonar_topic)
            if msg.header.frame_id.lstrip("/") in _WORLD_FRAMES:
                i = max(0, int(np.searchsorted(pose_ns_a, s_ns, side="right")) - 1)
                xy = to_base(pose_a[i], xy)
            far = np.hypot(xy[:, 0], xy[:, 1]) > reach
            xy[far] = np.nan
            sweep_ns.append(s_ns)
            sweeps.append(_fit(xy, n_units))
        sweep_ns_a = np.asarray(sweep_ns, dtype=np.int64)
        _check_order(bag, sonar_topic, sweep_ns_a)
        if sweeps and np.isnan(np.asarray(sweeps)).all():
            notes.append(f"{sonar_topic}: no echo within the sonar's range in any sweep")

        force_ns, force = [], []
        if force_topic is not None:
            for _, msg in _messages(reader, bag, force_conns):
                force_ns.append(_stamp(msg))
                w = msg.wrench
                force.append((w.force.x, w.force.y, w.torque.z))
            source = f"recorded hand force {force_topic}"
            read_from = force_topic
        else:
            stamped = force_conns[0].msgtype.endswith("TwistStamped")
            for ns, msg in _messages(reader, bag, force_conns):
                t_ns = _stamp(msg) if stamped else ns
                tw = msg.twist if stamped else msg
                i = max(0, int(np.searchsorted(pose_ns_a, t_ns, side="right")) - 1)
                f = operator_force_for_command(
                    params.teleop, pose_a[i, 2], np.array([tw.linear.x, tw.angular.z])
                )
                force_ns.append(t_ns)
                force.append(tuple(f))
            source = (
                f"derived from {cmd_topic} through the inverse of the teleoperation map "
                f"(steady state; the bag has no {FORCE_TOPIC} and no force topic was given)"
            )
            read_from = cmd_topic
        force_ns_a = np.asarray(force_ns, dtype=np.int64)
        _check_order(bag, read_from, force_ns_a)

        # Bool has no header: its bag time is its stamp. Held from each message to the next.
        clutch_ns, clutch = [], []
        for ns, msg in _messages(reader, bag, clutch_conns) if clutch_conns else ():
            clutch_ns.append(ns)
            clutch.append(bool(msg.data))
    finally:
        reader.close()
    firsts = [int(a[0]) for a in (pose_ns_a, sweep_ns_a, force_ns_a) if a.size]
    return Recording(
        source=str(bag),
        pose_ns=pose_ns_a,
        pose=pose_a,
        xd=np.asarray(xd, dtype=float),
        sweep_ns=sweep_ns_a,
        sweeps=np.asarray(sweeps, dtype=float).reshape(-1, n_units, 2),
        force_ns=force_ns_a,
        force=np.asarray(force, dtype=float).reshape(-1, 3),
        force_source=source,
        force_topic=read_from,
        force_recorded=read_from == force_topic,
        clutch_topic=clutch_topic,
        clutch_ns=np.asarray(clutch_ns, dtype=np.int64),
        clutch=np.asarray(clutch, dtype=bool),
        t0_ns=min(firsts),
        notes=tuple(notes),
    )
