"""The node's obstacle streams: each message placed in the world, and each stream's pulse.

Every obstacle message is placed through its frame (:class:`~.frames.FrameTree`) at the
robot's pose at its arrival, odometry's latest carried forward along the arc of its twist
(3.1). The robot's sonar ring (a cloud with one point per transducer, ``CloudIn.ring``)
becomes a sweep of ranges from the transducers and is placed as the simulation places it
(:func:`~mpcteleop.sonar.world_points`, (4.15) or the sensor placement of E13): it feeds
the obstacle model the assistance asked for (:func:`~mpcteleop.mapping.adapters.
make_obstacle_model`) and the ring monitor of the watchdog. Laser scans, other clouds and
single ranges are points, thinned to one per ``voxel_m`` square; the latest message of each
stream is kept, and handed to the assistance beside the model's own (as points, or as
zero-length segments, E10).

A stream is fresh while it has delivered a reading within ``watchdog.sonar_timeout_periods``
of its own period (the median of its recent intervals, ``node.sensor_period_s`` until it
has some). A message whose readings all failed to arrive (NaN, REP 117) is no delivery.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from ..geometry import FloatArray
from ..mapping.adapters import PointsModel, SegmentsModel
from ..params import SystemParams
from ..sim.watchdog import RingMonitor, new_clock
from ..sonar import transducer_poses, world_points
from .frames import FrameTree
from .inputs import CloudIn, RangeIn, ScanIn
from .params import NodeParams

__all__ = ["Sensing", "StreamClock", "carried_pose", "thin"]

_INTERVALS = 9  # intervals of a stream its period is the median of


def carried_pose(pose: FloatArray, v_m_s: float, omega_rad_s: float, dt_s: float) -> FloatArray:
    """``pose`` (3,) carried ``dt_s`` along the unicycle's arc at (v, omega), (3.1)."""
    half = 0.5 * omega_rad_s * dt_s
    chord = v_m_s * dt_s * (math.sin(half) / half if abs(half) > 1e-12 else 1.0)
    heading = float(pose[2]) + half
    return np.array(
        [pose[0] + chord * math.cos(heading), pose[1] + chord * math.sin(heading),
         pose[2] + omega_rad_s * dt_s]
    )  # fmt: skip


def thin(xy: FloatArray, voxel_m: float) -> FloatArray:
    """(P, 2) finite points [m], one kept per square of side ``voxel_m`` (the first)."""
    p: FloatArray = np.asarray(xy, dtype=float).reshape(-1, 2)
    p = p[np.all(np.isfinite(p), axis=1)]
    if p.shape[0] < 2:
        return p
    _, first = np.unique(np.floor(p / voxel_m).astype(np.int64), axis=0, return_index=True)
    kept: FloatArray = p[np.sort(first)]
    return kept


class StreamClock:
    """When a stream last delivered, and its period (the median of its recent intervals)."""

    def __init__(self, default_period_s: float) -> None:
        self.last_s = -math.inf
        self._default = default_period_s
        self._intervals: deque[float] = deque(maxlen=_INTERVALS)

    def tick(self, t_s: float) -> None:
        """A delivery at ``t_s`` [s]."""
        if math.isfinite(self.last_s) and t_s > self.last_s:
            self._intervals.append(t_s - self.last_s)
        self.last_s = max(self.last_s, t_s)

    @property
    def period_s(self) -> float:
        """The stream's period [s]."""
        return float(np.median(self._intervals)) if len(self._intervals) >= 3 else self._default

    def stale(self, now_s: float, periods: int) -> bool:
        """Whether the stream has been silent for ``periods`` of its period at ``now_s``."""
        return now_s - self.last_s > periods * self.period_s


