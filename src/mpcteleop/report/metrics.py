"""Metrics of one run, computed from its trace alone (the ``metrics.json`` of ``simulate``)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..avoidance.base import Status
from ..sim.trace import Trace
from .held import held_metrics

__all__ = ["FORCE_ACTIVE_N", "cos_nu", "lateral_velocity", "run_metrics", "tracking_error"]

FORCE_ACTIVE_N = 0.1  # |f_c| above which the assistance counts as intervening [N]


def lateral_velocity(trace: Trace) -> np.ndarray:
    """Velocity across the robot's heading, ``-xd sin(theta) + yd cos(theta)`` (3.1) [m/s]."""
    th = trace["x_s"][:, 2]
    xd = trace["xd_s"]
    return np.asarray(-xd[:, 0] * np.sin(th) + xd[:, 1] * np.cos(th))


def tracking_error(trace: Trace) -> np.ndarray:
    """Planar tracking error ``|X_s - k_p X_m|`` of (3.8), per tick [m]."""
    kp = np.asarray(trace.manifest["params"]["teleop"]["scaling"])
    e = trace["x_s"][:, :2] - kp[:2] * trace["x_m"][:, :2]
    return np.asarray(np.hypot(e[:, 0], e[:, 1]))


def cos_nu(f_c: np.ndarray, f_m: np.ndarray) -> np.ndarray:
    """cos of the angle between the felt force and the hand force, (4.19); NaN if either is 0."""
    num = (f_c * f_m).sum(axis=1)
    den = np.linalg.norm(f_c, axis=1) * np.linalg.norm(f_m, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, num / den, np.nan)


def _rising_edges(flag: np.ndarray) -> int:
    f = flag.astype(bool)
    return int(np.count_nonzero(f[1:] & ~f[:-1]) + (1 if f.size and f[0] else 0))


def _number(value: Any) -> float:
    """A manifest number as a float; NaN where it is absent or null (a saved manifest holds
    null for what was not finite)."""
    return float("nan") if value is None else float(value)


def run_metrics(trace: Trace) -> dict[str, Any]:
    """The metrics of one run; see the README for each key's meaning and unit.

    A metric that has no finite value is None (JSON ``null``): ``min_clearance_m`` in a
    world without walls, ``realtime_factor`` when the loop took no measurable time.
    """
    m = trace.manifest
    dt = trace.dt_s
    collision = trace["collision"].astype(bool)
    free = ~collision & ~trace["clutch"].astype(bool)
    xy = trace["x_s"][:, :2]
    f_c = trace["f_c"]
    f_c_norm = np.linalg.norm(f_c, axis=1)
    active = f_c_norm > FORCE_ACTIVE_N
    cos = cos_nu(f_c, trace["f_m"])
    cos_active = cos[active & np.isfinite(cos)]  # cos nu is undefined where f_m = 0
    solve_ms = trace["mpc_solve_ms"]
    status = trace["mpc_status"]
    track = tracking_error(trace)
    # The collision monitor's interventions (a trace recorded before it has no column).
    limited = trace["monitor"] < 1.0 if "monitor" in trace else np.zeros(0, dtype=bool)
    out: dict[str, Any] = {
        "scenario": m.get("scenario"),
        "assist": m.get("assist"),
        "operator": m.get("operator"),
        "seed": m.get("seed"),
        "collisions": _rising_edges(collision),
        "contact_time_s": float(collision.sum() * dt),
        "min_clearance_m": float(np.min(trace["clearance"])),
        "path_length_m": float(np.hypot(*np.diff(xy, axis=0).T).sum()),
        "duration_s": float(m.get("duration_s", len(trace["t"]) * dt)),
        "tracking_rms_m": float(np.sqrt(np.mean(track[free] ** 2))) if free.any() else 0.0,
        "realtime_factor": _number(m.get("realtime_factor")),
        "max_lateral_velocity_m_s": float(np.max(np.abs(lateral_velocity(trace)))),
        "f_c_mean_n": float(f_c_norm.mean()),
        "f_c_p95_n": float(np.percentile(f_c_norm, 95)),
        "intervention_time_s": float(active.sum() * dt),
        "cos_nu_mean_active": float(cos_active.mean()) if cos_active.size else None,
        "operator_effort_n": float(np.linalg.norm(trace["f_m"][:, :2], axis=1).mean()),
        **held_metrics(trace),
        "monitor_limited_s": float(limited.sum() * dt),
        "monitor_onsets": _rising_edges(limited),
        "mpc_solves": int(solve_ms.size),
        "mpc_infeasible": int(np.count_nonzero(status == Status.SOFT)),
        "mpc_failed": int(np.count_nonzero((status == Status.FAILED) | (status == Status.LATE))),
        "mpc_solve_ms_p50": float(np.percentile(solve_ms, 50)) if solve_ms.size else 0.0,
        "mpc_solve_ms_p99": float(np.percentile(solve_ms, 99)) if solve_ms.size else 0.0,
        "mpc_active_constraints_mean": (
            float(trace["mpc_active_constraints"].mean()) if solve_ms.size else 0.0
        ),
    }
    return {k: None if isinstance(v, float) and not math.isfinite(v) else v for k, v in out.items()}
