"""``mpcteleop replay``: a recorded robot bag through the mapper and the assistance, with
what the operator would have felt written beside it.

The output folder holds ``replay.json`` (what was replayed and how: bag, topics, where the
hand force came from, the parameters), ``felt.csv`` (per pose: its time since the
recording's first message, its stamp, the held corrective command c_d, the felt force f_c
and the clutch), ``segments.json`` (the final segment stack, and the stack each
time a sweep changed it), ``solves.json`` (status counts and solve-time statistics),
``replay.png``, and a bag (``bag/``, rosbag2 MCAP; ``replay.bag`` for a ROS 1 input)
holding every message of the input plus ``/mpc/*`` and ``/haptic/felt_wrench``, to open
next to the original.
"""

from __future__ import annotations

import json
import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..avoidance.base import STATUS_NAMES, Assistance
from ..config import params_to_dict
from ..errors import BagError
from ..outputs import json_text
from ..params import SystemParams
from .bag_reader import Recording, open_reader, read_recording
from .bag_writer import BagFormat, BagSink, open_bag
from .open_loop import OpenLoopResult, run_open_loop
from .replay_figure import plot_replay
from .topics import ODOM_FRAME, TOPICS
from .trace_export import ObstacleMarkers, status_diagnostics

__all__ = ["ReplayOptions", "replay_bag"]

_ADDED = ("/mpc/predicted_path", "/mpc/obstacles", "/mpc/status", "/haptic/felt_wrench")


@dataclass(frozen=True)
class ReplayOptions:
    """The topics to read (RosAria's names by default). ``force_topic`` None: the recorded
    ``/haptic/operator_wrench`` if the bag has it, else the force derived from
    ``cmd_topic``; ``clutch_topic`` None: ``/haptic/clutch`` if the bag has it, else none."""

    pose_topic: str = "/RosAria/pose"
    sonar_topic: str = "/RosAria/sonar"
    force_topic: str | None = None
    cmd_topic: str = "/RosAria/cmd_vel"
    clutch_topic: str | None = None


def solve_statistics(res: OpenLoopResult) -> dict[str, Any]:
    """Counts per status and the solve time's mean, median, 95th percentile and maximum."""
    counts = Counter(STATUS_NAMES.get(int(s), str(int(s))) for s in res.status)
    ms = res.solve_ms
    return {
        "solves": len(res.status),
        "status_counts": dict(sorted(counts.items())),
        "solve_ms": {
            "mean": float(ms.mean()) if ms.size else math.nan,
            "median": float(np.median(ms)) if ms.size else math.nan,
            "p95": float(np.percentile(ms, 95)) if ms.size else math.nan,
            "max": float(ms.max()) if ms.size else math.nan,
        },
        "active_constraints_mean": float(res.active_constraints.mean()) if ms.size else math.nan,
        "open_loop_wall_time_s": res.wall_time_s,
    }


FELT_HEADER = "t_s,stamp_ns,c_d_x,c_d_y,c_d_theta,f_c_x,f_c_y,f_c_theta,clutch"


def _write_felt(path: Path, res: OpenLoopResult) -> None:
    """One row per pose: t_s [s] since the recording's first message (to the ns), the
    pose's header stamp [ns] as recorded, c_d [m/s, m/s, rad/s], f_c [N, N, N m] (every
    digit a float64 holds) and the clutch (1: held, nothing felt)."""
    with path.open("w", encoding="utf-8") as f:
        f.write(FELT_HEADER + "\n")
        rows = zip(
            res.pose_t_s.tolist(), res.pose_ns.tolist(), res.c_d_held.tolist(),
            res.felt.tolist(), res.clutch.tolist(), strict=True,
        )  # fmt: skip
        for t, ns, c, fc, idx in rows:
            values = ",".join(repr(float(v)) for v in (*c, *fc))
            f.write(f"{t:.9f},{ns},{values},{int(idx)}\n")


def _write_segments(path: Path, res: OpenLoopResult) -> None:
    """The final stack, and the stack each time it changed (a new sweep), in odom [m]."""
    changes, last = [], None
    for t, seg in zip(res.solve_t_s.tolist(), res.segments_at_solve, strict=True):
        if seg is not last:
            changes.append({"t_s": t, "segments": np.asarray(seg).tolist()})
            last = seg
    doc = {
        "frame": ODOM_FRAME,
        "t0_ns": res.t0_ns,  # t_s is the time since this stamp [s]
        "columns": ["x1_m", "y1_m", "x2_m", "y2_m"],
        "final": np.asarray(res.segments).tolist(),
        "changes": changes,
    }
    # Plain lists and json.dumps: segments are finite, and the walk of json_safe is slow on
    # the tens of thousands of stacks of a long bag.
    path.write_text(json.dumps(doc, allow_nan=False) + "\n", encoding="utf-8")


