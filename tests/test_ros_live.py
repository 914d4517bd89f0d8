"""The live Foxglove server, probed with a client speaking the Foxglove WebSocket protocol
(``foxglove.websocket.v1``, now ``foxglove.sdk.v1``): it advertises the channels, sends
decodable messages, and listens on loopback by default; the loop shows a live view the run
as recorded."""

from __future__ import annotations

import asyncio
import base64
import json
import struct
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

pytest.importorskip("foxglove")
websockets = pytest.importorskip("websockets")
pytest.importorskip("google.protobuf")

from google.protobuf import descriptor_pb2, descriptor_pool, message_factory  # noqa: E402

from mpcteleop.config import preset  # noqa: E402
from mpcteleop.ros.live import DEFAULT_ADDRESS, LiveView, parse_address  # noqa: E402
from mpcteleop.sim.session import RunSpec, simulate  # noqa: E402
from mpcteleop.sim.snapshot import Snapshot  # noqa: E402

_SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
WALLS = np.array([[2.0, -1.0, 2.0, 1.0], [0.0, 1.0, 2.0, 1.0]])


def _frame(t: float) -> Snapshot:
    return Snapshot(
        tick=round(t * 1000), t_s=t,
        x_s=np.array([0.5, -0.25, 0.3]), xd_s=np.zeros(3), x_h=np.zeros(3),
        f_m=np.array([3.0, 0.0, 0.1]), f_c=np.array([-1.5, 0.25, 0.0]),
        c_d=np.array([-0.1, 0.0, 0.0]), clutch=False, hold=0, in_contact=False, contacts=0,
        sweep=1, sonar_range=np.array([1.4, np.nan, 1.45]),
        sonar_points=np.array([[1.9, 0.1], [np.nan, np.nan], [1.95, -0.2]]),
        solves=1, points=np.zeros((0, 2)), segments=np.array([[1.98, -0.5, 1.98, 0.5]]),
        predicted=np.array([[0.5, -0.25, 0.3], [0.6, -0.2, 0.3], [np.nan, np.nan, np.nan]]),
        status=2, solve_ms=0.3, active_constraints=4,
    )  # fmt: skip


def _decoder(channel: dict[str, Any]) -> Any:
    """A decoder for one advertised channel, built from the schema the server sent."""
    if channel["encoding"] == "json":
        return json.loads
    assert channel["encoding"] == "protobuf"
    fds = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(channel["schema"]))
    pool = descriptor_pool.DescriptorPool()
    for f in fds.file:
        pool.Add(f)
    cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(channel["schemaName"]))
    return cls.FromString


async def _probe(view: LiveView) -> tuple[dict[str, dict[str, Any]], dict[str, Any]]:
    uri = f"ws://127.0.0.1:{view.port}"
    # The Foxglove WebSocket protocol's subprotocol: 'foxglove.websocket.v1', renamed
    # 'foxglove.sdk.v1' by recent foxglove-sdk releases (which refuse the old name).
    async with websockets.connect(uri, subprotocols=_SUBPROTOCOLS, close_timeout=0.5) as ws:
        assert ws.subprotocol in _SUBPROTOCOLS
        channels: dict[int, dict[str, Any]] = {}
        while len(channels) < 9:
            op = json.loads(await asyncio.wait_for(ws.recv(), 5))
            if op["op"] == "advertise":
                channels.update({c["id"]: c for c in op["channels"]})
        subs = [{"id": i, "channelId": cid} for i, cid in enumerate(channels)]
        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
        await asyncio.sleep(0.3)  # the server registers the subscriptions
        for k in range(3):
            view.observe(_frame(float(k)))
        by_sub = {s["id"]: channels[s["channelId"]] for s in subs}
        decoded: dict[str, Any] = {}
        while len(decoded) < len(channels):
            data = await asyncio.wait_for(ws.recv(), 5)
            if isinstance(data, str):
                continue
            opcode, sub_id, _log_ns = struct.unpack_from("<BIQ", data)
            assert opcode == 1  # message data
            ch = by_sub[sub_id]
            decoded.setdefault(ch["topic"], _decoder(ch)(data[13:]))
        return {c["topic"]: c for c in channels.values()}, decoded