class Sensing:
    """The obstacle streams of one node (module notes).

    Parameters
    ----------
    params, node : the run's and the node's parameters
    model : the assistance's obstacle model (None: the assistance needs none)
    frames : the sensors' frames
    """

    def __init__(
        self,
        params: SystemParams,
        node: NodeParams,
        model: PointsModel | SegmentsModel | None,
        frames: FrameTree,
    ) -> None:
        self.params, self.node, self.model, self.frames = params, node, model, frames
        self.units = transducer_poses(params.sonar.units)
        self.streams: dict[str, StreamClock] = {}
        self.points: dict[str, FloatArray] = {}  # latest thinned world points per stream
        self.ring_echoes: FloatArray = np.zeros((0, 2))  # the latest sweep's, world [m]
        self.ring_monitor = RingMonitor(params.watchdog, params.sonar)
        self.clock = new_clock(-np.inf, -np.inf, -np.inf)  # echo_s: the ring last vouched
        self.empty_sweeps = 0
        self.version = 0  # bumped by every delivery: the monitor's obstacles are rebuilt

    def _clock(self, stream: str) -> StreamClock:
        clock = self.streams.get(stream)
        if clock is None:
            clock = self.streams[stream] = StreamClock(self.node.sensor_period_s)
        return clock

    def _to_base(self, frame: str, xy: FloatArray) -> FloatArray | None:
        at = self.frames.in_base(frame)
        return None if at is None else FrameTree.apply(at, xy)

    def _deliver(self, stream: str, t_s: float, world: FloatArray) -> None:
        self.points[stream] = thin(world, self.node.voxel_m)
        self._clock(stream).tick(t_s)
        self.version += 1

    def _base_points(self, frame: str, xy: FloatArray, pose: FloatArray) -> FloatArray | str:
        """Points (P, 2) in ``frame`` as world points, or why they cannot be placed."""
        if frame == self.node.odom_frame:
            return np.asarray(xy, dtype=float).reshape(-1, 2)
        base = self._to_base(frame, xy)
        if base is None:
            return f"no transform from {frame!r} to {self.frames.base!r}"
        x, y, th = (float(v) for v in pose)
        c, s = math.cos(th), math.sin(th)
        return np.column_stack(
            (x + c * base[:, 0] - s * base[:, 1], y + s * base[:, 0] + c * base[:, 1])
        )

    def scan(self, msg: ScanIn, pose: FloatArray) -> str | None:
        """Take a laser scan at ``pose`` (3,); why it was rejected, or None."""
        r = np.asarray(msg.ranges, dtype=float).reshape(-1)
        angles = msg.angle_min_rad + msg.angle_increment_rad * np.arange(r.shape[0])
        reach = min(msg.range_max_m, self.node.max_sensor_range_m)
        echo = np.isfinite(r) & (r >= msg.range_min_m) & (r <= reach)
        xy = np.column_stack((r * np.cos(angles), r * np.sin(angles)))[echo]
        world = self._base_points(msg.frame, xy, pose)
        if isinstance(world, str):
            return world
        if np.isnan(r).all():
            return None  # no reading arrived: no delivery (module notes)
        self._deliver(msg.stream, msg.t_s, world)
        return None

    def range(self, msg: RangeIn, pose: FloatArray) -> str | None:
        """Take one range reading at ``pose`` (3,); why it was rejected, or None."""
        r = msg.range_m
        echo = math.isfinite(r) and msg.min_m <= r < msg.max_m
        xy = np.array([[r, 0.0]]) if echo else np.zeros((0, 2))
        world = self._base_points(msg.frame, xy, pose)
        if isinstance(world, str):
            return world
        if not math.isnan(r):
            self._deliver(msg.stream, msg.t_s, world)
        return None

    def cloud(self, msg: CloudIn, pose: FloatArray) -> str | None:
        """Take a point cloud at ``pose`` (3,); why it was rejected, or None."""
        xy = np.asarray(msg.xy, dtype=float).reshape(-1, 2)
        if msg.ring and xy.shape[0] == self.units.shape[0]:
            return self._sweep(msg, xy, pose)
        keep = np.all(np.isfinite(xy), axis=1)
        keep &= np.hypot(xy[:, 0], xy[:, 1]) <= self.node.max_sensor_range_m
        world = self._base_points(msg.frame, xy[keep], pose)
        if isinstance(world, str):
            return world
        if xy.shape[0] and not keep.any() and np.isnan(xy).all():
            return None
        self._deliver(msg.stream, msg.t_s, world)
        return None

    def _sweep(self, msg: CloudIn, xy: FloatArray, pose: FloatArray) -> str | None:
        """The sonar ring's cloud as a sweep of ranges from each transducer (REP 117: NaN
        no reading; beyond ``sonar.max_range_m``, as ARIA reports silence, +inf)."""
        if msg.frame == self.node.odom_frame:
            x, y, th = (float(v) for v in pose)
            c, s = math.cos(th), math.sin(th)
            d = xy - (x, y)
            base = np.column_stack((c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]))
        else:
            placed = self._to_base(msg.frame, xy)
            if placed is None:
                return f"no transform from {msg.frame!r} to {self.frames.base!r}"
            base = placed
        ranges = np.hypot(base[:, 0] - self.units[:, 0], base[:, 1] - self.units[:, 1])
        ranges = np.where(ranges > self.params.sonar.max_range_m, np.inf, ranges)
        points = world_points(pose, ranges, self.units, self.params.sonar.mode)
        fired = np.ones(ranges.shape[0], dtype=bool)
        if np.isnan(ranges).all():
            self.empty_sweeps += 1  # every reading lost: no more sensing than no sweep
            return None
        self.ring_monitor.sweep(msg.t_s, pose, ranges, fired, self.clock)
        if self.model is not None:
            self.model.push(points, pose)
        self.ring_echoes = points[np.all(np.isfinite(points), axis=1)]
        self._clock(msg.stream).tick(msg.t_s)
        self.version += 1
        return None

    def stale(self, now_s: float) -> tuple[str, ...]:
        """The streams silent for too long at ``now_s``; ``('<none>',)`` before any."""
        if not self.streams:
            return ("<none>",)
        periods = self.params.watchdog.sonar_timeout_periods
        return tuple(name for name, c in self.streams.items() if c.stale(now_s, periods))

    def silent_ring(self, now_s: float) -> bool:
        """Whether the ring has not vouched for the space ahead within ``silent_ring_s``
        while an echo was due (:class:`~mpcteleop.sim.watchdog.RingMonitor`)."""
        limit = self.params.watchdog.silent_ring_s
        if limit is None or not math.isfinite(self.clock.echo_s[0]):
            return False
        return now_s - float(self.clock.echo_s[0]) > limit + 1e-12

    def extra_points(self) -> FloatArray:
        """(P, 2) the latest points of every stream but the ring [m]."""
        if not self.points:
            return np.zeros((0, 2))
        return np.vstack(list(self.points.values()))