def _write_bag(sink: BagSink, bag: Path, res: OpenLoopResult) -> int:
    """Copy every message of ``bag`` as recorded, then add the replay's topics."""
    reader = open_reader(bag)
    try:
        for c in reader.connections:
            if c.topic not in _ADDED:
                sink.add_topic(c.topic, c.msgtype, msgdef=c.msgdef.data, digest=c.digest)
        for topic in _ADDED:
            sink.add_topic(topic, TOPICS[topic])
        count = 0
        it = reader.messages()
        while True:
            try:
                conn, ns, raw = next(it)
            except StopIteration:
                break
            except Exception as exc:  # a chunk of a topic the replay did not read is corrupt
                raise BagError(
                    f"{bag}: cannot be copied past message {count} (truncated or corrupt): {exc}"
                ) from None
            if conn.topic not in _ADDED:
                sink.write(conn.topic, ns, raw)
                count += 1
    finally:
        reader.close()
    m = sink.messages
    obstacle_markers = ObstacleMarkers(m)
    for k, s in enumerate(res.solve_ns.tolist()):
        status = status_diagnostics(
            m, s, int(res.status[k]), float(res.solve_ms[k]), int(res.active_constraints[k])
        )
        model = obstacle_markers.update(s, res.points[k], res.segments_at_solve[k])
        msgs = [
            ("/mpc/predicted_path", m.path(s, ODOM_FRAME, res.predicted[k])),
            ("/mpc/status", status),
        ]
        if model is not None:
            msgs.append(("/mpc/obstacles", model))
        for topic, msg in msgs:
            sink.write(topic, s, m.serialize(msg, TOPICS[topic]))
            count += 1
    for s, f in zip(res.pose_ns.tolist(), res.felt, strict=True):
        msg = m.wrench(s, ODOM_FRAME, f)
        sink.write("/haptic/felt_wrench", s, m.serialize(msg, TOPICS["/haptic/felt_wrench"]))
        count += 1
    return count


def replay_bag(
    bag: str | Path,
    out: Path,
    params: SystemParams,
    assist: Assistance,
    options: ReplayOptions,
    *,
    preset: str,
    progress: Callable[[float], None] | None = None,
) -> dict[str, Any]:
    """Replay ``bag`` into the (fresh, empty) folder ``out``; return the summary written.

    Raises
    ------
    BagError
        A topic is missing or of the wrong type, stamps go back, or the bag is truncated.
    """
    bag_path = Path(bag)
    rec: Recording = read_recording(
        bag_path,
        params,
        pose_topic=options.pose_topic,
        sonar_topic=options.sonar_topic,
        force_topic=options.force_topic,
        cmd_topic=options.cmd_topic,
        clutch_topic=options.clutch_topic,
    )
    res = run_open_loop(rec, params, assist, progress=progress)
    is_ros1 = bag_path.is_file()
    fmt: BagFormat = "ros1" if is_ros1 else "rosbag2-mcap"
    out_bag = out / ("replay.bag" if is_ros1 else "bag")
    with open_bag(out_bag, fmt, option="--out", force=False) as sink:
        n_messages = _write_bag(sink, bag_path, res)
    _write_felt(out / "felt.csv", res)
    _write_segments(out / "segments.json", res)
    stats = solve_statistics(res)
    (out / "solves.json").write_text(json_text(stats), encoding="utf-8")
    plot_replay(rec, res, out / "replay.png", title=f"{bag_path.name}: {assist.name} open loop")
    duration_s = (int(rec.pose_ns[-1]) - int(rec.pose_ns[0])) * 1e-9
    summary = {
        "version": __version__,
        "bag": str(bag_path),
        "assist": assist.name,
        "preset": preset,
        "topics": {
            "pose": options.pose_topic,
            "sonar": options.sonar_topic,
            "force": rec.force_topic,
            "clutch": rec.clutch_topic,
        },
        "force": {
            "topic": rec.force_topic,
            "source": "recorded" if rec.force_recorded else "from cmd_vel",
        },
        "force_source": rec.force_source,
        "t0_ns": rec.t0_ns,  # felt.csv's and segments.json's t_s count from this stamp
        "notes": list(rec.notes),
        "duration_s": duration_s,
        "poses": len(rec.pose_ns),
        "clutch_poses": int(res.clutch.sum()),
        "sweeps": len(rec.sweep_ns),
        "solves": stats["solves"],
        "felt_force_max": np.abs(res.felt).max(axis=0) if res.felt.size else None,
        "realtime_factor": duration_s / res.wall_time_s if res.wall_time_s > 0 else math.inf,
        "output_bag": out_bag.name,
        "output_bag_messages": n_messages,
        "params": params_to_dict(params),
    }
    (out / "replay.json").write_text(json_text(summary), encoding="utf-8")
    return summary
