"""What the page is sent: the world once, then frames built from snapshots.

Numbers are rounded to what the page can show (0.1 mm, 1 mN), which keeps a frame near
half a kilobyte. The parts that change at the sonar and solve rate (echoes, obstacle points
and segments, the predicted path) ride only on the frames where they changed.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..avoidance.base import STATUS_NAMES
from ..params import SystemParams
from ..sim.snapshot import Snapshot
from ..sim.watchdog import HOLD_NAMES
from ..sim.world import World

__all__ = ["frame", "world_message"]


def _r(a: np.ndarray | float, digits: int = 4) -> Any:
    """Rounded plain numbers; NaN becomes None (JSON null)."""
    if isinstance(a, float):
        return round(a, digits) if math.isfinite(a) else None
    return [_r(float(v), digits) if np.ndim(v) == 0 else _r(v, digits) for v in a]


def world_message(world: World, label: str, assist: str, params: SystemParams) -> dict[str, Any]:
    """The world and the constants the page draws with."""
    return {
        "type": "world",
        "world": label,
        "assist": assist,
        "walls": _r(np.asarray(world.walls, dtype=float).reshape(-1, 4)),
        "path": None if world.path is None else _r(np.asarray(world.path, dtype=float)),
        "radius_m": params.robot.radius_m,
        "sonar_units": [list(u) for u in params.sonar.units],  # x [m], y [m], heading [deg]
        "sonar_range_m": params.sonar.max_range_m,
        "beam_deg": params.sonar.beam_width_deg,
        "workspace": list(params.master.workspace),
        "scaling": list(params.teleop.scaling),
    }


def frame(
    snap: Snapshot, session: dict[str, Any], last_sweep: int, last_solve: int
) -> dict[str, Any]:
    """The frame of ``snap`` plus the session's state; heavy parts if they changed since the
    sweep ``last_sweep`` and the solve ``last_solve``."""
    out: dict[str, Any] = {
        "type": "frame",
        "t": round(snap.t_s, 3),
        "x_s": _r(snap.x_s),
        "xd_s": _r(snap.xd_s),
        "x_h": _r(snap.x_h, 5),
        "f_m": _r(snap.f_m, 3),
        "f_c": _r(snap.f_c, 3),
        "status": STATUS_NAMES.get(snap.status, str(snap.status)),
        "solve_ms": round(snap.solve_ms, 2),
        "contacts": snap.contacts,
        "contact": snap.in_contact,
        "hold": HOLD_NAMES.get(snap.hold, str(snap.hold)),
        "clutch": snap.clutch,
        "monitor": round(snap.monitor, 3),  # below 1: the collision monitor limits the speed
        **session,
    }
    if snap.sweep != last_sweep:
        out["sonar"] = _r(snap.sonar_points, 3)
    if snap.solves != last_solve:
        out["points"] = _r(snap.points, 3)
        out["segments"] = _r(snap.segments, 3)
        out["predicted"] = _r(snap.predicted[:, :2], 3)
    return out
