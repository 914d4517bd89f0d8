"""A run served live to Foxglove through ``foxglove-sdk`` (the Foxglove WebSocket protocol).

:class:`LiveView` starts a server (127.0.0.1:8765 by default: loopback, so a run is not
visible to the network unless asked) and publishes, on the exported bag's topic names,
schemas Foxglove draws natively: ``/tf`` (FrameTransforms: map -> odom -> base_link ->
sonar_N), ``/RosAria/sonar`` (PointCloud of the latest sweep, in odom), ``/map_walls``,
``/robot/footprint``, ``/mpc/predicted_path`` and ``/mpc/obstacles`` (SceneUpdate). What
Foxglove has no schema for goes out as JSON with a JSON schema, laid out as the bag's ROS
message: ``/haptic/operator_wrench`` and ``/haptic/felt_wrench`` as
``geometry_msgs/WrenchStamped`` (header with stamp and frame ``odom``; force [N], torque
[N m]), ``/mpc/status`` with the fields of the bag's DiagnosticStatus (name, level,
message, status, solve time, active constraints; :mod:`.status`) and the command ``c_d``.

Use :meth:`LiveView.observe` as the loop's ``observer`` (it reads the simulation's
:class:`~mpcteleop.sim.snapshot.Snapshot`). Stamps are the wall clock at the
start plus the simulated time, and the run is paced to real time (the loop is faster), so
the view moves as the robot would; the walls and static transforms are sent again every
second, for a client that connects late.
"""

from __future__ import annotations

import math
import time

import foxglove
import numpy as np
from foxglove import channels as ch
from foxglove import messages as fm

from ..errors import ConfigError
from ..geometry import FloatArray, split_point_rows
from ..params import SystemParams
from ..sim.snapshot import Snapshot
from ..sonar import transducer_poses
from .status import STATUS_NAME, status_level, status_message
from .topics import BASE_FRAME, MAP_FRAME, ODOM_FRAME, sonar_frame

__all__ = ["DEFAULT_ADDRESS", "LiveView", "parse_address"]

DEFAULT_ADDRESS = "127.0.0.1:8765"
_STATIC_EVERY_S = 1.0

_NUMBER = {"type": "number"}
_INTEGER = {"type": "integer"}
_TIME = {"type": "object", "properties": {"sec": _INTEGER, "nsec": _INTEGER}}
_XYZ = {"type": "object", "properties": {k: {"type": ["number", "null"]} for k in "xyz"}}
# geometry_msgs/WrenchStamped's layout; times as Foxglove's JSON has them (sec, nsec).
WRENCH_SCHEMA = {
    "title": "mpcteleop.WrenchStamped",
    "type": "object",
    "properties": {
        "header": {
            "type": "object",
            "properties": {"stamp": _TIME, "frame_id": {"type": "string"}},
        },
        "wrench": {"type": "object", "properties": {"force": _XYZ, "torque": _XYZ}},
    },
}
STATUS_SCHEMA = {
    "title": "mpcteleop.Status",
    "type": "object",
    "properties": {
        "timestamp": _TIME,
        "t_s": _NUMBER,
        "name": {"type": "string"},
        "level": {"type": "integer", "description": "0 OK, 1 WARN (the fallback acted), 2 ERROR"},
        "message": {"type": "string", "description": "the status's name"},
        "status": _INTEGER,
        "solve_ms": {"type": ["number", "null"], "description": "the solve's wall time [ms]"},
        "active_constraints": _INTEGER,
        "solves": _INTEGER,
        "monitor_share": {"type": ["number", "null"]},
        "c_d": {"type": "array", "items": {"type": ["number", "null"]}},
    },
}


def parse_address(text: str) -> tuple[str, int]:
    """``HOST:PORT`` (or ``:PORT``, or ``HOST``) as (host, port); port 0 picks a free one."""
    host, sep, port_text = text.rpartition(":")
    if not sep:
        host, port_text = text, "8765"
    try:
        port = int(port_text)
    except ValueError:
        raise ConfigError(f"--foxglove {text!r}: the port must be an integer") from None
    if not 0 <= port <= 65535:
        raise ConfigError(f"--foxglove {text!r}: the port must be in [0, 65535]")
    return host or "127.0.0.1", port


def _time(ns: int) -> fm.Timestamp:
    return fm.Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


def _json_time(ns: int) -> dict[str, int]:
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _number(v: float) -> float | None:
    """A JSON number (no NaN in JSON: a value that is not finite goes out as null)."""
    f = float(v)
    return f if math.isfinite(f) else None


def wrench_json(ns: int, frame: str, f: FloatArray) -> dict[str, object]:
    """A task-space force (f_x [N], f_y [N], tau_z [N m]) as a WrenchStamped-like dict."""
    fx, fy, tz = (_number(v) for v in np.asarray(f, dtype=float)[:3])
    return {
        "header": {"stamp": _json_time(ns), "frame_id": frame},
        "wrench": {"force": {"x": fx, "y": fy, "z": 0.0}, "torque": {"x": 0.0, "y": 0.0, "z": tz}},
    }


