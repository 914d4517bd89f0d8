"""Replay of robot bags through the mapper and the assistance, open loop.

An exported closed-loop run replays, on its recorded hand force and clutch, to the loop's
felt force in every row (to the float32 echoes' rounding); a bag written outside the
project (rosbags' own writer, RosAria names, PointCloud2 sonar, no force topic) replays on
cmd_vel, epoch-stamped too; bad bags (stamps or bag times that go back) exit 2 naming them.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags")

from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from mpcteleop.avoidance.registry import make_assist
from mpcteleop.cli import main
from mpcteleop.config import params_from_mapping, preset
from mpcteleop.ros.bag_reader import CLUTCH_TOPIC
from mpcteleop.ros.replay import ReplayOptions, replay_bag
from mpcteleop.ros.topics import stamp_origin_ns
from mpcteleop.ros.trace_export import export_trace, pose_stride
from mpcteleop.sim.trace import Trace
from mpcteleop.teleop import felt_force_of_command

WALL_X = 2.2  # the wall of the third-party bag [m]


@pytest.fixture(scope="module")
def careless_wall(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> Trace:
    """10 s of the careless operator at the wall (default preset, seed 1): it pushes into
    the wall, is held off by the assistance (felt force up to 0.49 N) and takes the clutch
    from 3.63 s on (112 of the 1000 poses)."""
    from mpcteleop.sim.session import RunSpec, simulate

    spec = RunSpec(
        scenario="wall", assist=request.param, operator="careless", duration_s=10.0, seed=1
    )
    return simulate(spec, preset("default"))


# The bag carries echoes as float32 (Point32) in base_link and the heading as a quaternion:
# the replay's echoes differ from the loop's by about 3e-8 m, its poses by about 2e-16. The
# SQP stops at its tolerances, so the solves that see them differ by up to 4e-7 m/s in c_d
# from 8.18 s on (the first difference of this run), 3.0e-6 N in the felt force (measured:
# 3.0e-6 mpc-lines, 2.5e-6 mpc-points); every other input is the loop's to the bit.
FELT_TOL_N = 1e-5
C_D_TOL = 1e-4  # [m/s, rad/s]; measured 3.0e-5 rad/s (the turn: a_theta = 10 a)


@pytest.mark.parametrize("careless_wall", ["mpc-lines", "mpc-points"], indirect=True)
def test_exported_run_replays_every_felt_force_of_the_closed_loop(
    careless_wall: Trace, tmp_path: Path
) -> None:
    trace = careless_wall
    params = params_from_mapping(trace.manifest["params"])
    bag = tmp_path / "run"
    # As `mpcteleop export` writes it: stamps from the epoch origin, the clutch on its topic.
    export_trace(trace, bag, "rosbag2-mcap", stamp_origin="epoch")
    out = tmp_path / "replay"
    out.mkdir()
    name = str(trace.manifest["assist"])
    summary = replay_bag(
        bag, out, params, make_assist(name, params), ReplayOptions(), preset="default"
    )
    # The recorded hand force, by default, and the manifest says so.
    assert summary["force"] == {"topic": "/haptic/operator_wrench", "source": "recorded"}
    assert summary["topics"]["clutch"] == CLUTCH_TOPIC

    felt = np.loadtxt(out / "felt.csv", delimiter=",", skiprows=1)
    n_ticks = len(trace["t"])
    ticks = np.arange(0, n_ticks, pose_stride(trace.dt_s))
    # Every pose, on the loop's own tick: t_s is the time since the first message.
    assert len(felt) == len(ticks) and felt[-1, 0] > 9.9
    np.testing.assert_array_equal(np.rint(felt[:, 0] / trace.dt_s), ticks)
    # stamp_ns: the bag's own stamps, integers past float64's 2^53 under the epoch origin.
    stamps = np.loadtxt(out / "felt.csv", delimiter=",", skiprows=1, usecols=1, dtype=np.int64)
    origin = stamp_origin_ns("epoch", int(trace.manifest["seed"]))
    np.testing.assert_array_equal(stamps - origin, np.rint(trace["t"][ticks] * 1e9))
    np.testing.assert_array_equal(felt[:, 8].astype(bool), trace["clutch"][ticks])
    f_c, held = trace["f_c"][ticks], trace["clutch"][ticks]
    assert np.abs(f_c).max() > 0.4 and held.sum() > 50
    # While indexing the command held is not zero: felt, it would be a 4.4 N push.
    theta = trace["x_s"][ticks, 2]
    unfelt = [
        felt_force_of_command(params.teleop, th, c)
        for th, c in zip(theta[held], felt[held, 2:5], strict=True)
    ]
    assert np.abs(unfelt).max() > 4.0
    # Every row, the clutch's included (nothing felt while indexing, as in the loop).
    np.testing.assert_allclose(felt[:, 5:8], f_c, rtol=0, atol=FELT_TOL_N)
    np.testing.assert_allclose(felt[:, 2:5], trace["c_d"][ticks], rtol=0, atol=C_D_TOL)
    # Until the first solve that sees a float32 echo differently, bit for bit.
    early = felt[:, 0] < 8.0
    np.testing.assert_array_equal(felt[early, 5:8], f_c[early])


@pytest.mark.parametrize("fmt", ["rosbag2-mcap", "ros1"])
def test_exported_run_replays_to_the_closed_loop(
    corridor_run: Path, tmp_path: Path, fmt: str
) -> None:
    trace = Trace.load(corridor_run)
    params = params_from_mapping(trace.manifest["params"])
    bag = tmp_path / ("run.bag" if fmt == "ros1" else "run")
    export_trace(trace, bag, fmt)
    out = tmp_path / "replay"
    out.mkdir()
    summary = replay_bag(
        bag, out, params, make_assist("mpc-lines", params), ReplayOptions(), preset="default"
    )
    assert summary["solves"] == len(trace["mpc_t"])
    assert summary["force"]["source"] == "recorded"

    segments = json.loads((out / "segments.json").read_text())
    final = np.asarray(segments["final"], dtype=float).reshape(-1, 4)
    assert len(trace["segments"]) >= 4
    # Echoes cross the bag as float32 (Point32): segments agree to that precision.
    np.testing.assert_allclose(final, trace["segments"], atol=1e-6)
    # Sense before avoid: a sweep reaches the model before the solve of its own tick.
    changed_at = [c["t_s"] for c in segments["changes"]]
    np.testing.assert_allclose(changed_at, trace["sonar_t"], atol=1e-9)
    from rosbags.highlevel import AnyReader

    with AnyReader([out / ("replay.bag" if fmt == "ros1" else "bag")]) as reader:
        conns = [c for c in reader.connections if c.topic == "/mpc/status"]
        active = [
            int(next(kv.value for kv in reader.deserialize(raw, c.msgtype).status[0].values
                     if kv.key == "active_constraints"))
            for c, _, raw in reader.messages(connections=conns)
        ]  # fmt: skip
    # The same obstacle model at every solve: the same constraints survive the culling.
    np.testing.assert_array_equal(active, trace["mpc_active_constraints"])

    felt = np.loadtxt(out / "felt.csv", delimiter=",", skiprows=1)
    ticks = np.rint(felt[:, 0] / trace.dt_s).astype(int)
    # The clutch crosses the bag: the replay holds it where the loop did.
    free = ~trace["clutch"][ticks]
    np.testing.assert_array_equal(felt[:, 8].astype(bool), trace["clutch"][ticks])
    assert free.sum() > 100
    f_c = trace["f_c"][ticks]
    # The float32 echoes (FELT_TOL_N) meet two near-equal optima of a solve at 3.78 s in
    # this run: from there the two settle a solve apart (0.4 % of the rows, up to 1 % of
    # the largest felt force, 4.6 % of the largest command); every-row equality is
    # test_exported_run_replays_every_felt_force_of_the_closed_loop.
    for got, want in ((felt[free, 5:8], f_c[free]), (felt[:, 2:5], trace["c_d"][ticks])):
        err = np.abs(got - want).max(axis=1) / np.abs(want).max()
        assert np.mean(err <= 2e-3) >= 0.99
        assert err.max() <= 0.05
    stats = json.loads((out / "solves.json").read_text())
    assert sum(stats["status_counts"].values()) == len(trace["mpc_t"])
    assert (out / "replay.png").stat().st_size > 0


def _ros2() -> object:
    return get_typestore(Stores.ROS2_HUMBLE)


def _third_party_bag(
    path: Path,
    *,
    swap_pose_at: int | None = None,
    pose_type: str = "nav_msgs/msg/Odometry",
    epoch_ns: int = 0,
    swap_bag_time_at: int | None = None,
    storage: StoragePlugin = StoragePlugin.SQLITE3,
) -> Path:
    """A P3-DX driving at 0.3 m/s for 6 s toward a wall at x = 2.2 m, as a user's robot
    would record it: RosAria names, 16 sonars as a PointCloud2 in base_link (the 8 rear
    ones, and front ones without an echo, at ARIA's 5 m maximum), cmd_vel, no force.
    Stamps and bag times count from ``epoch_ns``; ``swap_pose_at`` swaps two header stamps
    of the pose, ``swap_bag_time_at`` two bag times (the messages written in order)."""
    ts = _ros2()
    T = ts.types  # type: ignore[attr-defined]
    units = preset("default").sonar.units
    rear = [(-x, y, 180.0 - h) for x, y, h in units]
    v, dt_pose, dt_sonar, duration = 0.3, 0.01, 0.2, 6.0

    def header(ns: int, frame: str):
        return T["std_msgs/msg/Header"](
            stamp=T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9),
            frame_id=frame,
        )

    fields = [
        T["sensor_msgs/msg/PointField"](name=n, offset=4 * i, datatype=7, count=1)
        for i, n in enumerate("xyz")
    ]
    with Writer(path, version=9, storage_plugin=storage) as w:
        c_pose = w.add_connection("/RosAria/pose", pose_type, typestore=ts)
        c_sonar = w.add_connection("/RosAria/sonar", "sensor_msgs/msg/PointCloud2", typestore=ts)
        c_cmd = w.add_connection("/RosAria/cmd_vel", "geometry_msgs/msg/Twist", typestore=ts)
        stamps = [epoch_ns + round(k * dt_pose * 1e9) for k in range(int(duration / dt_pose) + 1)]
        bag_times = list(stamps)
        if swap_bag_time_at is not None:
            k = swap_bag_time_at
            bag_times[k], bag_times[k + 1] = bag_times[k + 1], bag_times[k]
        if swap_pose_at is not None:
            stamps[swap_pose_at], stamps[swap_pose_at + 1] = (
                stamps[swap_pose_at + 1],
                stamps[swap_pose_at],
            )
        vec = T["geometry_msgs/msg/Vector3"]
        for k, ns in enumerate(stamps):
            bag_ns = bag_times[k]  # received in order; the header may say otherwise
            x = v * k * dt_pose
            twist = T["geometry_msgs/msg/Twist"](
                linear=vec(x=v, y=0.0, z=0.0), angular=vec(x=0.0, y=0.0, z=0.0)
            )
            if pose_type == "geometry_msgs/msg/Twist":
                w.write(c_pose, bag_ns, ts.serialize_cdr(twist, pose_type))
            else:
                pose = T["geometry_msgs/msg/Pose"](
                    position=T["geometry_msgs/msg/Point"](x=x, y=0.0, z=0.0),
                    orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                )
                cov = np.zeros(36)
                odo = T["nav_msgs/msg/Odometry"](
                    header=header(ns, "odom"), child_frame_id="base_link",
                    pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=cov),
                    twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=cov),
                )  # fmt: skip
                w.write(c_pose, bag_ns, ts.serialize_cdr(odo, pose_type))
            w.write(c_cmd, bag_ns, ts.serialize_cdr(twist, "geometry_msgs/msg/Twist"))
        for k in range(int(duration / dt_sonar) + 1):
            ns = epoch_ns + round(k * dt_sonar * 1e9)
            x = v * k * dt_sonar
            pts = []
            for ux, uy, h in [*units, *rear]:
                a = np.radians(h)
                r = (WALL_X - x - ux) / np.cos(a) if np.cos(a) > 0.3 else np.inf
                r = r if r <= 1.7 else 5.0  # ARIA reports its maximum range for no echo
                pts.append((ux + r * np.cos(a), uy + r * np.sin(a), 0.0))
            data = np.asarray(pts, dtype="<f4").tobytes()
            cloud = T["sensor_msgs/msg/PointCloud2"](
                header=header(ns, "base_link"), height=1, width=len(pts), fields=fields,
                is_bigendian=False, point_step=12, row_step=12 * len(pts),
                data=np.frombuffer(data, dtype=np.uint8), is_dense=True,
            )  # fmt: skip
            w.write(c_sonar, ns, ts.serialize_cdr(cloud, "sensor_msgs/msg/PointCloud2"))
    return path


@pytest.fixture(scope="module")
def third_party(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _third_party_bag(tmp_path_factory.mktemp("robot") / "p3dx")


def test_third_party_bag_replays_through_the_mpc(third_party: Path, tmp_path: Path) -> None:
    out = tmp_path / "replay"
    run = subprocess.run(
        [sys.executable, "-m", "mpcteleop.cli", "replay", str(third_party),
         "--assist", "mpc-lines", "--out", str(out)],
        capture_output=True, text=True, timeout=300, env=os.environ.copy(),
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert "derived from /RosAria/cmd_vel" in run.stdout  # and it says so
    summary = json.loads((out / "replay.json").read_text())
    assert "inverse of the teleoperation map" in summary["force_source"]
    # No recorded hand force in this bag: cmd_vel is the fallback, and the manifest says so.
    assert summary["force"] == {"topic": "/RosAria/cmd_vel", "source": "from cmd_vel"}
    final = np.asarray(json.loads((out / "segments.json").read_text())["final"]).reshape(-1, 4)
    # The wall is found where it is: a segment along x = 2.2 m.
    on_wall = np.all(np.abs(final[:, [0, 2]] - WALL_X) < 0.05, axis=1)
    assert on_wall.any(), final
    assert np.abs(final[on_wall][:, [1, 3]]).max() > 0.2  # longer than a point
    felt = np.loadtxt(out / "felt.csv", delimiter=",", skiprows=1)
    # Near the wall (the last second, 0.4-0.7 m from it), the operator would feel it push back.
    late = felt[:, 0] > 5.0
    assert felt[late, 5].min() < -0.05
    # Far from it, only the small free-space term along the operator's push (E14).
    early = felt[felt[:, 0] < 0.5]
    assert np.abs(early[:, 5:8]).max() < 0.05 and early[:, 5].min() >= 0.0
    # The output bag holds the recording and the replay's topics, readable by rosbags.
    from rosbags.highlevel import AnyReader

    with AnyReader([out / "bag"]) as reader:
        topics = set(reader.topics)
    assert {
        "/RosAria/pose",
        "/RosAria/sonar",
        "/mpc/status",
        "/mpc/obstacles",
        "/haptic/felt_wrench",
    } <= topics


@pytest.mark.parametrize(
    ("args", "expect"),
    [
        (["--sonar-topic", "/RosAria/nope"], "topic /RosAria/nope not found"),
        (
            ["--pose-topic", "/RosAria/cmd_vel"],
            "topic /RosAria/cmd_vel has type geometry_msgs/msg/Twist",
        ),
        (["--force-topic", "/RosAria/pose"], "topic /RosAria/pose has type nav_msgs/msg/Odometry"),
    ],
)
def test_bad_topics_exit_2_naming_them(
    third_party: Path, tmp_path: Path, capsys, args, expect
) -> None:
    assert main(["replay", str(third_party), "--out", str(tmp_path / "o"), *args]) == 2
    assert expect in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_stamps_that_go_back_exit_2(tmp_path: Path, capsys) -> None:
    bag = _third_party_bag(tmp_path / "bad", swap_pose_at=40)
    assert main(["replay", str(bag), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "/RosAria/pose: stamps go back at message 41" in err


def test_truncated_bag_exits_2_naming_the_offset(
    corridor_run: Path, tmp_path: Path, capsys
) -> None:
    bag = tmp_path / "run"
    export_trace(Trace.load(corridor_run), bag)
    storage = next(bag.glob("*.mcap"))
    size = storage.stat().st_size
    os.truncate(storage, size // 2)
    assert main(["replay", str(bag), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert f"ends at byte {size // 2}" in err and "truncated" in err
    assert main(["replay", str(tmp_path / "missing"), "--out", str(tmp_path / "o")]) == 2
    assert "no such bag" in capsys.readouterr().err


EPOCH_NS = 1_700_000_000_123_456_789  # a robot's clock: nanoseconds since 1970


def test_epoch_stamped_bag_replays_on_time_since_its_first_message(
    third_party: Path, tmp_path: Path
) -> None:
    bag = _third_party_bag(tmp_path / "epoch_bag", epoch_ns=EPOCH_NS)
    params = preset("default")
    felts = []
    for name, src in (("zero", third_party), ("epoch", bag)):
        out = tmp_path / name
        out.mkdir()
        summary = replay_bag(
            src, out, params, make_assist("mpc-lines", params), ReplayOptions(), preset="default"
        )
        felts.append(np.loadtxt(out / "felt.csv", delimiter=",", skiprows=1, dtype=object))
    assert summary["t0_ns"] == EPOCH_NS
    zero, epoch = felts
    t = epoch[:, 0].astype(float)
    # Every pose its own time, 10 ms apart from 0, and its stamp to the nanosecond.
    assert len(np.unique(t)) == len(t) == 601
    np.testing.assert_allclose(np.diff(t), 0.01, rtol=0, atol=1e-12)
    assert t[0] == 0.0 and t[-1] == 6.0
    stamps = [int(v) for v in epoch[:, 1]]
    assert stamps == [EPOCH_NS + 10_000_000 * k for k in range(601)]
    # The clock's origin changes nothing the operator would feel.
    np.testing.assert_array_equal(epoch[:, 2:].astype(float), zero[:, 2:].astype(float))
    np.testing.assert_array_equal(epoch[:, 0], zero[:, 0])


@pytest.mark.parametrize("storage", [StoragePlugin.SQLITE3, StoragePlugin.MCAP])
def test_bag_times_that_go_back_exit_2(tmp_path: Path, capsys, storage: StoragePlugin) -> None:
    bag = _third_party_bag(
        tmp_path / "bad", swap_bag_time_at=40, epoch_ns=EPOCH_NS, storage=storage
    )
    assert main(["replay", str(bag), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert str(bag) in err
    # The bag, the topic, the index as written and the two times, to the nanosecond.
    assert "/RosAria/pose: bag times go back at message 41" in err
    assert "1700000000.523456789 s after 1700000000.533456789 s" in err
    assert not (tmp_path / "o").exists()
