"""The figure analogues of chapter 6, drawn from traces (Agg backend).

- :func:`trajectory_figure`: Figs 6.2, 6.7, 6.12 (trajectory, sonar points, segments, f_c)
- :func:`forces_figure`: Figs 6.3, 6.8, 6.13 (operator and virtual force per axis)
- :func:`cos_nu_figure`: Figs 6.4, 6.9, 6.14 (interference, cos nu)
- :func:`tracking_figure`: Figs 6.5, 6.10, 6.15 (master/slave position tracking)
- :func:`prediction_figure`: Fig 6.11 (5-step prediction vs the position 5 samples later)
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from ..sim.trace import Trace
from .metrics import FORCE_ACTIVE_N, cos_nu
from .plots import draw_world

__all__ = [
    "cos_nu_figure",
    "forces_figure",
    "mark_events",
    "prediction_figure",
    "prediction_pairs",
    "tracking_figure",
    "trajectory_figure",
]

AXES = ("x [N]", "y [N]", "torque [N m]")


def _save(fig: Figure, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def mark_events(ax: Axes, times: Sequence[float]) -> None:
    """Shade the thesis's event times, to compare with the simulated ones."""
    for t in times:
        ax.axvline(t, color="tab:red", lw=0.8, ls=":", alpha=0.8)


def trajectory_figure(assisted: Trace, unassisted: Trace | None, path: Path, title: str) -> Path:
    """Figs 6.2, 6.7, 6.12: the world, sonar points, segments, path and f_c arrows of the
    assisted run, with the unassisted trajectory and its contacts; saved as ``path``, returned."""
    fig, ax = plt.subplots(figsize=(8, 6.5))
    draw_world(ax, assisted, arrows=True)
    if unassisted is not None:
        xy = unassisted["x_s"][:, :2]
        ax.plot(xy[:, 0], xy[:, 1], color="tab:gray", lw=1.0, ls="-.", label="no assistance")
        hit = unassisted["collision"].astype(bool)
        if hit.any():
            ax.scatter(
                xy[hit, 0],
                xy[hit, 1],
                s=10,
                color="black",
                marker="x",
                zorder=5,
                label="contact (no assistance)",
            )
    ax.set_title(title)
    ax.legend(loc="best", fontsize=7)
    return _save(fig, path)


def _per_axis(
    path: Path,
    title: str,
    t: np.ndarray,
    solid: tuple[np.ndarray, str],
    dashed: tuple[np.ndarray, str],
    ylabels: Sequence[str],
    events: Sequence[float] = (),
) -> Path:
    """One panel per column of two signals over time: ``solid`` and ``dashed`` (values, label)."""
    fig, axes = plt.subplots(len(ylabels), 1, figsize=(9, 2.4 * len(ylabels) - 0.2), sharex=True)
    for i, ax in enumerate(axes):
        ax.plot(t, solid[0][:, i], color="tab:blue", lw=1.2, label=solid[1])
        ax.plot(t, dashed[0][:, i], color="tab:orange", lw=1.0, ls="--", label=dashed[1])
        ax.set_ylabel(ylabels[i])
        ax.grid(alpha=0.3)
        mark_events(ax, events)
    axes[0].legend(loc="best", fontsize=8)
    axes[0].set_title(title)
    axes[-1].set_xlabel("t [s]")
    return _save(fig, path)


def forces_figure(trace: Trace, path: Path, title: str, events: Sequence[float] = ()) -> Path:
    """Figs 6.3, 6.8, 6.13: hand force f_m and felt force f_c per axis [N, N, N m] over time,
    the thesis's ``events`` [s] marked; saved as ``path``, returned."""
    return _per_axis(
        path,
        title,
        trace["t"],
        (trace["f_m"], "f_m (operator)"),
        (trace["f_c"], "f_c (virtual)"),
        AXES,
        events,
    )


def cos_nu_figure(trace: Trace, path: Path, title: str, events: Sequence[float] = ()) -> Path:
    """Figs 6.4, 6.9, 6.14: cos nu (4.19) between f_c and f_m over time, highlighted where
    |f_c| exceeds ``FORCE_ACTIVE_N``, the thesis's ``events`` [s] marked; saved as ``path``."""
    t = trace["t"]
    c = cos_nu(trace["f_c"], trace["f_m"])
    active = np.linalg.norm(trace["f_c"], axis=1) > FORCE_ACTIVE_N
    fig, ax = plt.subplots(figsize=(9, 3.2))
    ax.plot(t, c, color="tab:gray", lw=0.6, label="cos nu")
    ax.plot(
        t[active],
        c[active],
        ".",
        color="tab:purple",
        ms=2,
        label=f"cos nu while |f_c| > {FORCE_ACTIVE_N} N",
    )
    mark_events(ax, events)
    ax.set_ylim(-1.05, 1.05)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("cos nu")
    ax.set_title(title)
    ax.legend(loc="lower left", fontsize=8)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def tracking_figure(trace: Trace, path: Path, title: str, events: Sequence[float] = ()) -> Path:
    """Figs 6.5, 6.10, 6.15: slave pose X_s against the scaled master pose k_p X_m per axis
    [m, m, rad], the thesis's ``events`` [s] marked; saved as ``path``, returned."""
    kp = np.asarray(trace.manifest["params"]["teleop"]["scaling"])
    return _per_axis(
        path,
        title,
        trace["t"],
        (trace["x_s"], "slave X_s"),
        (kp * trace["x_m"], "master k_p X_m"),
        ("x [m]", "y [m]", "theta [rad]"),
        events,
    )


def prediction_pairs(trace: Trace) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The k-step-ahead predicted pose of each solve and the actual pose k T_s later.

    Returns
    -------
    t_target : (S,) times the predictions are for [s]
    predicted : (S, 3); actual : (S, 3) (solves whose target lies past the run are dropped)
    """
    pred = trace["mpc_predicted"]
    if pred.size == 0:
        return np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3))
    k = pred.shape[1]
    step = float(trace.manifest["params"]["mpc"]["step_s"])
    t_target = trace["mpc_t"] + k * step
    idx = np.round(t_target / trace.dt_s).astype(int)
    ok = (idx < trace["t"].shape[0]) & np.all(np.isfinite(pred[:, -1]), axis=1)
    return t_target[ok], pred[ok, -1], trace["x_s"][idx[ok]]


def prediction_figure(trace: Trace, path: Path, title: str) -> Path:
    """Fig 6.11: the MPC's k-step-ahead predicted position against the position k T_s later,
    per axis [m] (:func:`prediction_pairs`); saved as ``path``, returned."""
    t, predicted, actual = prediction_pairs(trace)
    return _per_axis(
        path,
        title,
        t,
        (actual, "actual, shifted by 5 samples"),
        (predicted, "predicted 5 steps ahead"),
        ("x [m]", "y [m]"),
    )