def status_json(ns: int, frame: Snapshot) -> dict[str, object]:
    """The last assistance step of ``frame`` as the bag's ``/mpc/status`` holds it."""
    status = int(frame.status)
    return {
        "timestamp": _json_time(ns),
        "t_s": float(frame.t_s),
        "name": STATUS_NAME,
        "level": status_level(status),
        "message": status_message(status),
        "status": status,
        "solve_ms": _number(frame.solve_ms),
        "active_constraints": int(frame.active_constraints),
        "solves": int(frame.solves),
        "monitor_share": _number(frame.monitor),
        "c_d": [_number(v) for v in frame.c_d],
    }


def _yaw(theta: float) -> fm.Quaternion:
    return fm.Quaternion(x=0.0, y=0.0, z=math.sin(theta / 2), w=math.cos(theta / 2))


def _pose(x: float, y: float, theta: float) -> fm.Pose:
    return fm.Pose(position=fm.Vector3(x=x, y=y, z=0.0), orientation=_yaw(theta))


def _lines(
    ends: FloatArray, kind: fm.LinePrimitiveLineType, rgba: tuple[float, ...], width: float
) -> fm.LinePrimitive:
    pts = [fm.Point3(x=float(x), y=float(y), z=0.0) for x, y in np.asarray(ends).reshape(-1, 2)]
    return fm.LinePrimitive(
        type=kind,
        pose=_pose(0.0, 0.0, 0.0),
        thickness=width,
        points=pts,
        color=_color(rgba),
    )


def _color(rgba: tuple[float, ...]) -> fm.Color:
    r, g, b, a = rgba
    return fm.Color(r=r, g=g, b=b, a=a)


def _cloud(ns: int, frame: str, xy: FloatArray) -> fm.PointCloud:
    """Echoes (P, 2) as a float32 x, y, z cloud (no-echo rows dropped)."""
    pts = np.asarray(xy, dtype=float).reshape(-1, 2)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    xyz = np.zeros((pts.shape[0], 3), dtype="<f4")
    xyz[:, :2] = pts
    f32 = fm.PackedElementFieldNumericType.Float32
    fields = [fm.PackedElementField(name=n, offset=4 * i, type=f32) for i, n in enumerate("xyz")]
    return fm.PointCloud(
        timestamp=_time(ns), frame_id=frame, pose=_pose(0.0, 0.0, 0.0), point_stride=12,
        fields=fields, data=xyz.tobytes(),
    )  # fmt: skip


def _model(ns: int, frame: Snapshot) -> fm.SceneEntity:
    """The obstacle model: segments as a line list, points as small spheres (same id each
    time, so each update replaces the last: no stale obstacles stay on screen)."""
    line_list = fm.LinePrimitiveLineType.LineList
    echoes, segments = split_point_rows(frame.segments)  # zero-length: points (E10)
    lines = [_lines(segments, line_list, (0.0, 0.8, 0.2, 1.0), 0.04)]
    size = fm.Vector3(x=0.05, y=0.05, z=0.05)
    orange = fm.Color(r=1.0, g=0.5, b=0.0, a=1.0)
    spheres = [
        fm.SpherePrimitive(pose=_pose(float(x), float(y), 0.0), size=size, color=orange)
        for x, y in np.vstack([np.asarray(frame.points).reshape(-1, 2), echoes])
    ]
    return fm.SceneEntity(
        timestamp=_time(ns), frame_id=ODOM_FRAME, id="model", lines=lines, spheres=spheres
    )


