"""Export of a run as a bag: every topic read back (rosbags for every format, the mcap
reader for MCAP) and compared with the trace at the same stamps; counts match the rates."""

from __future__ import annotations

import json
import math
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

pytest.importorskip("rosbags")

from rosbags.highlevel import AnyReader

from mpcteleop.cli import main
from mpcteleop.config import params_from_mapping
from mpcteleop.ros.frames import to_world, yaw_of
from mpcteleop.ros.messages import Messages, ros2_typestore
from mpcteleop.ros.trace_export import ObstacleMarkers, export_trace, pose_stride
from mpcteleop.sim.trace import Trace


def _read(bag: Path) -> dict[str, list[tuple[int, Any]]]:
    """Every message of the bag by topic: (bag time [ns], message)."""
    out: dict[str, list[tuple[int, Any]]] = defaultdict(list)
    with AnyReader([bag]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        for conn, ns, raw in reader.messages():
            out[conn.topic].append((ns, reader.deserialize(raw, conn.msgtype)))
    out["__types__"] = [(0, types)]
    return out


def _stamp(msg: Any) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def _ticks(trace: Trace, stamps: list[int]) -> np.ndarray:
    return np.rint(np.asarray(stamps) * 1e-9 / trace.dt_s).astype(int)


@pytest.fixture(scope="module")
def trace(corridor_run: Path) -> Trace:
    return Trace.load(corridor_run)


@pytest.fixture(scope="module", params=["rosbag2-mcap", "rosbag2-sqlite3"])
def exported(
    request: pytest.FixtureRequest, trace: Trace, tmp_path_factory: pytest.TempPathFactory
):
    bag = tmp_path_factory.mktemp("export") / "bag"
    export_trace(trace, bag, request.param)
    return bag, _read(bag)


def test_topics_types_and_counts_follow_the_rates(trace: Trace, exported) -> None:
    _, msgs = exported
    types = msgs["__types__"][0][1]
    assert types["/RosAria/pose"] == "nav_msgs/msg/Odometry"
    assert types["/RosAria/sonar"] == "sensor_msgs/msg/PointCloud"
    assert types["/RosAria/sonar_pointcloud2"] == "sensor_msgs/msg/PointCloud2"
    assert types["/map"] == "nav_msgs/msg/OccupancyGrid"
    assert types["/mpc/obstacles"] == "visualization_msgs/msg/MarkerArray"
    assert types["/mpc/status"] == "diagnostic_msgs/msg/DiagnosticArray"
    n, m, s = len(trace["t"]), len(trace["sonar_t"]), len(trace["mpc_t"])
    stride = pose_stride(trace.dt_s)
    assert stride == 10  # 100 Hz at 1 ms ticks
    per_pose = math.ceil(n / stride)
    for topic in (
        "/RosAria/pose",
        "/tf",
        "/RosAria/cmd_vel",
        "/haptic/felt_wrench",
        "/haptic/handle_pose",
    ):
        assert len(msgs[topic]) == per_pose, topic
    assert len(msgs["/haptic/operator_wrench"]) == n
    assert len(msgs["/RosAria/sonar"]) == len(msgs["/RosAria/sonar_pointcloud2"]) == m
    for i in range(8):
        assert len(msgs[f"/RosAria/sonar_range/{i}"]) == m
    for topic in ("/mpc/predicted_path", "/mpc/status"):
        assert len(msgs[topic]) == s, topic
    # The obstacle model is sent when it changes: at the first solve after each sweep.
    assert len(msgs["/mpc/obstacles"]) == m
    assert len(msgs["/tf_static"]) == len(msgs["/map_walls"]) == len(msgs["/map"]) == 1


def test_poses_forces_and_commands_equal_the_trace(trace: Trace, exported) -> None:
    _, msgs = exported
    odo = msgs["/RosAria/pose"]
    stamps = [_stamp(m) for _, m in odo]
    assert stamps == [ns for ns, _ in odo]  # bag time = header stamp = trace time
    idx = _ticks(trace, stamps)
    np.testing.assert_allclose(np.asarray(stamps) * 1e-9, trace["t"][idx], atol=1e-12)
    pose = np.array(
        [(p.position.x, p.position.y, yaw_of(p.orientation.z, p.orientation.w))
         for p in (m.pose.pose for _, m in odo)]
    )  # fmt: skip
    want = trace["x_s"][idx]
    np.testing.assert_allclose(pose[:, :2], want[:, :2], atol=1e-12)
    np.testing.assert_allclose(np.angle(np.exp(1j * (pose[:, 2] - want[:, 2]))), 0.0, atol=1e-12)
    # The twist is in base_link: forward speed and no sideways slip on a differential drive.
    th = want[:, 2]
    v = np.array([m.twist.twist.linear.x for _, m in odo])
    xd = trace["xd_s"][idx]
    np.testing.assert_allclose(v, np.cos(th) * xd[:, 0] + np.sin(th) * xd[:, 1], atol=1e-12)
    assert odo[0][1].header.frame_id == "odom" and odo[0][1].child_frame_id == "base_link"

    for topic, key in (("/haptic/operator_wrench", "f_m"), ("/haptic/felt_wrench", "f_c")):
        rows = msgs[topic]
        i = _ticks(trace, [_stamp(m) for _, m in rows])
        got = np.array([(m.wrench.force.x, m.wrench.force.y, m.wrench.torque.z) for _, m in rows])
        np.testing.assert_allclose(got, trace[key][i], atol=1e-12, err_msg=topic)
    assert np.abs(trace["f_c"]).max() > 1e-3  # the felt force is not trivially zero here

    cmd = msgs["/RosAria/cmd_vel"]
    i = _ticks(trace, [ns for ns, _ in cmd])
    got = np.array([(m.linear.x, m.angular.z) for _, m in cmd])
    np.testing.assert_allclose(got, trace["qd_s_des"][i], atol=1e-12)
    handle = msgs["/haptic/handle_pose"]
    i = _ticks(trace, [_stamp(m) for _, m in handle])
    got = np.array([(m.pose.position.x, m.pose.position.y) for _, m in handle])
    np.testing.assert_allclose(got, trace["x_h"][i, :2], atol=1e-12)

    tf = msgs["/tf"]
    t0 = tf[len(tf) // 2][1].transforms[0]
    k = _ticks(trace, [_stamp(t0)])[0]
    assert (t0.header.frame_id, t0.child_frame_id) == ("odom", "base_link")
    np.testing.assert_allclose(
        (t0.transform.translation.x, t0.transform.translation.y), trace["x_s"][k, :2], atol=1e-12
    )


def test_sonar_points_and_ranges_equal_the_trace(trace: Trace, exported) -> None:
    _, msgs = exported
    params = params_from_mapping(trace.manifest["params"])
    clouds = msgs["/RosAria/sonar"]
    for j, (_, cloud) in enumerate(clouds):
        assert cloud.header.frame_id == "base_link"
        k = _ticks(trace, [_stamp(cloud)])[0]
        assert trace["sonar_t"][j] == pytest.approx(trace["t"][k])
        base = np.array([(p.x, p.y) for p in cloud.points])
        world = to_world(trace["x_s"][k], base)
        # Point32 is float32: about 1e-7 m at these distances.
        np.testing.assert_allclose(world, trace["sonar_points"][j], atol=1e-6, equal_nan=True)
    assert np.isfinite(trace["sonar_points"]).any() and np.isposinf(trace["sonar_range"]).any()
    for i in range(8):
        got = np.array([m.range for _, m in msgs[f"/RosAria/sonar_range/{i}"]])
        want = trace["sonar_range"][:, i]  # +inf: no echo, NaN: no reading (REP 117)
        np.testing.assert_allclose(got, want, rtol=1e-6)
        first = msgs[f"/RosAria/sonar_range/{i}"][0][1]
        assert first.header.frame_id == f"sonar_{i}" and first.radiation_type == 0
    static = [t for t in msgs["/tf_static"][0][1].transforms if t.header.frame_id == "base_link"]
    assert [t.child_frame_id for t in static] == [f"sonar_{i}" for i in range(8)]
    for t, (x, y, heading_deg) in zip(static, params.sonar.units, strict=True):
        assert (t.transform.translation.x, t.transform.translation.y) == pytest.approx((x, y))
        assert math.degrees(
            yaw_of(t.transform.rotation.z, t.transform.rotation.w)
        ) == pytest.approx(heading_deg)


def test_solves_walls_and_manifest(trace: Trace, exported) -> None:
    bag, msgs = exported
    paths = msgs["/mpc/predicted_path"]
    for j in (0, len(paths) // 2, len(paths) - 1):
        got = np.array([(p.pose.position.x, p.pose.position.y) for p in paths[j][1].poses])
        want = trace["mpc_predicted"][j]
        want = want[np.all(np.isfinite(want), axis=1)]
        np.testing.assert_allclose(got, want[:, :2], atol=1e-12)
    status = msgs["/mpc/status"]
    for j, (_, arr) in enumerate(status):
        values = {kv.key: kv.value for kv in arr.status[0].values}
        assert int(values["status"]) == trace["mpc_status"][j]
        assert int(values["active_constraints"]) == trace["mpc_active_constraints"][j]
    # Obstacles: every array starts by deleting the last one; the last holds the final stack.
    for _, arr in msgs["/mpc/obstacles"]:
        assert arr.markers[0].action == 3  # DELETEALL
    last = msgs["/mpc/obstacles"][-1][1].markers
    seg = next(mk for mk in last if mk.ns == "segments")
    ends = np.array([(p.x, p.y) for p in seg.points]).reshape(-1, 4)
    assert len(trace["segments"]) > 0
    np.testing.assert_allclose(ends, trace["segments"], atol=1e-6)
    walls = msgs["/map_walls"][0][1].markers[0]
    np.testing.assert_allclose(
        np.array([(p.x, p.y) for p in walls.points]).reshape(-1, 4), trace["walls"]
    )
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    manifest = json.loads(meta["custom_data"]["mpcteleop.manifest"])
    assert (
        manifest["seed"] == trace.manifest["seed"]
        and manifest["params"] == trace.manifest["params"]
    )
    qos = {
        t["topic_metadata"]["name"]: t["topic_metadata"]["offered_qos_profiles"]
        for t in meta["topics_with_message_count"]
    }
    for topic in ("/tf_static", "/map_walls", "/map"):  # latched: late subscribers get them
        assert qos[topic][0]["durability"] == "transient_local", topic
    assert qos["/tf"] == []


def test_mcap_reader_agrees(trace: Trace, tmp_path: Path) -> None:
    """The mcap library's own reader and ROS 2 decoder, independent of rosbags."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    bag = tmp_path / "bag"
    export_trace(trace, bag)
    files = list(bag.glob("*.mcap"))
    assert len(files) == 1
    counts: dict[str, int] = defaultdict(int)
    poses, forces = [], []
    with files[0].open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _, channel, message, msg in reader.iter_decoded_messages():
            counts[channel.topic] += 1
            if channel.topic == "/RosAria/pose":
                poses.append((message.log_time, msg.pose.pose.position.x, msg.pose.pose.position.y))
            if channel.topic == "/haptic/operator_wrench":
                forces.append((message.log_time, msg.wrench.force.x, msg.wrench.torque.z))
    assert counts["/haptic/operator_wrench"] == len(trace["t"])
    assert counts["/RosAria/sonar"] == len(trace["sonar_t"])
    assert counts["/mpc/status"] == len(trace["mpc_t"])
    p = np.array(poses)
    i = _ticks(trace, p[:, 0].astype(np.int64).tolist())
    np.testing.assert_allclose(p[:, 1:], trace["x_s"][i, :2], atol=1e-12)
    f = np.array(forces)
    i = _ticks(trace, f[:, 0].astype(np.int64).tolist())
    np.testing.assert_allclose(f[:, 1:], trace["f_m"][i][:, [0, 2]], atol=1e-12)


def test_ros1_export_is_read_by_rosbags(trace: Trace, tmp_path: Path) -> None:
    bag = tmp_path / "run.bag"
    export_trace(trace, bag, "ros1")
    msgs = _read(bag)
    assert len(msgs["/haptic/operator_wrench"]) == len(trace["t"])
    assert len(msgs["/RosAria/sonar"]) == len(trace["sonar_t"])
    odo = msgs["/RosAria/pose"]
    idx = _ticks(trace, [_stamp(m) for _, m in odo])
    got = np.array([(m.pose.pose.position.x, m.pose.pose.position.y) for _, m in odo])
    np.testing.assert_allclose(got, trace["x_s"][idx, :2], atol=1e-12)
    manifest = json.loads(msgs["/mpcteleop/manifest"][0][1].data)
    assert manifest["params"] == trace.manifest["params"]
    assert len(msgs["/tf"]) == len(odo)


def test_export_cli_is_atomic_and_names_bad_input(
    corridor_run: Path, tmp_path: Path, capsys
) -> None:
    out = tmp_path / "bag"
    assert main(["export", str(corridor_run), str(out), "--format", "rosbag2-sqlite3"]) == 0
    assert (out / "metadata.yaml").is_file() and list(out.glob("*.db3"))
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary left
    assert main(["export", str(corridor_run), str(out)]) == 2  # exists, no --force
    assert "--force" in capsys.readouterr().err
    assert main(["export", str(tmp_path / "nothing"), str(tmp_path / "b2")]) == 2
    err = capsys.readouterr().err
    assert "trace.npz" in err and not (tmp_path / "b2").exists()


def test_zero_length_segments_are_published_as_points() -> None:
    # A segment model may hand points out as zero-length segments (mapper.echo_points, E10):
    # /mpc/obstacles shows them with the points, not as invisible zero-length lines.
    markers = ObstacleMarkers(Messages(ros2_typestore()))
    points = np.array([[1.0, 2.0]])
    segments = np.array([[0.0, 0.0, 1.0, 0.0], [3.0, 4.0, 3.0, 4.0]])
    arr = markers.update(5, points, segments)
    assert arr is not None
    by_ns = {mk.ns: mk for mk in arr.markers}
    lines = np.array([(p.x, p.y) for p in by_ns["segments"].points]).reshape(-1, 4)
    np.testing.assert_array_equal(lines, segments[:1])
    dots = np.array([(p.x, p.y) for p in by_ns["points"].points])
    np.testing.assert_array_equal(dots, [[1.0, 2.0], [3.0, 4.0]])
