"""A run's trace as RosAria topics: the messages of :data:`~.topics.TOPICS`, in time order.

Rates (ticks are ``params.sim.tick_s``): pose, ``/tf``, ``cmd_vel``, felt force and handle
pose at :data:`~.topics.POSE_RATE_HZ`; the hand force every tick; sonar (one
``PointCloud`` and one ``PointCloud2`` in ``base_link`` with one point per transducer in the
robot file's order, NaN for no echo, and one ``Range`` per transducer) per sweep; path and
status per solve, the obstacles: at the first solve and then at each solve that sees a
new sweep (the model changes only then); ``/tf_static`` (``map -> odom``, identity, and
``base_link -> sonar_N``), ``/map_walls`` and ``/map`` (the walls as an OccupancyGrid,
:mod:`.occupancy`) once at the first stamp.

Stamps (headers and bag times alike) are the trace's time plus an origin
(:func:`~.topics.stamp_origin_ns`): under ``epoch`` a fixed date from the run's seed, under
``zero`` none; the bag's manifest records it (``stamp_origin``, ``stamp_origin_ns``).
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Iterable, Iterator, Mapping
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from ..avoidance.registry import make_assist
from ..config import params_from_mapping
from ..errors import FormatError
from ..geometry import split_point_rows
from ..outputs import json_text
from ..params import SystemParams
from ..sim.trace import Trace
from ..sonar import transducer_poses
from .bag_writer import BagFormat, BagSink, open_bag
from .forked_stream import forked_stream
from .frames import to_base
from .messages import Messages, Msg
from .obstacle_timeline import model_timeline
from .occupancy import rasterise_walls
from .status import STATUS_NAME, status_level, status_message, status_values
from .topics import (
    BASE_FRAME,
    HANDLE_FRAME,
    MAP_FRAME,
    ODOM_FRAME,
    POSE_RATE_HZ,
    RANGE_TYPE,
    TOPICS,
    StampOrigin,
    range_topic,
    sonar_frame,
    stamp_origin_ns,
)

__all__ = [
    "ObstacleMarkers",
    "export_trace",
    "occupancy_map",
    "status_diagnostics",
    "trace_messages",
    "wall_markers",
]

Item = tuple[int, str, Msg]  # (stamp [ns], topic, message)
Record = tuple[int, str, bytes | memoryview]  # (stamp [ns], topic, serialised message)


def _ns(t: np.ndarray, origin: int = 0) -> np.ndarray:
    """Stamps [ns] of trace times ``t`` [s] after the stamp ``origin`` [ns] (added as an
    integer: an epoch in float seconds would keep only ~0.2 us)."""
    ns: np.ndarray = np.rint(np.asarray(t, dtype=float) * 1e9).astype(np.int64) + origin
    return ns


def trace_params(trace: Trace, source: object = "trace") -> SystemParams:
    """The resolved parameters of the run (from its manifest)."""
    try:
        return params_from_mapping(trace.manifest["params"])
    except KeyError:
        raise FormatError(source, None, "the manifest has no 'params'; not a run folder") from None


def pose_stride(dt_s: float) -> int:
    """Ticks between two pose messages: :data:`POSE_RATE_HZ`, or every tick if slower."""
    return max(1, round(1.0 / (POSE_RATE_HZ * dt_s)))


def status_diagnostics(
    m: Messages, ns: int, status: int, solve_ms: float, active: int, limited: int | None = None
) -> Msg:
    """``/mpc/status``: level OK, WARN (slack, late, failed: the fallback acted) or ERROR;
    ``limited``, when given, the ticks since the previous solve in which the collision
    monitor limited the speed (key ``monitor_limited_ticks``)."""
    values = status_values(status, solve_ms, active, limited)
    return m.diagnostics(ns, STATUS_NAME, status_level(status), status_message(status), values)


def _monitor_counts(trace: Trace) -> list[int | None]:
    """Per solve, the ticks since the previous solve (that solve's tick included, this
    one's not) in which the monitor limited the speed; None for a trace without it."""
    ticks = np.rint(trace["mpc_t"] / trace.dt_s).astype(np.int64)
    if "monitor" not in trace:
        return [None] * len(ticks)
    limited = np.concatenate([[0], np.cumsum(trace["monitor"] < 1.0)])
    upto = limited[np.clip(ticks, 0, len(limited) - 1)]
    return [int(v) for v in np.diff(np.concatenate([[0], upto]))]


class ObstacleMarkers:
    """``/mpc/obstacles``: DELETEALL (the stale model goes), then the current one, in odom.

    Published when the model changes (a sweep arrived; the first solve), not at every
    solve: solves outpace sweeps ten to one under the default preset, and an unchanged
    model drawn again adds nothing but bag size and export time.
    """

    def __init__(self, m: Messages) -> None:
        self.m = m
        self._model: tuple[np.ndarray, np.ndarray] | None = None

    def update(self, ns: int, points: np.ndarray, segments: np.ndarray) -> Msg | None:
        """The marker array for the model at ``ns``, or None if it is the one last sent
        (the same arrays, as :func:`~.obstacle_timeline.model_timeline` yields them)."""
        if self._model is not None and self._model[0] is points and self._model[1] is segments:
            return None
        self._model = (points, segments)  # held, so that identity means the same model
        echoes, segments = split_point_rows(segments)  # zero-length: points to (5.18), E10
        points = np.vstack([np.asarray(points, dtype=float).reshape(-1, 2), echoes])
        m = self.m
        mk = m.t["visualization_msgs/msg/Marker"]
        markers = [m.marker(ns, ODOM_FRAME, "", 0, mk.CUBE, mk.DELETEALL)]
        if len(points):
            orange = (1.0, 0.5, 0.0, 1.0)
            markers.append(
                m.marker(ns, ODOM_FRAME, "points", 0, mk.SPHERE_LIST, mk.ADD, points, 0.05, orange)
            )
        if len(segments):
            ends = np.asarray(segments, dtype=float).reshape(-1, 2)
            green = (0.0, 0.8, 0.2, 1.0)
            markers.append(
                m.marker(ns, ODOM_FRAME, "segments", 0, mk.LINE_LIST, mk.ADD, ends, 0.04, green)
            )
        return m.marker_array(markers)


def wall_markers(m: Messages, ns: int, walls: np.ndarray) -> Msg:
    """``/map_walls``: the world's walls as one line list in odom."""
    mk = m.t["visualization_msgs/msg/Marker"]
    ends = np.asarray(walls, dtype=float).reshape(-1, 2)
    return m.marker_array(
        [
            m.marker(
                ns, ODOM_FRAME, "walls", 0, mk.LINE_LIST, mk.ADD, ends, 0.03, (0.2, 0.2, 0.2, 1.0)
            )
        ]
    )


def occupancy_map(m: Messages, ns: int, walls: np.ndarray) -> Msg:
    """``/map``: the world's walls rasterised (:mod:`.occupancy`) in ``map``."""
    grid = rasterise_walls(walls)
    return m.occupancy_grid(ns, MAP_FRAME, grid.origin_xy_m, grid.resolution_m, grid.cells)


def _ticks(trace: Trace, m: Messages, stride: int, origin: int) -> Iterator[Item]:
    ns = _ns(trace["t"], origin)
    x_s, xd_s, q, f_c, x_h = (
        trace["x_s"],
        trace["xd_s"],
        trace["qd_s_des"],
        trace["f_c"],
        trace["x_h"],
    )
    for n in range(0, len(ns), stride):
        s = int(ns[n])
        yield s, "/RosAria/pose", m.odometry(s, x_s[n], xd_s[n])
        yield s, "/tf", m.tf([m.transform(s, ODOM_FRAME, BASE_FRAME, x_s[n])])
        yield s, "/RosAria/cmd_vel", m.twist(float(q[n, 0]), float(q[n, 1]))
        yield s, "/haptic/felt_wrench", m.wrench(s, ODOM_FRAME, f_c[n])
        yield s, "/haptic/handle_pose", m.pose_stamped(s, HANDLE_FRAME, x_h[n])


def _hand(trace: Trace, m: Messages, origin: int) -> Iterator[Item]:
    ns, clutch = _ns(trace["t"], origin), trace["clutch"]
    # The clutch at the first tick and where it changes: a replay feels nothing while it is
    # held, as the loop does (the held command is not zero).
    changes = set(np.flatnonzero(np.r_[True, clutch[1:] != clutch[:-1]]).tolist())
    for n, (s, f) in enumerate(zip(ns.tolist(), trace["f_m"].tolist(), strict=True)):
        yield s, "/haptic/operator_wrench", m.wrench(s, ODOM_FRAME, f)
        if n in changes:
            yield s, "/haptic/clutch", m.flag(bool(clutch[n]))


def _sonar(trace: Trace, m: Messages, params: SystemParams, origin: int) -> Iterator[Item]:
    dt = trace.dt_s
    fov = math.radians(params.sonar.beam_width_deg)
    max_m = params.sonar.max_range_m
    for t, ranges, pts in zip(
        trace["sonar_t"], trace["sonar_range"], trace["sonar_points"], strict=True
    ):
        s = int(_ns(np.array([t]), origin)[0])
        base = to_base(trace["x_s"][round(t / dt)], pts)
        yield s, "/RosAria/sonar", m.point_cloud(s, BASE_FRAME, base)
        yield s, "/RosAria/sonar_pointcloud2", m.point_cloud2(s, BASE_FRAME, base)
        for i, r in enumerate(ranges):
            yield s, range_topic(i), m.range(s, sonar_frame(i), float(r), fov, 0.0, max_m)


def _solves(trace: Trace, m: Messages, params: SystemParams, origin: int) -> Iterator[Item]:
    dt = trace.dt_s
    sweep_ns = _ns(trace["sonar_t"], origin)
    poses = (
        trace["x_s"][np.rint(trace["sonar_t"] / dt).astype(int)]
        if len(sweep_ns)
        else np.zeros((0, 3))
    )
    solve_ns = _ns(trace["mpc_t"], origin)
    kind = make_assist(str(trace.manifest.get("assist", "none")), params).obstacles
    models = model_timeline(kind, params, sweep_ns, list(trace["sonar_points"]), poses, solve_ns)
    rows = zip(
        solve_ns.tolist(), trace["mpc_status"], trace["mpc_solve_ms"],
        trace["mpc_active_constraints"], trace["mpc_predicted"], models, _monitor_counts(trace),
        strict=True,
    )  # fmt: skip
    markers = ObstacleMarkers(m)
    for s, status, solve_ms, active, predicted, (points, segments), limited in rows:
        yield s, "/mpc/predicted_path", m.path(s, ODOM_FRAME, predicted)
        changed = markers.update(s, points, segments)
        if changed is not None:
            yield s, "/mpc/obstacles", changed
        yield (
            s,
            "/mpc/status",
            status_diagnostics(m, s, int(status), float(solve_ms), int(active), limited),
        )


def _once(trace: Trace, m: Messages, params: SystemParams, origin: int) -> Iterator[Item]:
    s = int(_ns(trace["t"][:1], origin)[0]) if len(trace["t"]) else origin
    units = transducer_poses(params.sonar.units)
    statics = [m.transform(s, MAP_FRAME, ODOM_FRAME, (0.0, 0.0, 0.0))]  # no drift: identity
    statics += [m.transform(s, BASE_FRAME, sonar_frame(i), u) for i, u in enumerate(units)]
    yield s, "/tf_static", m.tf(statics)
    yield s, "/map_walls", wall_markers(m, s, trace["walls"])
    yield s, "/map", occupancy_map(m, s, trace["walls"])


def _stamp(item: tuple[int, str, object]) -> int:
    return item[0]


def _sensor_messages(
    trace: Trace, m: Messages, params: SystemParams, origin: int
) -> Iterator[Item]:
    """The messages of every topic but the solves', in stamp order."""
    stride = pose_stride(trace.dt_s)
    streams: list[Iterable[Item]] = [
        _once(trace, m, params, origin),
        _ticks(trace, m, stride, origin),
        _hand(trace, m, origin),
        _sonar(trace, m, params, origin),
    ]
    return heapq.merge(*streams, key=_stamp)


def trace_messages(
    trace: Trace, m: Messages, params: SystemParams, origin: int = 0
) -> Iterator[Item]:
    """Every message of the exported bag, in stamp order (ties: the solve topics last),
    stamped ``origin`` [ns] plus the trace's time."""
    return heapq.merge(
        _sensor_messages(trace, m, params, origin),
        _solves(trace, m, params, origin),
        key=_stamp,
    )


def _serialized(items: Iterable[Item], m: Messages, types: dict[str, str]) -> Iterator[Record]:
    for s, topic, msg in items:
        yield s, topic, m.serialize(msg, types[topic])


def _solve_records(
    trace: Trace, m: Messages, params: SystemParams, types: dict[str, str], origin: int
) -> Iterator[Record]:
    """The solve topics serialised, as bytes (a memoryview does not pickle)."""
    for s, topic, data in _serialized(_solves(trace, m, params, origin), m, types):
        yield s, topic, bytes(data)


def topic_types(params: SystemParams) -> dict[str, str]:
    """Every topic of an exported bag and its type."""
    types = dict(TOPICS)
    for i in range(len(params.sonar.units)):
        types[range_topic(i)] = RANGE_TYPE
    return types


def trace_seed(trace: Trace, source: object = "trace") -> int:
    """The run's seed (its manifest's ``seed``; 0 for a manifest without one).

    Raises
    ------
    FormatError
        A ``seed`` that is not a non-negative integer.
    """
    seed = trace.manifest.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise FormatError(source, None, f"manifest 'seed' {seed!r}: not a non-negative integer")
    return seed


def origin_labels(origin: StampOrigin, origin_ns: int) -> dict[str, object]:
    """The manifest keys that record a bag's stamp origin."""
    utc = datetime.fromtimestamp(origin_ns // 1_000_000_000, UTC)
    return {
        "stamp_origin": origin,
        "stamp_origin_ns": origin_ns,
        "stamp_origin_utc": utc.strftime("%Y-%m-%dT%H:%M:%SZ"),
    }


def write_trace(
    sink: BagSink,
    trace: Trace,
    params: SystemParams,
    labels: Mapping[str, object] | None = None,
    origin_ns: int = 0,
) -> int:
    """Write the trace's topics and manifest into an open bag; return the message count.

    ``labels`` join the manifest in the bag (``preset``: the run's manifest does not name
    the preset its parameters came from; ``simulate --bag`` knows it); ``origin_ns`` [ns]
    is the stamp of the trace's t = 0.
    """
    types = topic_types(params)
    for topic, typename in types.items():
        sink.add_topic(topic, typename)
    sink.set_manifest(json_text({**trace.manifest, **(labels or {})}, indent=None), origin_ns)
    m = sink.messages
    # The solve topics are built in a forked process while this one builds and writes the
    # others (:mod:`.forked_stream`); the merge puts them in the order of trace_messages.
    solves = forked_stream(lambda: _solve_records(trace, m, params, types, origin_ns))
    count = 0
    sensors = _sensor_messages(trace, m, params, origin_ns)
    for s, topic, data in heapq.merge(_serialized(sensors, m, types), solves, key=_stamp):
        sink.write(topic, s, data)
        count += 1
    return count


def export_trace(
    trace: Trace,
    out: str | Path,
    fmt: BagFormat = "rosbag2-mcap",
    *,
    force: bool = False,
    option: str = "OUT",
    labels: Mapping[str, object] | None = None,
    stamp_origin: StampOrigin = "zero",
) -> int:
    """Write ``trace`` as a bag at ``out`` (a folder for rosbag2, a file for ROS 1).

    Returns the number of messages written; ``labels`` see :func:`write_trace`.
    ``stamp_origin`` (:func:`~.topics.stamp_origin_ns`): ``epoch`` stamps from a fixed date
    of the run's seed, as ``export`` and ``simulate --bag`` write by default; ``zero`` the
    trace's time as it is (the default here, for callers that compare stamps with it).

    Raises
    ------
    ConfigError
        An unknown format or origin, or ``out`` taken (without ``force``).
    FormatError
        The trace's manifest has no parameters, or a bad seed.
    """
    params = trace_params(trace)
    origin_ns = stamp_origin_ns(stamp_origin, trace_seed(trace))
    labels = {**(labels or {}), **origin_labels(stamp_origin, origin_ns)}
    with open_bag(out, fmt, option=option, force=force) as sink:
        return write_trace(sink, trace, params, labels, origin_ns)
