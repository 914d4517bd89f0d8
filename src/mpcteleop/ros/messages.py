"""Standard ROS messages built from arrays, with the message classes of a rosbags typestore.

One :class:`Messages` per bag: it holds the typestore (ROS 2 Humble for rosbag2, ROS 1
Noetic for ROS 1 bags) and builds messages whose fields differ between the two (a ROS 1
``Header`` has ``seq``; a Humble ``Marker`` has texture fields) with the right shape.
Poses are planar: ``(x [m], y [m], theta [rad])`` become a position with z = 0 and a
rotation about z.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from ..geometry import FloatArray, world_to_robot

__all__ = ["Messages", "ros1_typestore", "ros2_typestore", "stamp_ns"]

Msg = Any  # rosbags message classes are generated dataclasses without a common base


def stamp_ns(t_s: float) -> int:
    """A trace time [s] as a ROS stamp [ns] (to the nearest nanosecond)."""
    return round(t_s * 1e9)


def ros2_typestore() -> Typestore:
    """The ROS 2 Humble types, for rosbag2 bags."""
    return get_typestore(Stores.ROS2_HUMBLE)


def ros1_typestore() -> Typestore:
    """The ROS 1 Noetic types, with ``tf2_msgs/TFMessage`` (not in rosbags' Noetic store)."""
    store = get_typestore(Stores.ROS1_NOETIC)
    if "tf2_msgs/msg/TFMessage" not in store.types:
        store.register(
            get_types_from_msg(
                "geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"
            )
        )
    return store


class Messages:
    """Builders of the messages of the topic table on one typestore."""

    def __init__(self, store: Typestore) -> None:
        self.store = store
        # Message classes by type name; generated at run time, so typed loosely here.
        self.t: dict[str, Any] = dict(store.types)
        self._ros1 = "seq" in self.t["std_msgs/msg/Header"].__dataclass_fields__
        self._marker_fields = set(self.t["visualization_msgs/msg/Marker"].__dataclass_fields__)
        # The classes of the per-tick messages, looked up once: building a message is then
        # a few constructor calls (the export's budget is ~20 us a message).
        self._time = self.t["builtin_interfaces/msg/Time"]
        self._header = self.t["std_msgs/msg/Header"]
        self._vector = self.t["geometry_msgs/msg/Vector3"]
        self._wrench = self.t["geometry_msgs/msg/Wrench"]
        self._wrench_stamped = self.t["geometry_msgs/msg/WrenchStamped"]
        self._point = self.t["geometry_msgs/msg/Point"]
        self._quaternion = self.t["geometry_msgs/msg/Quaternion"]
        self._pose = self.t["geometry_msgs/msg/Pose"]
        self._pose_stamped = self.t["geometry_msgs/msg/PoseStamped"]
        self._no_covariance = np.zeros(36)  # shared: messages are only read once built

    def serialize(self, msg: Msg, typename: str) -> memoryview:
        """The message in the bag's wire format (ROS 1 or CDR)."""
        if self._ros1:
            return self.store.serialize_ros1(msg, typename)
        return self.store.serialize_cdr(msg, typename)

    # -- basic pieces ------------------------------------------------------------------
    def time(self, ns: int) -> Msg:
        """builtin_interfaces/Time of a stamp ``ns`` [ns]."""
        sec, nanosec = divmod(ns, 1_000_000_000)
        return self._time(sec=sec, nanosec=nanosec)

    def header(self, ns: int, frame: str) -> Msg:
        """std_msgs/Header stamped ``ns`` [ns] in ``frame`` (``seq`` 0 in ROS 1)."""
        sec, nanosec = divmod(ns, 1_000_000_000)
        stamp = self._time(sec=sec, nanosec=nanosec)
        if self._ros1:
            return self._header(seq=0, stamp=stamp, frame_id=frame)
        return self._header(stamp=stamp, frame_id=frame)

    def vector(self, x: float, y: float, z: float = 0.0) -> Msg:
        """geometry_msgs/Vector3 (x, y, z)."""
        return self._vector(x=x, y=y, z=z)

    def point(self, x: float, y: float, z: float = 0.0) -> Msg:
        """geometry_msgs/Point (x, y, z) [m]."""
        return self._point(x=x, y=y, z=z)

    def yaw(self, theta: float) -> Msg:
        """The quaternion of a rotation by ``theta`` [rad] about z."""
        half = 0.5 * theta
        return self._quaternion(x=0.0, y=0.0, z=math.sin(half), w=math.cos(half))

    def pose(self, x: float, y: float, theta: float) -> Msg:
        """geometry_msgs/Pose of a planar pose (x [m], y [m], theta [rad]): z = 0, yaw theta."""
        half = 0.5 * theta
        return self._pose(
            position=self._point(x=x, y=y, z=0.0),
            orientation=self._quaternion(x=0.0, y=0.0, z=math.sin(half), w=math.cos(half)),
        )

    def color(self, r: float, g: float, b: float, a: float = 1.0) -> Msg:
        """std_msgs/ColorRGBA, each channel in [0, 1]."""
        return self.t["std_msgs/msg/ColorRGBA"](r=r, g=g, b=b, a=a)

    # -- the topics --------------------------------------------------------------------
    def odometry(self, ns: int, pose: Sequence[float], xd_world: Sequence[float]) -> Msg:
        """nav_msgs/Odometry: pose in ``odom``, twist in ``base_link`` (REP 105)."""
        x, y, th = (float(v) for v in pose)
        vx, vy, w = (float(v) for v in xd_world)
        bx, by = world_to_robot(math.cos(th), math.sin(th), vx, vy)
        cov = self._no_covariance
        twist = self.t["geometry_msgs/msg/Twist"](
            linear=self.vector(bx, by), angular=self.vector(0.0, 0.0, w)
        )
        return self.t["nav_msgs/msg/Odometry"](
            header=self.header(ns, "odom"),
            child_frame_id="base_link",
            pose=self.t["geometry_msgs/msg/PoseWithCovariance"](
                pose=self.pose(x, y, th), covariance=cov
            ),
            twist=self.t["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=cov),
        )

    def twist(self, v: float, w: float) -> Msg:
        """geometry_msgs/Twist of a differential drive: (v [m/s], omega [rad/s])."""
        return self.t["geometry_msgs/msg/Twist"](
            linear=self.vector(v, 0.0), angular=self.vector(0.0, 0.0, w)
        )

    def wrench(self, ns: int, frame: str, f: Sequence[float]) -> Msg:
        """geometry_msgs/WrenchStamped of a task-space force (f_x [N], f_y [N], tau_z [N m])
        (plain floats are fastest: pass ``array.tolist()`` rows)."""
        fx, fy, tz = f
        v = self._vector
        body = self._wrench(
            force=v(x=float(fx), y=float(fy), z=0.0), torque=v(x=0.0, y=0.0, z=float(tz))
        )
        return self._wrench_stamped(header=self.header(ns, frame), wrench=body)

    def pose_stamped(self, ns: int, frame: str, pose: Sequence[float]) -> Msg:
        """geometry_msgs/PoseStamped of the planar ``pose[:3]`` (x [m], y [m], theta [rad])."""
        x, y, th = pose[:3]
        return self._pose_stamped(
            header=self.header(ns, frame), pose=self.pose(float(x), float(y), float(th))
        )

    def transform(self, ns: int, parent: str, child: str, pose: Sequence[float]) -> Msg:
        """geometry_msgs/TransformStamped placing ``child`` at the planar ``pose`` (x [m], y [m],
        theta [rad]) in ``parent``."""
        x, y, th = (float(v) for v in pose)
        tf = self.t["geometry_msgs/msg/Transform"](
            translation=self.vector(x, y), rotation=self.yaw(th)
        )
        return self.t["geometry_msgs/msg/TransformStamped"](
            header=self.header(ns, parent), child_frame_id=child, transform=tf
        )

    def tf(self, transforms: list[Msg]) -> Msg:
        """tf2_msgs/TFMessage of ``transforms`` (TransformStamped messages)."""
        return self.t["tf2_msgs/msg/TFMessage"](transforms=transforms)

    def point_cloud(self, ns: int, frame: str, xy: FloatArray) -> Msg:
        """sensor_msgs/PointCloud of (P, 2) points [m] in ``frame`` (NaN kept: no echo)."""
        p32 = self.t["geometry_msgs/msg/Point32"]
        pts = [p32(x=float(x), y=float(y), z=0.0) for x, y in np.asarray(xy, dtype=np.float32)]
        return self.t["sensor_msgs/msg/PointCloud"](
            header=self.header(ns, frame), points=pts, channels=[]
        )

    def point_cloud2(self, ns: int, frame: str, xy: FloatArray) -> Msg:
        """sensor_msgs/PointCloud2 of (P, 2) points [m] in ``frame``, as RosAria's
        ``sonar_pointcloud2``: float32 x, y, z fields (z = 0), one unorganised row, the
        points in order and NaN kept (no echo) as in :meth:`point_cloud`, so point k is
        transducer k; ``is_dense`` is false when a NaN is among them."""
        xyz = np.zeros((np.asarray(xy).reshape(-1, 2).shape[0], 3), dtype="<f4")
        xyz[:, :2] = np.asarray(xy, dtype=np.float32).reshape(-1, 2)
        field = self.t["sensor_msgs/msg/PointField"]
        fields = [
            field(name=n, offset=4 * k, datatype=field.FLOAT32, count=1)
            for k, n in enumerate("xyz")
        ]
        return self.t["sensor_msgs/msg/PointCloud2"](
            header=self.header(ns, frame), height=1, width=xyz.shape[0], fields=fields,
            is_bigendian=False, point_step=12, row_step=12 * xyz.shape[0],
            data=xyz.reshape(-1).view(np.uint8), is_dense=bool(np.isfinite(xyz).all()),
        )  # fmt: skip

    def occupancy_grid(
        self, ns: int, frame: str, origin_xy_m: tuple[float, float], resolution_m: float,
        cells: np.ndarray,
    ) -> Msg:  # fmt: skip
        """nav_msgs/OccupancyGrid of ``cells`` (H, W) int8 (row j along y; 100 occupied,
        0 free, -1 unknown) whose cell (0, 0) has its lower-left corner at ``origin_xy_m``
        [m] in ``frame``; loaded at ``ns``."""
        grid = np.ascontiguousarray(cells, dtype=np.int8)
        info = self.t["nav_msgs/msg/MapMetaData"](
            map_load_time=self.time(ns), resolution=float(resolution_m),
            width=grid.shape[1], height=grid.shape[0], origin=self.pose(*origin_xy_m, 0.0),
        )  # fmt: skip
        return self.t["nav_msgs/msg/OccupancyGrid"](
            header=self.header(ns, frame), info=info, data=grid.reshape(-1)
        )

    def range(
        self, ns: int, frame: str, range_m: float, fov_rad: float, min_m: float, max_m: float
    ) -> Msg:
        """sensor_msgs/Range of one ultrasound reading: +inf for no echo, NaN for a reading
        that did not arrive (REP 117)."""
        cls = self.t["sensor_msgs/msg/Range"]
        value = range_m if math.isfinite(range_m) or math.isnan(range_m) else math.inf
        return cls(
            header=self.header(ns, frame),
            radiation_type=cls.ULTRASOUND,
            field_of_view=fov_rad,
            min_range=min_m,
            max_range=max_m,
            range=value,
        )

    def path(self, ns: int, frame: str, poses: FloatArray) -> Msg:
        """nav_msgs/Path of (k, 3) poses, one stamped pose per row (rows with NaN dropped)."""
        arr = np.asarray(poses, dtype=float).reshape(-1, 3)
        rows = arr[np.all(np.isfinite(arr), axis=1)].tolist()
        stamped, header, pose = self._pose_stamped, self.header, self.pose
        return self.t["nav_msgs/msg/Path"](
            header=header(ns, frame),
            poses=[stamped(header=header(ns, frame), pose=pose(*p)) for p in rows],
        )

    def marker(
        self,
        ns: int,
        frame: str,
        namespace: str,
        marker_id: int,
        kind: int,
        action: int,
        points: FloatArray | list[Msg] | None = None,
        scale: float = 0.05,
        color: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0),
    ) -> Msg:
        """visualization_msgs/Marker; ``points`` (P, 2) in ``frame`` for lists and strips
        (or already built by :meth:`points`)."""
        cls = self.t["visualization_msgs/msg/Marker"]
        pts = [] if points is None else points if isinstance(points, list) else self.points(points)
        fields: dict[str, Any] = {
            "header": self.header(ns, frame),
            "ns": namespace,
            "id": marker_id,
            "type": kind,
            "action": action,
            "pose": self.pose(0.0, 0.0, 0.0),
            "scale": self.vector(scale, scale, scale),
            "color": self.color(*color),
            "lifetime": self.t["builtin_interfaces/msg/Duration"](sec=0, nanosec=0),
            "frame_locked": False,
            "points": pts,
            "colors": [],
            "text": "",
            "mesh_resource": "",
            "mesh_use_embedded_materials": False,
        }
        if "texture" in self._marker_fields:  # Humble's extras, empty
            fields["texture_resource"] = ""
            fields["texture"] = self.t["sensor_msgs/msg/CompressedImage"](
                header=self.header(0, ""), format="", data=np.zeros(0, dtype=np.uint8)
            )
            fields["uv_coordinates"] = []
            fields["mesh_file"] = self.t["visualization_msgs/msg/MeshFile"](
                filename="", data=np.zeros(0, dtype=np.uint8)
            )
        return cls(**fields)

    def points(self, xy: FloatArray) -> list[Msg]:
        """(P, 2) [m] as geometry_msgs/Point (z = 0), for markers."""
        point = self._point
        return [
            point(x=x, y=y, z=0.0) for x, y in np.asarray(xy, dtype=float).reshape(-1, 2).tolist()
        ]

    def marker_array(self, markers: list[Msg]) -> Msg:
        """visualization_msgs/MarkerArray of ``markers``."""
        return self.t["visualization_msgs/msg/MarkerArray"](markers=markers)

    def diagnostics(
        self, ns: int, name: str, level: int, message: str, values: dict[str, str]
    ) -> Msg:
        """diagnostic_msgs/DiagnosticArray of one status ``name`` at ``level`` (0 OK, 1 WARN,
        2 ERROR, 3 STALE), with ``message`` and the key-value pairs ``values``."""
        kv = self.t["diagnostic_msgs/msg/KeyValue"]
        status = self.t["diagnostic_msgs/msg/DiagnosticStatus"](
            level=level,
            name=name,
            message=message,
            hardware_id="mpcteleop",
            values=[kv(key=k, value=v) for k, v in values.items()],
        )
        return self.t["diagnostic_msgs/msg/DiagnosticArray"](
            header=self.header(ns, ""), status=[status]
        )

    def flag(self, value: bool) -> Msg:
        """std_msgs/Bool of ``value``."""
        return self.t["std_msgs/msg/Bool"](data=bool(value))

    def string(self, text: str) -> Msg:
        """std_msgs/String of ``text``."""
        return self.t["std_msgs/msg/String"](data=text)
