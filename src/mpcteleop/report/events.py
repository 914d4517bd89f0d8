"""Detect the thesis's events in a trace: push-backs and corrective torques.

The thesis describes its experiments by events (chapter 6): "a large corrective action ...
push back the robot" (a virtual force opposing the operator's), and "a negative virtual
torque ... kept the robot away from the adjacent wall". These are found in the felt force
f_c (3.24) of a trace as episodes where the condition holds for at least ``min_s``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from ..sim.trace import Trace
from .metrics import cos_nu

__all__ = ["EVENT_KINDS", "Episode", "ThesisEvent", "detect", "match"]

EventKind = Literal["push-back", "negative torque"]
PUSH_N = 0.5  # planar felt force that counts as a push [N]
TORQUE_NM = 0.03  # felt torque that counts as a corrective turn [N m]
EVENT_KINDS: dict[str, str] = {
    "push-back": f"planar |f_c| above {PUSH_N} N opposing the operator's force (cos nu < 0)",
    "negative torque": f"f_c torque below -{TORQUE_NM} N m (clockwise: a right turn)",
}


@dataclass(frozen=True)
class ThesisEvent:
    """An event the thesis reports in one of its experiments, to compare with the detected ones.

    Attributes
    ----------
    kind : 'push-back' or 'negative torque' (see :data:`EVENT_KINDS`)
    t_s : when the thesis reports it [s]
    figure : the figure that shows it
    """

    kind: EventKind
    t_s: float  # when the thesis reports it [s]
    figure: str  # where


@dataclass(frozen=True)
class Episode:
    """A stretch of a trace where one event condition held (see :data:`EVENT_KINDS`).

    Attributes
    ----------
    kind : 'push-back' or 'negative torque'
    start_s, end_s : times of its first and last tick [s]
    peak : largest planar |f_c| [N] of a push-back; most negative f_c torque [N m] of a
        negative-torque episode
    """

    kind: EventKind
    start_s: float
    end_s: float
    peak: float  # largest |f_c| (planar [N]) or most negative torque [N m]


def _episodes(flag: np.ndarray, t: np.ndarray, min_ticks: int) -> list[tuple[int, int]]:
    f = np.concatenate([[False], flag.astype(bool), [False]])
    starts = np.flatnonzero(f[1:] & ~f[:-1])
    ends = np.flatnonzero(~f[1:] & f[:-1])
    return [(int(a), int(b)) for a, b in zip(starts, ends, strict=True) if b - a >= min_ticks]


def detect(trace: Trace, min_s: float = 0.1, merge_s: float = 1.0) -> list[Episode]:
    """Episodes of push-back and negative torque, in time order.

    Episodes of one kind closer than ``merge_s`` are merged (one corrective action often
    flickers at the solve rate).
    """
    t = trace["t"]
    f_c = trace["f_c"]
    min_ticks = max(1, round(min_s / trace.dt_s))
    planar = np.linalg.norm(f_c[:, :2], axis=1)
    opposing = cos_nu(
        np.c_[f_c[:, :2], np.zeros(len(t))], np.c_[trace["f_m"][:, :2], np.zeros(len(t))]
    )
    flags: dict[EventKind, tuple[np.ndarray, np.ndarray]] = {
        "push-back": ((planar > PUSH_N) & (np.nan_to_num(opposing) < 0.0), planar),
        "negative torque": (f_c[:, 2] < -TORQUE_NM, -f_c[:, 2]),
    }
    out: list[Episode] = []
    for kind, (flag, size) in flags.items():
        merged: list[list[int]] = []
        for a, b in _episodes(flag, t, min_ticks):
            if merged and t[a] - t[merged[-1][1] - 1] < merge_s:
                merged[-1][1] = b
            else:
                merged.append([a, b])
        for a, b in merged:
            peak = float(size[a:b].max())
            out.append(
                Episode(kind, float(t[a]), float(t[b - 1]), peak if kind == "push-back" else -peak)
            )
    return sorted(out, key=lambda e: e.start_s)


def match(
    events: list[ThesisEvent], episodes: list[Episode], tolerance_s: float = 3.0
) -> list[tuple[ThesisEvent, Episode | None]]:
    """Pair each thesis event with the nearest detected episode of its kind within tolerance."""
    pairs: list[tuple[ThesisEvent, Episode | None]] = []
    for ev in events:
        same = [e for e in episodes if e.kind == ev.kind]
        best = min(same, key=lambda e: abs(e.start_s - ev.t_s), default=None)
        if best is not None and abs(best.start_s - ev.t_s) > tolerance_s:
            best = None
        pairs.append((ev, best))
    return pairs
