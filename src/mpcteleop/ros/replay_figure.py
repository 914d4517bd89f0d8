"""The figure of a replay: the recorded path with the final segments, and the felt force."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from ..report.plots import draw_segments
from .bag_reader import Recording
from .open_loop import OpenLoopResult

__all__ = ["plot_replay"]


def plot_replay(rec: Recording, res: OpenLoopResult, path: Path, title: str) -> Path:
    """Left: recorded path and final segments (world frame); right: f_c per axis over time."""
    fig, (ax_map, ax_f) = plt.subplots(1, 2, figsize=(11, 4.5))
    ax_map.plot(rec.pose[:, 0], rec.pose[:, 1], color="tab:blue", lw=1.5, label="recorded path")
    draw_segments(ax_map, res.segments, "segments")
    ax_map.set_aspect("equal", adjustable="datalim")
    ax_map.set_xlabel("x [m]")
    ax_map.set_ylabel("y [m]")
    ax_map.legend(loc="best", fontsize=8)
    t = (res.pose_ns - res.pose_ns[0]) * 1e-9
    for j, name in enumerate(("f_c,x [N]", "f_c,y [N]", "f_c,θ [N m]")):
        ax_f.plot(t, res.felt[:, j], lw=1, label=name)
    ax_f.set_xlabel("t [s]")
    ax_f.set_ylabel("felt force")
    ax_f.legend(loc="best", fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
