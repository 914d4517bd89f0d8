"""``mpcteleop node`` and ``mpcteleop robot-sim`` over ROS 1, end to end on loopback.

A private rosmaster on a free port, the simulated P3-DX in the ``wall`` scenario (a wall
3 m ahead) and the node run as subprocesses; the operator is ``rostopic pub`` and every
result is read with ``rostopic echo`` (Debian's tools, not the project's).
"""

from __future__ import annotations

import math
import re
import shutil
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from node_procs import Procs, free_port, procs

ROSTOPIC = ["/usr/bin/python3", "/usr/bin/rostopic"]
pytestmark = pytest.mark.skipif(
    shutil.which("rosmaster") is None or not Path(ROSTOPIC[1]).exists(),
    reason="ROS 1 (Debian's python3-rospy, python3-rosmaster, python3-rostopic) not installed",
)


@pytest.fixture(scope="module")
def ros(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Procs]:
    logs = tmp_path_factory.mktemp("ros1")
    port = free_port()
    env = {"ROS_MASTER_URI": f"http://127.0.0.1:{port}", "ROS_HOSTNAME": "127.0.0.1",
           "ROS_LOG_DIR": str(logs), "ROS_HOME": str(logs)}  # fmt: skip
    with procs(env, logs) as group:
        group.start("master", ["rosmaster", "--core", "-p", str(port)])
        time.sleep(1.5)
        group.mpcteleop(
            "sim", ["robot-sim", "--transport", "ros1", "--scenario", "wall", "--duration", "300"]
        )
        group.mpcteleop(
            "node", ["node", "--transport", "ros1", "--assist", "mpc-lines", "--duration", "300"]
        )
        group.wait_for("node", "ready after", 300)
        group.wait_for("sim", "robot-sim: wall", 60)
        time.sleep(2.0)
        yield group


def _echo(group: Procs, topic: str, seconds: float) -> list[dict[str, float]]:
    """Messages on ``topic`` for ``seconds``, as ``rostopic echo -p`` rows (field: value)."""
    try:
        out = subprocess.run(
            [*ROSTOPIC, "echo", "-p", topic], env=group.env, capture_output=True, text=True,
            timeout=seconds,
        ).stdout  # fmt: skip
    except subprocess.TimeoutExpired as exc:
        out = exc.stdout.decode() if isinstance(exc.stdout, bytes) else (exc.stdout or "")
    lines = [ln for ln in out.splitlines() if ln.strip()]
    if not lines:
        return []
    head = lines[0].lstrip("%").split(",")
    rows = []
    for ln in lines[1:]:
        cells = ln.split(",")
        if len(cells) != len(head):
            continue
        row = {}
        for k, v in zip(head, cells, strict=True):
            try:
                row[k] = float(v)
            except ValueError:
                row[k] = math.nan
        rows.append(row)
    return rows


def _recording(group: Procs, name: str, topic: str) -> subprocess.Popen[bytes]:
    """``rostopic echo -p topic`` into the log ``name`` (read by :func:`_rows`)."""
    return group.start(name, [*ROSTOPIC, "echo", "-p", topic])


def _rows(group: Procs, name: str) -> list[dict[str, float]]:
    lines = [ln for ln in group.log(name).splitlines() if ln.strip()]
    head = lines[0].lstrip("%").split(",") if lines else []
    rows = []
    for ln in lines[1:]:
        cells = ln.split(",")
        if len(cells) == len(head):
            rows.append({k: _number(v) for k, v in zip(head, cells, strict=True)})
    return rows