def test_server_advertises_and_sends_decodable_messages() -> None:
    view = LiveView(preset("default"), WALLS, port=0, pace=False)
    try:
        channels, msgs = asyncio.run(_probe(view))
    finally:
        view.close()
    assert channels["/map_walls"]["schemaName"] == "foxglove.SceneUpdate"
    assert channels["/tf"]["schemaName"] == "foxglove.FrameTransforms"
    assert channels["/RosAria/sonar"]["schemaName"] == "foxglove.PointCloud"
    tf = msgs["/tf"].transforms
    assert (tf[0].parent_frame_id, tf[0].child_frame_id) == ("odom", "base_link")
    assert (tf[0].translation.x, tf[0].translation.y) == pytest.approx((0.5, -0.25))
    assert [t.child_frame_id for t in tf if t.parent_frame_id == "base_link"] == [
        f"sonar_{i}" for i in range(8)
    ]
    walls = msgs["/map_walls"].entities[0].lines[0].points
    np.testing.assert_allclose([(p.x, p.y) for p in walls], WALLS.reshape(-1, 2))
    cloud = msgs["/RosAria/sonar"]
    xyz = np.frombuffer(cloud.data, dtype="<f4").reshape(-1, 3)
    np.testing.assert_allclose(xyz[:, :2], [[1.9, 0.1], [1.95, -0.2]], rtol=1e-6)  # NaN dropped
    plan = msgs["/mpc/predicted_path"].entities[0].lines[0].points
    np.testing.assert_allclose([(p.x, p.y) for p in plan], [(0.5, -0.25), (0.6, -0.2)])
    # The wrenches as geometry_msgs/WrenchStamped lays them out: stamped, in odom.
    assert channels["/haptic/felt_wrench"]["schemaName"] == "mpcteleop.WrenchStamped"
    felt = msgs["/haptic/felt_wrench"]
    assert felt["header"]["frame_id"] == "odom"
    assert felt["header"]["stamp"] == msgs["/mpc/status"]["timestamp"]
    force, torque = felt["wrench"]["force"], felt["wrench"]["torque"]
    assert (force["x"], force["y"], torque["z"]) == pytest.approx((-1.5, 0.25, 0.0))
    hand = msgs["/haptic/operator_wrench"]["wrench"]
    assert (hand["force"]["x"], hand["torque"]["z"], hand["force"]["z"]) == (3.0, 0.1, 0.0)
    # The status the bag's DiagnosticArray holds: name, level, message, solve time, constraints.
    status = msgs["/mpc/status"]
    assert (status["name"], status["level"], status["message"]) == ("mpc", 1, "soft")
    assert (status["status"], status["solve_ms"], status["active_constraints"]) == (2, 0.3, 4)
    assert status["c_d"] == pytest.approx([-0.1, 0.0, 0.0])
    to_odom = [t for t in tf if t.child_frame_id == "odom"]
    assert len(to_odom) == 1 and to_odom[0].parent_frame_id == "map"
    assert msgs["/robot/footprint"].entities[0].frame_id == "base_link"


def test_binds_loopback_by_default() -> None:
    assert parse_address(DEFAULT_ADDRESS) == ("127.0.0.1", 8765)
    assert parse_address(":0") == ("127.0.0.1", 0)
    view = LiveView(preset("default"), WALLS, port=0, pace=False)
    try:
        assert view.host == "127.0.0.1"
        tcp = Path("/proc/net/tcp")
        if not tcp.is_file():
            pytest.skip("no /proc/net/tcp to read the listening address from")
        listening = [
            line.split()[1] for line in tcp.read_text().splitlines()[1:] if line.split()[3] == "0A"
        ]
        assert f"0100007F:{view.port:04X}" in listening  # 127.0.0.1, not 0.0.0.0
    finally:
        view.close()


def test_loop_shows_the_observer_the_recorded_ticks() -> None:
    frames: list[Snapshot] = []
    spec = RunSpec(scenario="corridor", assist="mpc-lines", duration_s=0.5, seed=1)
    trace = simulate(spec, preset("default"), observer=frames.append)
    assert len(frames) == 25  # after every 20th tick of 500
    dt = trace.dt_s
    for k, frame in enumerate(frames):
        n = 20 * k  # the snapshot after tick n: its forces, and the pose tick n + 1 starts at
        assert frame.tick == n + 1 and frame.t_s == pytest.approx(trace["t"][n] + dt)
        for key in ("f_m", "f_c", "c_d"):
            np.testing.assert_array_equal(getattr(frame, key), trace[key][n])
        np.testing.assert_array_equal(frame.x_s, trace["x_s"][n + 1])
        last = frame.solves - 1  # the step the live status shows, as the bag records it
        assert frame.status == trace["mpc_status"][last]
        assert frame.active_constraints == trace["mpc_active_constraints"][last]
    assert max(f.active_constraints for f in frames) > 0
    last_sweep = frames[-1].sweep - 1
    np.testing.assert_array_equal(frames[-1].sonar_points, trace["sonar_points"][last_sweep])


def test_simulate_serves_foxglove_and_writes_the_bag(tmp_path: Path) -> None:
    """One subprocess for both ``simulate`` options (each start costs seconds)."""
    from rosbags.highlevel import AnyReader

    run = subprocess.run(
        [sys.executable, "-m", "mpcteleop.cli", "simulate", "--scenario", "wall", "--duration",
         "0.5", "--out", str(tmp_path / "run"), "--foxglove", "127.0.0.1:0",
         "--bag", str(tmp_path / "bag"), "--quiet"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert "serving the run to Foxglove at ws://127.0.0.1:" in run.stderr
    with AnyReader([tmp_path / "bag"]) as reader:
        assert reader.start_time == 1_704_067_200 * 10**9  # epoch by default: 2024, seed 0
        assert reader.topics["/haptic/operator_wrench"].msgcount == 500
        assert reader.topics["/RosAria/pose"].msgcount == 50
    meta = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())
    manifest = json.loads(meta["rosbag2_bagfile_information"]["custom_data"]["mpcteleop.manifest"])
    assert manifest["preset"] == "default" and manifest["scenario"] == "wall"
