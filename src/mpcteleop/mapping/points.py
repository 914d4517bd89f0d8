"""Point memory of the point-based MPC: the world points of the last n_sample sweeps, (4.17).

Each sonar sweep gives one world point per transducer by (4.15)/(5.5), or a NaN row where the
transducer heard no echo (4.16). The memory keeps the last ``n_sample`` sweeps in a ring
buffer of fixed size, so pushing is O(number of beams) and the memory never grows.

Pose gate (E27, off under the thesis preset). (4.17) forgets by time: a robot held still
beside a wall it can only see edge-on (a door jamb: no echo beyond 60 degrees of incidence)
forgets it n_sample T_s after it last saw it, and the MPC then lets the operator's push
creep it into the jamb. With a gate, a sweep taken close to where the newest stored sweep
was taken (within ``memory_gate_m`` and ``memory_gate_deg``) refreshes that sweep's echoing
beams instead of pushing out the oldest: the memory holds the last n_sample places the
robot looked from. Driving at 0.25 m/s with 5 Hz sweeps moves 5 cm a sweep, so at the
default gate it forgets as (4.17) does; standing still, it does not forget. The world is
taken to be static meanwhile (so is it in the thesis's memory, for n_sample T_s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from ..geometry import FloatArray
from ..params import MapperParams

__all__ = ["PointMemory", "PointMemoryState"]


@dataclass(slots=True)
class PointMemoryState:
    """The explicit state of a :class:`PointMemory`.

    Attributes
    ----------
    buffer : (n_sample, n_beams, 2) world points [m] of the stored sweeps, NaN for no echo;
        slot ``head`` is the next to be written (the oldest once the buffer is full). None
        until the first sweep when the number of beams is taken from it.
    head : index of the slot the next sweep goes to
    count : number of sweeps stored, at most n_sample
    """

    buffer: FloatArray | None
    head: int = 0
    count: int = 0
    anchor: FloatArray | None = None  # pose (3,) where the newest stored sweep was taken


class PointMemory:
    """The last ``n_sample`` sweeps of world points, (4.17) [thesis].

    Parameters
    ----------
    params : mapper parameters, of which ``n_sample`` sweeps are kept (Table 6.2: 30, i.e.
        6 s at T_s = 0.2 s); a plain integer is taken as ``n_sample``
    n_beams : points per sweep (8 front sonars of the P3-DX); None takes it from the first
        sweep pushed

    Notes
    -----
    (4.17) concatenates the sweeps from t - (n_sample - 1) T_s to t; :meth:`points` keeps
    that order (oldest first, and within a sweep the transducer order), dropping the no-echo
    rows, so it returns at most ``n_sample * n_beams`` points.
    """

    __slots__ = ("gate_m", "gate_rad", "n_beams", "n_sample", "state")

    def __init__(self, params: MapperParams | int, n_beams: int | None = None) -> None:
        n_sample = params if isinstance(params, int) else params.n_sample
        gate_m, gate_deg = (
            (0.0, 0.0)
            if isinstance(params, int)
            else (params.memory_gate_m, params.memory_gate_deg)
        )
        self.gate_m = gate_m
        self.gate_rad = math.radians(gate_deg)
        if isinstance(n_sample, bool) or not (isinstance(n_sample, int) and n_sample >= 1):
            raise ConfigError(f"n_sample must be an integer >= 1, got {n_sample!r}")
        if n_beams is not None and not (isinstance(n_beams, int) and n_beams >= 1):
            raise ConfigError(f"n_beams must be an integer >= 1, got {n_beams!r}")
        self.n_sample = n_sample
        self.n_beams = n_beams
        self.state = PointMemoryState(buffer=None)
        if n_beams is not None:
            self.state.buffer = np.full((n_sample, n_beams, 2), np.nan)

    def __len__(self) -> int:
        """Number of sweeps stored."""
        return self.state.count

    def clear(self) -> None:
        """Forget every sweep."""
        if self.state.buffer is not None:
            self.state.buffer.fill(np.nan)
        self.state.head = 0
        self.state.count = 0
        self.state.anchor = None

    def push(self, sweep_points: FloatArray, pose: FloatArray | None = None) -> None:
        """Store one sweep, dropping the oldest when ``n_sample`` are stored; under a pose
        gate, a sweep from within the gate of the newest one refreshes it instead (E27).

        Parameters
        ----------
        sweep_points : (n_beams, 2) world points [m] of one sweep, NaN rows for no echo
        pose : (3,) robot pose [m, m, rad] at the sweep; without it every sweep is stored
        """
        p = np.asarray(sweep_points, dtype=float)
        if self.state.buffer is None and p.ndim == 2 and p.shape[0] >= 1:
            self.n_beams = p.shape[0]
            self.state.buffer = np.full((self.n_sample, p.shape[0], 2), np.nan)
        s = self.state
        if s.buffer is None or p.shape != s.buffer.shape[1:]:
            want = "(n_beams, 2)" if s.buffer is None else f"({s.buffer.shape[1]}, 2)"
            raise ValueError(f"a sweep must have shape {want}, got {p.shape}")
        echo = np.isfinite(p).all(axis=1, keepdims=True)
        if pose is not None and self._within_gate(np.asarray(pose, dtype=float)):
            newest = s.buffer[(s.head - 1) % self.n_sample]
            newest[:] = np.where(echo, p, newest)  # a beam that heard nothing keeps its echo
            return
        # A row with any non-finite coordinate is no echo: store it as all-NaN.
        s.buffer[s.head] = np.where(echo, p, np.nan)
        s.head = (s.head + 1) % self.n_sample
        s.count = min(s.count + 1, self.n_sample)
        s.anchor = None if pose is None else np.array(pose, dtype=float)

    def _within_gate(self, pose: FloatArray) -> bool:
        a = self.state.anchor
        if a is None or self.gate_m <= 0 or self.gate_rad <= 0 or self.state.count == 0:
            return False
        if not np.all(np.isfinite(pose)):
            return False
        turn = abs(math.remainder(float(pose[2] - a[2]), math.tau))
        return bool(np.hypot(pose[0] - a[0], pose[1] - a[1]) < self.gate_m and turn < self.gate_rad)

    def sweeps(self) -> FloatArray:
        """The stored sweeps, oldest first: (count, n_beams, 2) [m], NaN for no echo."""
        s = self.state
        if s.buffer is None:
            return np.zeros((0, 0, 2))
        if s.count < self.n_sample:
            return s.buffer[: s.count].copy()
        return np.concatenate((s.buffer[s.head :], s.buffer[: s.head]), axis=0)

    def points(self) -> FloatArray:
        """The finite points of the stored sweeps, oldest first, (4.17): (P, 2) [m]."""
        flat = self.sweeps().reshape(-1, 2)
        return np.ascontiguousarray(flat[np.isfinite(flat[:, 0])])
