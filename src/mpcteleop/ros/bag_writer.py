"""Bags written whole or not at all, in the three formats rosbags writes.

``rosbag2-mcap`` and ``rosbag2-sqlite3`` are bag folders (``metadata.yaml`` and one storage
file); ``ros1`` is one ``.bag`` file. Either is written into a temporary sibling and renamed
into place at the end (:mod:`mpcteleop.outputs`), so an interrupted export never leaves a
half bag where the user asked for one.
"""

from __future__ import annotations

import contextlib
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Literal

from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag1 import Writer as Ros1Writer
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Ros2Writer
from rosbags.typesys.store import Typestore

from ..errors import ConfigError
from ..outputs import output_dir, output_file
from .messages import Messages, ros1_typestore, ros2_typestore
from .topics import LATCHED, MANIFEST_KEY, MANIFEST_TOPIC, MANIFEST_TYPE

__all__ = ["BAG_FORMATS", "BagFormat", "BagSink", "open_bag"]

BagFormat = Literal["rosbag2-mcap", "rosbag2-sqlite3", "ros1"]
BAG_FORMATS: tuple[BagFormat, ...] = ("rosbag2-mcap", "rosbag2-sqlite3", "ros1")

_NEVER = QosTime(sec=0, nsec=0)
# What a latched ROS 2 publisher offers: late subscribers get the last message.
_LATCHED_QOS = Qos(
    history=QosHistory.KEEP_LAST,
    depth=1,
    reliability=QosReliability.RELIABLE,
    durability=QosDurability.TRANSIENT_LOCAL,
    deadline=_NEVER,
    lifespan=_NEVER,
    liveliness=QosLiveliness.AUTOMATIC,
    liveliness_lease_duration=_NEVER,
    avoid_ros_namespace_conventions=False,
)


class BagSink:
    """An open bag: declare topics, write serialised messages, record the manifest."""

    def __init__(self, writer: Ros1Writer | Ros2Writer, store: Typestore) -> None:
        self._writer = writer
        self._store = store
        self.messages = Messages(store)
        self._connections: dict[str, object] = {}

    @property
    def is_ros1(self) -> bool:
        """Whether the bag is a ROS 1 bag (else rosbag2)."""
        return isinstance(self._writer, Ros1Writer)

    def add_topic(
        self, topic: str, typename: str, msgdef: str | None = None, digest: str | None = None
    ) -> None:
        """Declare ``topic``; latched topics (``/tf_static``, ``/map_walls``, ``/map``) are
        marked so (transient-local durability in the offered QoS; ``latching=1`` in ROS 1).

        ``msgdef`` and ``digest`` copy a connection of another bag (a type this typestore
        may not know).
        """
        if topic in self._connections:
            return
        latched = topic in LATCHED
        store = None if msgdef is not None else self._store
        if isinstance(self._writer, Ros1Writer):
            conn = self._writer.add_connection(
                topic,
                typename,
                typestore=store,
                msgdef=msgdef,
                md5sum=digest,
                latching=1 if latched else None,
            )
        else:
            conn = self._writer.add_connection(
                topic,
                typename,
                typestore=store,
                msgdef=msgdef,
                rihs01=digest,
                offered_qos_profiles=[_LATCHED_QOS] if latched else [],
            )
        self._connections[topic] = conn

    def write(self, topic: str, ns: int, data: bytes | memoryview) -> None:
        """Write one serialised message of a declared topic at ``ns`` [ns]."""
        self._writer.write(self._connections[topic], ns, data)  # type: ignore[arg-type]

    def set_manifest(self, text: str, ns: int = 0) -> None:
        """The run's manifest (JSON): rosbag2 metadata's ``custom_data``; ROS 1 bags have no
        metadata block, so there it is the latched topic ``/mpcteleop/manifest`` at ``ns``
        [ns] (the bag's first stamp)."""
        if isinstance(self._writer, Ros1Writer):
            self.add_topic(MANIFEST_TOPIC, MANIFEST_TYPE)
            self.write(
                MANIFEST_TOPIC,
                ns,
                self.messages.serialize(self.messages.string(text), MANIFEST_TYPE),
            )
        else:
            self._writer.set_custom_data(MANIFEST_KEY, text)


@contextlib.contextmanager
def open_bag(path: str | Path, fmt: BagFormat, *, option: str, force: bool) -> Iterator[BagSink]:
    """Write a bag at ``path`` in ``fmt``; it appears there only if the block ends cleanly.

    Raises
    ------
    ConfigError
        Before anything is written: an unknown format, or ``path`` is taken (without
        ``force``) or cannot be written.
    """
    if fmt not in BAG_FORMATS:
        raise ConfigError(f"--format {fmt!r}: use one of {', '.join(BAG_FORMATS)}")
    target = Path(path)
    if fmt == "ros1":
        with output_file(target, option=option, force=force) as tmp:
            tmp.unlink()  # rosbags creates the file and refuses an existing one
            writer1 = Ros1Writer(tmp)
            writer1.open()
            try:
                yield BagSink(writer1, ros1_typestore())
            except BaseException:
                writer1.close()
                raise
            writer1.close()
        return
    plugin = StoragePlugin.MCAP if fmt == "rosbag2-mcap" else StoragePlugin.SQLITE3
    with output_dir(target, option=option, force=force, kind="bag") as tmp:
        # rosbags creates the bag folder and names its storage file after it: write into
        # tmp/<name> and lift the files up, so the bag reads <name>/<name>.mcap (or .db3).
        inner = tmp / target.name
        writer2 = Ros2Writer(inner, version=Ros2Writer.VERSION_LATEST, storage_plugin=plugin)
        writer2.open()
        try:
            yield BagSink(writer2, ros2_typestore())
        except BaseException:
            writer2.close()
            raise
        writer2.close()
        for item in inner.iterdir():
            shutil.move(str(item), tmp / item.name)
        inner.rmdir()
