"""Figures of a run, drawn from its trace (Agg backend: no screen needed)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes

from ..geometry import split_point_rows
from ..sim.trace import Trace

__all__ = ["draw_segments", "draw_world", "plot_run"]


def draw_segments(ax: Axes, segments: np.ndarray, label: str = "Hough segments") -> None:
    """Obstacle segments (S, 4) [m] as thick green lines, labelled once; zero-length ones
    (echoes handed to the segment MPC as points, ``mapper.echo_points``) as green dots."""
    points, segments = split_point_rows(segments)
    for i, (x1, y1, x2, y2) in enumerate(segments):
        ax.plot([x1, x2], [y1, y2], color="tab:green", lw=3, alpha=0.7,
                label=label if i == 0 else None)  # fmt: skip
    if points.size:
        ax.scatter(points[:, 0], points[:, 1], s=12, color="tab:green", label="unexplained echoes")


def draw_world(ax: Axes, trace: Trace, *, arrows: bool = False) -> None:
    """Walls, intended path, trajectory, sonar points, segments and contact on one axis."""
    walls = trace["walls"]
    for x1, y1, x2, y2 in walls:
        ax.plot([x1, x2], [y1, y2], color="black", lw=1.5, solid_capstyle="round")
    pts = trace["sonar_points"].reshape(-1, 2)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    if pts.size:
        ax.scatter(pts[:, 0], pts[:, 1], s=3, color="tab:orange", alpha=0.5, label="sonar points")
    if "segments" in trace:
        draw_segments(ax, trace["segments"])
    if "path" in trace:
        path = trace["path"]
        ax.plot(path[:, 0], path[:, 1], ls="--", color="tab:gray", lw=1, label="intended path")
    xy = trace["x_s"][:, :2]
    ax.plot(xy[:, 0], xy[:, 1], color="tab:blue", lw=1.5, label="robot")
    ax.plot(*xy[0], marker="o", color="tab:blue")
    hit = trace["collision"].astype(bool)
    if hit.any():
        ax.scatter(xy[hit, 0], xy[hit, 1], s=12, color="tab:red", zorder=5, label="contact")
    if arrows:
        f_c = trace["f_c"][:, :2]
        step = max(1, len(xy) // 150)
        idx = np.arange(0, len(xy), step)
        idx = idx[np.hypot(*f_c[idx].T) > 0.1]
        if idx.size:
            ax.quiver(
                xy[idx, 0],
                xy[idx, 1],
                f_c[idx, 0],
                f_c[idx, 1],
                color="tab:purple",
                angles="xy",
                scale_units="xy",
                scale=20.0,
                width=0.003,
                label="f_c",
            )
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def plot_run(trace: Trace, path: str | Path, title: str | None = None) -> Path:
    """Write a PNG of the run: the world with the trajectory and the sonar points."""
    fig, ax = plt.subplots(figsize=(8, 7))
    draw_world(ax, trace, arrows=True)
    xy = trace["x_s"][:, :2]
    # Frame the robot's neighbourhood, or the whole world when it is room-sized.
    pad = 1.5
    lo = xy.min(axis=0) - pad
    hi = xy.max(axis=0) + pad
    walls = trace["walls"]
    if walls.size:
        wlo = np.minimum(walls[:, :2].min(axis=0), walls[:, 2:].min(axis=0)) - 0.3
        whi = np.maximum(walls[:, :2].max(axis=0), walls[:, 2:].max(axis=0)) + 0.3
        if np.all(whi - wlo < 15.0):
            lo, hi = wlo, whi
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    m = trace.manifest
    ax.set_title(
        title
        or f"{m.get('scenario')}: assist={m.get('assist')}, "
        f"operator={m.get('operator')}, seed={m.get('seed')}"
    )
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out