def _number(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        return math.nan


def _operator(group: Procs, name: str, v: float, w: float) -> subprocess.Popen[bytes]:
    msg = f"{{linear: {{x: {v}}}, angular: {{z: {w}}}}}"
    return group.start(
        name, [*ROSTOPIC, "pub", "-r", "20", "cmd_vel_teleop", "geometry_msgs/Twist", msg]
    )


def _stop(p: subprocess.Popen[bytes]) -> float:
    p.terminate()
    p.wait(timeout=5)
    return time.time()


def _yaw(row: dict[str, float]) -> float:
    z, w = row["field.pose.pose.orientation.z"], row["field.pose.pose.orientation.w"]
    return 2.0 * math.atan2(z, w)


def test_the_node_drives_the_robot_safely(ros: Procs) -> None:
    group = ros
    # 1. straight at the wall at 0.5 m/s: stopped short, no contact, a push on the hand
    op = _operator(group, "op1", 0.5, 0.0)
    felt_rec = _recording(group, "felt1", "/haptic/felt_wrench")
    for _ in range(15):  # until the robot is held (at most 30 s)
        poses = _echo(group, "/RosAria/pose", 2.0)
        xs = [r["field.pose.pose.position.x"] for r in poses]
        if xs and xs[-1] > 1.0 and max(xs) - min(xs) < 0.05:
            break
    _stop(op)
    _stop(felt_rec)
    x = xs[-1]
    assert 1.0 < x < 3.0 - 0.25 and max(xs) - min(xs) < 0.05, xs  # held short of the wall
    assert min(r["field.wrench.force.x"] for r in _rows(group, "felt1")) < -1.0  # pushed [N]

    # 2. a turn there: the robot turns away
    yaw0 = _yaw(poses[-1])
    op = _operator(group, "op2", 0.0, 0.8)
    time.sleep(3.0)
    poses = _echo(group, "/RosAria/pose", 1.0)
    _stop(op)
    assert abs(math.remainder(_yaw(poses[-1]) - yaw0, 2 * math.pi)) > math.radians(60)

    # 3. a silent operator: cmd_vel is zero within 0.3 s of the last message
    rec = _recording(group, "cmd3", "/RosAria/cmd_vel")
    # A turn in place: no guard limits it, wherever the turn of phase 2 left the robot facing
    # (forward, it may face the wall again and be held, which would hide the stop).
    op = _operator(group, "op3", 0.0, 0.6)
    time.sleep(2.5)
    t_last = _stop(op)
    time.sleep(1.5)
    _stop(rec)
    cmds = _rows(group, "cmd3")
    late = [r for r in cmds if r["time"] * 1e-9 > t_last + 0.3]
    early = [r for r in cmds if r["time"] * 1e-9 < t_last + 0.2]
    assert late and all(r["field.linear.x"] == 0.0 and r["field.angular.z"] == 0.0 for r in late)
    assert early and max(r["field.angular.z"] for r in early) > 0.1  # it was turning until then

    # 4. NaN and out-of-range messages: rejected, counted, the node runs on
    for body in ("{linear: {x: .nan}}", "{linear: {x: 1000000.0}}"):
        subprocess.run([*ROSTOPIC, "pub", "-1", "cmd_vel_teleop", "geometry_msgs/Twist", body],
                       env=group.env, capture_output=True, timeout=30)  # fmt: skip
    diag = subprocess.run([*ROSTOPIC, "echo", "-n", "2", "/diagnostics"], env=group.env,
                          capture_output=True, text=True, timeout=30).stdout  # fmt: skip
    counts = [int(n) for n in re.findall(r'operator twist\\*": (\d+)', diag)]
    assert counts and counts[-1] >= 2, diag
    node = next(p for name, p, _ in group.procs if name == "node")
    assert node.poll() is None

    # 5. the sonar falls silent: no translation, turning stays free
    subprocess.run([*ROSTOPIC, "pub", "-1", "/robot_sim/sonar_enabled", "std_msgs/Bool", "false"],
                   env=group.env, capture_output=True, timeout=30)  # fmt: skip
    time.sleep(1.0)  # beyond 3 sonar periods (0.6 s)
    rec = _recording(group, "cmd5", "/RosAria/cmd_vel")
    op = _operator(group, "op5", 0.3, 0.5)
    time.sleep(2.5)
    _stop(op)
    _stop(rec)
    cmds = [r for r in _rows(group, "cmd5") if r["field.angular.z"] != 0.0]  # the operator's
    assert cmds and all(r["field.linear.x"] <= 0.0 for r in cmds)
    assert max(r["field.angular.z"] for r in cmds) > 0.3
    assert "Traceback" not in group.log("node")
    try:  # the contact topic is latched: a message on it is a contact
        contact = subprocess.run(
            [*ROSTOPIC, "echo", "-n", "1", "/robot_sim/contact"], env=group.env,
            capture_output=True, text=True, timeout=5,
        ).stdout  # fmt: skip
    except subprocess.TimeoutExpired:
        contact = ""
    assert "contacts" not in contact, contact
