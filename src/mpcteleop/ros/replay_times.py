"""The bag times of a topic in the order its messages were written, for the replay's check.

Every reader of ``rosbags`` yields messages sorted by bag time (the record log time), so a
bag whose log times go back within a topic (a recorder with a clock that jumped, a bag merged
or rewritten badly) reads as if it were in order. The replay refuses such a bag: its
rates and windows assume the order the robot saw. This module recovers the written order
from each storage's own index: a ROS 1 bag's index entries by (chunk, offset), an MCAP
file's records by a scan of the file, a sqlite3 bag's rows by their id.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from rosbags.rosbag1 import Reader as Reader1
from rosbags.rosbag2 import Reader as Reader2
from rosbags.rosbag2.reader import DirectoryReader
from rosbags.rosbag2.storage_mcap import McapReader
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Reader

__all__ = ["format_ns", "written_times"]


def format_ns(ns: int) -> str:
    """``ns`` [ns] as seconds with all nine decimals (a float loses them at epoch times)."""
    sign = "-" if ns < 0 else ""
    sec, rem = divmod(abs(int(ns)), 1_000_000_000)
    return f"{sign}{sec}.{rem:09d} s"


def written_times(conns: Sequence[Any]) -> np.ndarray | None:
    """The bag times [ns] of the messages of ``conns`` (the connections of one topic, of
    one bag) in the order they were written (a split rosbag2 bag: file after file); None
    for a storage this does not know."""
    owner = conns[0].owner
    if isinstance(owner, Reader1):
        ids = {c.id for c in conns}
        entries = sorted(
            (e for i in ids for e in owner.indexes[i]), key=lambda e: (e.chunk_pos, e.offset)
        )
        return np.fromiter((e.time for e in entries), dtype=np.int64, count=len(entries))
    storage = owner.storage if isinstance(owner, Reader2) else owner
    files = storage.storages if isinstance(storage, DirectoryReader) else [storage]
    parts = []
    for f in files:
        times = _file_times(f, [c for c in f.connections if c.topic == conns[0].topic])
        if times is None:
            return None
        parts.append(times)
    return np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)


def _file_times(storage: Any, conns: list[Any]) -> np.ndarray | None:
    """The bag times of ``conns`` (of this storage file) in the file's order."""
    if not conns:
        return np.zeros(0, dtype=np.int64)
    if isinstance(storage, McapReader):
        return np.asarray([ns for _, ns, _ in storage.messages_scan(conns)], dtype=np.int64)
    if isinstance(storage, Sqlite3Reader) and storage.dbconn is not None:
        ids = tuple({c.id for c in conns})
        marks = ",".join("?" for _ in ids)
        rows = storage.dbconn.execute(
            f"SELECT timestamp FROM messages WHERE topic_id IN ({marks}) ORDER BY id",
            ids,
        )
        return np.asarray([r[0] for r in rows], dtype=np.int64)
    return None