class LiveView:
    """A Foxglove server showing one run; :meth:`close` stops it.

    Parameters
    ----------
    params : the run's parameters (sonar poses, footprint radius)
    walls : (W, 4) the world's walls [m]
    host, port : where to listen (port 0: a free port, see :attr:`port`)
    pace : sleep so that simulated time runs no faster than the wall clock
    """

    def __init__(
        self, params: SystemParams, walls: FloatArray, host: str = "127.0.0.1", port: int = 8765,
        pace: bool = True,
    ) -> None:  # fmt: skip
        self._ctx = foxglove.Context()  # its own channels, not the process-wide default
        try:
            self.server = foxglove.start_server(
                name="mpcteleop", host=host, port=port, context=self._ctx
            )
        except Exception as exc:  # the SDK reports a taken port or a bad host as one kind
            raise ConfigError(f"--foxglove {host}:{port}: cannot serve there: {exc}") from None
        self.host = host
        self.port = int(self.server.port)
        self._pace = pace
        self._walls = np.asarray(walls, dtype=float).reshape(-1, 4)
        self._units = transducer_poses(params.sonar.units)
        self._radius = params.robot.radius_m
        self._start_ns = time.time_ns()
        self._wall0 = time.perf_counter()
        self._last_static = -math.inf
        c = self._ctx
        self.tf = ch.FrameTransformsChannel("/tf", context=c)
        self.sonar = ch.PointCloudChannel("/RosAria/sonar", context=c)
        self.walls = ch.SceneUpdateChannel("/map_walls", context=c)
        self.footprint = ch.SceneUpdateChannel("/robot/footprint", context=c)
        self.path = ch.SceneUpdateChannel("/mpc/predicted_path", context=c)
        self.obstacles = ch.SceneUpdateChannel("/mpc/obstacles", context=c)
        self.f_m = foxglove.Channel("/haptic/operator_wrench", schema=WRENCH_SCHEMA, context=c)
        self.f_c = foxglove.Channel("/haptic/felt_wrench", schema=WRENCH_SCHEMA, context=c)
        self.status = foxglove.Channel("/mpc/status", schema=STATUS_SCHEMA, context=c)

    def show_world(self, walls: FloatArray) -> None:
        """A new run in another world (the cockpit's reset or switch): new walls, and stamps
        from now, so the view's clock never goes back."""
        self._walls = np.asarray(walls, dtype=float).reshape(-1, 4)
        self._start_ns = time.time_ns()
        self._wall0 = time.perf_counter()
        self._last_static = -math.inf

    @property
    def address(self) -> str:
        """``HOST:PORT`` the Foxglove server listens on (the bound port, also for port 0)."""
        return f"{self.host}:{self.port}"

    def _static(self, ns: int) -> None:
        line_list = fm.LinePrimitiveLineType.LineList
        walls = fm.SceneEntity(
            timestamp=_time(ns), frame_id=ODOM_FRAME, id="walls",
            lines=[_lines(self._walls, line_list, (0.2, 0.2, 0.2, 1.0), 0.03)],
        )  # fmt: skip
        self.walls.log(fm.SceneUpdate(entities=[walls]), log_time=ns)
        body = fm.CylinderPrimitive(
            pose=_pose(0.0, 0.0, 0.0),
            size=fm.Vector3(x=2 * self._radius, y=2 * self._radius, z=0.2),
            bottom_scale=1.0, top_scale=1.0, color=fm.Color(r=0.2, g=0.4, b=1.0, a=0.5),
        )  # fmt: skip
        robot = fm.SceneEntity(
            timestamp=_time(ns), frame_id=BASE_FRAME, id="footprint", cylinders=[body]
        )
        self.footprint.log(fm.SceneUpdate(entities=[robot]), log_time=ns)

    def _transform(self, ns: int, parent: str, child: str, pose: FloatArray) -> fm.FrameTransform:
        x, y, th = (float(v) for v in pose[:3])
        return fm.FrameTransform(
            timestamp=_time(ns), parent_frame_id=parent, child_frame_id=child,
            translation=fm.Vector3(x=x, y=y, z=0.0), rotation=_yaw(th),
        )  # fmt: skip

    def observe(self, frame: Snapshot) -> None:
        """Publish one frame of the run (the loop's ``observer`` callback)."""
        t = float(frame.t_s)
        if self._pace:
            ahead = t - (time.perf_counter() - self._wall0)
            if ahead > 0:
                time.sleep(ahead)
        ns = self._start_ns + round(t * 1e9)
        if t - self._last_static >= _STATIC_EVERY_S:
            self._static(ns)
            self._last_static = t
        x_s = np.asarray(frame.x_s, dtype=float)
        tfs = [self._transform(ns, ODOM_FRAME, BASE_FRAME, x_s)]
        tfs += [
            self._transform(ns, BASE_FRAME, sonar_frame(i), u) for i, u in enumerate(self._units)
        ]
        tfs.append(self._transform(ns, MAP_FRAME, ODOM_FRAME, np.zeros(3)))  # identity
        self.tf.log(fm.FrameTransforms(transforms=tfs), log_time=ns)
        if frame.sweep > 0:
            self.sonar.log(_cloud(ns, ODOM_FRAME, frame.sonar_points), log_time=ns)
        strip = fm.LinePrimitiveLineType.LineStrip
        plan = frame.predicted[np.all(np.isfinite(frame.predicted), axis=1)]
        if frame.solves > 0 and len(plan):
            entity = fm.SceneEntity(
                timestamp=_time(ns), frame_id=ODOM_FRAME, id="plan",
                lines=[_lines(np.asarray(plan)[:, :2], strip, (1.0, 0.3, 0.8, 1.0), 0.03)],
            )  # fmt: skip
            self.path.log(fm.SceneUpdate(entities=[entity]), log_time=ns)
        self.obstacles.log(fm.SceneUpdate(entities=[_model(ns, frame)]), log_time=ns)
        self.f_m.log(wrench_json(ns, ODOM_FRAME, frame.f_m), log_time=ns)
        self.f_c.log(wrench_json(ns, ODOM_FRAME, frame.f_c), log_time=ns)
        self.status.log(status_json(ns, frame), log_time=ns)

    def close(self) -> None:
        """Stop the server."""
        self.server.stop()
