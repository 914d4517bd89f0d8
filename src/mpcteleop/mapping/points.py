"""Point memory of the point-based MPC: the world points of the last n_sample sweeps, (4.17).

Each sonar sweep gives one world point per transducer by (4.15)/(5.5), or a NaN row where the
transducer heard no echo (4.16). The memory keeps the last ``n_sample`` sweeps in a ring
buffer of fixed size, so pushing is O(number of beams) and the memory never grows.
"""

from __future__ import annotations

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

    __slots__ = ("n_beams", "n_sample", "state")

    def __init__(self, params: MapperParams | int, n_beams: int | None = None) -> None:
        n_sample = params if isinstance(params, int) else params.n_sample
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

    def push(self, sweep_points: FloatArray) -> None:
        """Store one sweep, dropping the oldest when ``n_sample`` are stored.

        Parameters
        ----------
        sweep_points : (n_beams, 2) world points [m] of one sweep, NaN rows for no echo
        """
        p = np.asarray(sweep_points, dtype=float)
        if self.state.buffer is None and p.ndim == 2 and p.shape[0] >= 1:
            self.n_beams = p.shape[0]
            self.state.buffer = np.full((self.n_sample, p.shape[0], 2), np.nan)
        s = self.state
        if s.buffer is None or p.shape != s.buffer.shape[1:]:
            want = "(n_beams, 2)" if s.buffer is None else f"({s.buffer.shape[1]}, 2)"
            raise ValueError(f"a sweep must have shape {want}, got {p.shape}")
        # A row with any non-finite coordinate is no echo: store it as all-NaN.
        s.buffer[s.head] = np.where(np.isfinite(p).all(axis=1, keepdims=True), p, np.nan)
        s.head = (s.head + 1) % self.n_sample
        s.count = min(s.count + 1, self.n_sample)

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
