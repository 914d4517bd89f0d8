"""What the loop records: per-tick rows, per-sweep and per-solve rows, and the trace arrays.

The per-tick arrays are preallocated for a run of known length; a run of open length (the
cockpit) grows them by doubling, and may keep only its last ``keep_ticks`` rows to bound
memory (the ticks before ``base`` are then gone, and no trace can be assembled).
"""

from __future__ import annotations

import numpy as np

from ..geometry import FloatArray, point_segment_distance
from ..params import SystemParams
from .world import World

__all__ = ["Recorder", "assemble", "clearance"]

_ROWS = {
    "t": (),
    "x_s": (3,),
    "xd_s": (3,),
    "x_m": (3,),
    "x_h": (3,),
    "f_m": (3,),
    "f_c": (3,),
    "c_d": (3,),
    "qd_s_des": (2,),
    "monitor": (),
}
_FLAGS = {"collision": bool, "clutch": bool, "hold": np.int8}


class Recorder:
    """Per-tick arrays (the trace's ``t`` ... ``hold``, ``monitor``) and the rows of sweeps
    and solves.

    Parameters
    ----------
    capacity : ticks to preallocate (a run's length, or a starting size)
    keep_ticks : None keeps every tick; otherwise at least the last ``keep_ticks`` are kept
        when the arrays would grow (older rows are dropped, ``base`` advances)
    """

    def __init__(self, capacity: int, keep_ticks: int | None = None) -> None:
        self.keep_ticks = keep_ticks
        self.base = 0  # the tick of row 0
        self.arrays: dict[str, np.ndarray] = {}
        for name, shape in _ROWS.items():
            self.arrays[name] = np.zeros((max(capacity, 1), *shape))
        for name, dtype in _FLAGS.items():
            self.arrays[name] = np.zeros(max(capacity, 1), dtype=dtype)
        self.sonar_t: list[float] = []
        self.sonar_range: list[FloatArray] = []
        self.sonar_points: list[FloatArray] = []
        self.mpc_rows: list[tuple[float, int, float, int, FloatArray]] = []

    def row(self, n: int) -> int:
        """The row of tick ``n`` (ticks are recorded in order), making room for it."""
        i = n - self.base
        size = self.arrays["t"].shape[0]
        if i >= size:
            keep = self.keep_ticks
            if keep is not None and i >= 2 * keep:
                # Fresh arrays, never a shift in place: an assistance may hold a view of
                # an earlier force window.
                drop = i - keep
                self.arrays = {k: v[drop:].copy() for k, v in self.arrays.items()}
                self.base += drop
                i -= drop
                size = self.arrays["t"].shape[0]
            if i >= size:
                self.arrays = {k: _grown(v, 2 * size) for k, v in self.arrays.items()}
        return i

    def window(self, name: str, lo: int, hi: int) -> np.ndarray:
        """Rows of ticks ``[lo, hi)`` of ``name``; ``lo`` must be kept."""
        return self.arrays[name][lo - self.base : hi - self.base]

    def ticks(self, n: int) -> dict[str, np.ndarray]:
        """The first ``n`` ticks of every per-tick array (views)."""
        if self.base != 0:
            raise RuntimeError("the recorder dropped early ticks; it holds no whole run")
        return {k: v[:n] for k, v in self.arrays.items()}


def _grown(a: np.ndarray, size: int) -> np.ndarray:
    out = np.zeros((size, *a.shape[1:]), dtype=a.dtype)
    out[: a.shape[0]] = a
    return out


def assemble(rec: Recorder, n: int, world: World, params: SystemParams) -> dict[str, np.ndarray]:
    """The trace's arrays (see :mod:`.trace`) from the first ``n`` recorded ticks."""
    n_units = len(params.sonar.units)
    k = params.mpc.horizon_steps
    arrays = rec.ticks(n)
    rows = rec.mpc_rows
    arrays["clearance"] = clearance(arrays["x_s"][:, :2], world.walls) - params.robot.radius_m
    arrays.update(
        {
            "sonar_t": np.asarray(rec.sonar_t, dtype=float),
            "sonar_range": np.asarray(rec.sonar_range, dtype=float).reshape(-1, n_units),
            "sonar_points": np.asarray(rec.sonar_points, dtype=float).reshape(-1, n_units, 2),
            "walls": np.asarray(world.walls, dtype=float).reshape(-1, 4),
            "mpc_t": np.array([r[0] for r in rows], dtype=float),
            "mpc_status": np.array([r[1] for r in rows], dtype=np.int8),
            "mpc_solve_ms": np.array([r[2] for r in rows], dtype=float),
            "mpc_active_constraints": np.array([r[3] for r in rows], dtype=np.int32),
            "mpc_predicted": np.array([pad_prediction(r[4], k) for r in rows], dtype=float).reshape(
                -1, k, 3
            ),
        }
    )
    if world.path is not None:
        arrays["path"] = np.asarray(world.path, dtype=float)
    return arrays


def pad_prediction(pred: FloatArray, k: int) -> FloatArray:
    """A predicted path as (k, 3), NaN-padded (an assistance that predicts nothing)."""
    out = np.full((k, 3), np.nan)
    p = np.asarray(pred, dtype=float).reshape(-1, 3)[:k]
    out[: p.shape[0]] = p
    return out


def clearance(xy: FloatArray, walls: FloatArray, chunk: int = 1024) -> FloatArray:
    """Distance from each robot centre to the nearest wall [m].

    Chunked, and exact culling per chunk: no point of a chunk is nearer to its nearest wall
    than ``d(p0) + extent``, so farther walls are skipped.
    """
    if walls.shape[0] == 0:
        return np.full(xy.shape[0], np.inf)
    out = np.empty(xy.shape[0])
    for lo in range(0, xy.shape[0], chunk):
        block = xy[lo : lo + chunk]
        d0 = point_segment_distance(block[:1], walls)[0]
        extent = float(np.hypot(*(block - block[0]).T).max())
        candidates = walls[d0 <= d0.min() + 2.0 * extent + 1e-9]
        out[lo : lo + chunk] = point_segment_distance(block, candidates).min(axis=1)
    return out
