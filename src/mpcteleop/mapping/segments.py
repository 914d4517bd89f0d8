"""The ``explaining`` segment extractor: a segment map that explains its echoes, without copies.

Named for what sets it apart from Table 5.3: each echo is first *explained* (it joins the
segment whose line accounts for it, which then grows only by contiguous support) and what
is explained never votes again; the rest follows from that (no near-copies, no chords).
It is the extractor of ``mpcteleop lines``; the loop keeps Table 5.3 (``presets``).

Table 5.3 [thesis] (:mod:`mpcteleop.mapping.hough`) pushes a segment from any cell holding
NThr points within LThr of each other, clears only that cell (E24) and never checks that the
points are contiguous: on real data it stacks near-copies, and chords that cross rooms and
corners. This extractor keeps the thesis's incremental use (echoes arrive one sweep at a
time, the map is always current) and its resolutions (Res_theta, NThr), and follows the
line-extraction practice compared by Nguyen et al. (2007) and the sonar model of Tardós et
al. (2002). Each echo, in order:

1. **explained?** If its reflection point (the point of its arc, in the beam cone, that a
   wall of that line would have returned; ``_segment_kernel``) lies within ``fit_tol_m`` of
   a segment's line and on the segment or at most ``max_gap_m`` beyond an end, it joins
   that segment (the smallest residual wins): the segment's weighted least-squares line is
   updated and an end that it passes moves to it. A segment thus only grows by contiguous
   support, and what it explains never votes again (unlike line 35 of Table 5.3, E24).
2. **otherwise buffered, and a seed**: the echo enters a bounded ring of unexplained echoes
   and votes, as in a Hough transform restricted to its own curve (5.6), for the lines
   through it at every Res_theta: each collects the weights of the buffered echoes on it
   within ``fit_tol_m`` and ``seed_window_m``. The heaviest line with NThr echoes is refined
   (gather its echoes in the whole buffer, weighted total least squares, gather again: the
   "Hough, then least squares" of Nguyen et al., 2007), its echoes are sorted along it and
   split wherever two consecutive ones are more than ``max_gap_m`` apart, and each run of
   NThr or more becomes a segment; its echoes leave the buffer.
3. **merge**: a segment that is new, whose end moved, or whose refitted line drifted since
   its last check (an end shifted by a quarter of ``merge_dist_m``, or the line turned by a
   quarter of ``merge_angle_deg``) merges with every segment within ``merge_angle_deg`` and
   ``merge_dist_m`` that overlaps it or lies within ``max_gap_m`` along it (pooled
   sufficient statistics: the union's least-squares line). The drift check matters on
   long logs: interior support turns a line without moving an end, and two lines of one
   wall that a check left apart can converge later (the near-copies of a log otherwise).

End points are always the projections of the extreme supporting points on the fitted line.
Each echo is weighted by its range and incidence uncertainty (``_segment_kernel``), and the
**confidence** of a segment is its weighted support (in head-on echoes at 1 m); the support
count and the weighted RMS residual are kept beside it.

Without origins the echoes are bare points (a laser point, a point of unknown source): the
reflection point is the point itself and every weight is 1. With a beam cone of width 0 and
origins (a laser) the weight still accounts for incidence.

Memory and determinism: the buffer holds ``buffer_echoes`` echoes (the oldest is dropped),
the segment rows at most ``max_segments`` (rows freed by merges are compacted; when all are
live the least confident segment is dropped). The result depends only on the parameters and
the order of the echoes, not on how they are split into calls.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError
from ..geometry import FloatArray
from ..params import MapperParams
from . import _segment_detect as _d
from . import _segment_kernel as _k

__all__ = ["SegmentExtractor"]

_ROWS0 = 256  # initial segment rows, doubled up to max_segments
_KMAX = 64  # buffered echoes a seed votes with (the most recent near it)
# A segment's line that turned or shifted by this share of the merge tolerances since its
# last merge check is checked again: a pair left apart by a check can come within the
# tolerances only by a drift of each that stays below it.
_DRIFT_SHARE = 0.25


class SegmentExtractor:
    """Incremental line-segment extractor with duplicate suppression; module notes.

    Parameters
    ----------
    params : ``n_thr`` (NThr), ``res_theta_deg`` (Res_theta) and the explaining extractor's
        parameters of :class:`~mpcteleop.params.MapperParams`
    beam_width_deg : full width of the beam cone [deg]: 30 for the P3-DX sonars, 0 for a
        laser
    max_incidence_deg : incidence [deg] beyond which a surface returns no echo (60 for the
        simulated sonar; 90 accepts any surface facing the sensor)
    """

    __slots__ = ("_settings", "be", "bi", "cnt", "params", "sf", "si")

    def __init__(
        self, params: MapperParams, *, beam_width_deg: float = 0.0, max_incidence_deg: float = 90.0
    ) -> None:
        n_theta = round(180.0 / params.res_theta_deg)
        if n_theta < 1 or abs(n_theta * params.res_theta_deg - 180.0) > 1e-6:
            raise ConfigError(
                f"res_theta_deg must divide 180 degrees, got {params.res_theta_deg!r}"
            )
        if not (math.isfinite(beam_width_deg) and 0.0 <= beam_width_deg < 180.0):
            raise ConfigError(f"beam_width_deg must be in [0, 180), got {beam_width_deg!r}")
        if not (math.isfinite(max_incidence_deg) and 0.0 < max_incidence_deg <= 90.0):
            raise ConfigError(f"max_incidence_deg must be in (0, 90], got {max_incidence_deg!r}")
        self.params = params
        theta = np.arange(n_theta) * (math.pi / n_theta)
        half = math.radians(beam_width_deg) / 2.0
        self._settings = _d.DetectSettings(
            tol=float(params.fit_tol_m), gap=float(params.max_gap_m),
            win=float(params.seed_window_m),
            sin_merge=math.sin(math.radians(params.merge_angle_deg)),
            merge_dist=float(params.merge_dist_m),
            sin_drift=math.sin(math.radians(params.merge_angle_deg) * _DRIFT_SHARE),
            drift_m=float(params.merge_dist_m) * _DRIFT_SHARE,
            cone=_k.Cone(math.cos(half), math.sin(half), math.cos(math.radians(max_incidence_deg))),
            noise=_k.RangeNoise(float(params.range_std_m), float(params.range_std_per_m),
                                math.radians(params.bearing_std_deg)),
            n_thr=int(params.n_thr), kmax=_KMAX, cos_t=np.cos(theta), sin_t=np.sin(theta),
        )  # fmt: skip
        self.reset()

    # ----------------------------------------------------------------- queries
    def _live(self) -> NDArray[np.bool_]:
        n = int(self.cnt[_d.C_NSEG])
        return np.asarray(self.si[:n, _k.I_ALIVE] == 1)

    @property
    def n_segments(self) -> int:
        """Live segments."""
        return int(self._live().sum())

    @property
    def n_explained(self) -> int:
        """Echoes that joined an existing segment on arrival."""
        return int(self.cnt[_d.C_EXPLAINED])

    @property
    def n_buffered(self) -> int:
        """Echoes that no segment explained on arrival (they entered the buffer)."""
        return int(self.cnt[_d.C_BUFFERED])

    def segments(self) -> FloatArray:
        """The live segments: (S, 4) rows ``x1, y1, x2, y2`` [m], in order of their rows."""
        n = int(self.cnt[_d.C_NSEG])
        return np.array(self.sf[:n][self._live(), _k.F_X : _k.F_X + 4])

    def confidence(self) -> FloatArray:
        """(S,) weighted support of each segment of :meth:`segments` (head-on echoes at 1 m)."""
        n = int(self.cnt[_d.C_NSEG])
        return np.array(self.sf[:n][self._live(), _k.F_W])

    def support(self) -> NDArray[np.int64]:
        """(S,) number of echoes supporting each segment of :meth:`segments`."""
        n = int(self.cnt[_d.C_NSEG])
        return np.array(self.si[:n][self._live(), _k.I_COUNT])

    def residual_rms(self) -> FloatArray:
        """(S,) weighted RMS distance of the supporting echoes from each segment's line [m]."""
        n = int(self.cnt[_d.C_NSEG])
        return np.array(self.sf[:n][self._live(), _k.F_RMS])

    def segments_with_confidence(self, min_confidence: float = 0.0) -> FloatArray:
        """(S', 5) rows ``x1, y1, x2, y2, confidence`` of the segments at or above it."""
        out = np.column_stack((self.segments(), self.confidence()))
        return np.asarray(out[out[:, 4] >= min_confidence])

    def memory_bytes(self) -> int:
        """Bytes held by the state arrays."""
        return sum(int(a.nbytes) for a in (self.cnt, self.sf, self.si, self.be, self.bi))

    # ----------------------------------------------------------------- updates
    def warmup(self) -> None:
        """Compile (or load) every kernel of the updates, on a scratch extractor of the same
        settings: echoes with origins along a wall, then bare points, and a row compaction."""
        scratch = SegmentExtractor(self.params)
        scratch._settings = self._settings  # the same beam cone
        wall = np.column_stack((np.linspace(-1.0, 1.0, 40), np.full(40, 1.0)))
        scratch.add_points(wall, wall - np.array([0.0, 1.0]))
        scratch.add_points(wall + np.array([0.0, 1.0]))
        scratch._make_rows()

    def reset(self) -> None:
        """Forget every segment and buffered echo."""
        p = self.params
        self.cnt = np.zeros(_d.N_COUNTERS, np.int64)
        self.cnt[_d.C_HINT] = -1
        rows = min(_ROWS0, p.max_segments)
        self.sf = np.zeros((rows, _k.NF))
        self.si = np.zeros((rows, _k.NI), np.int64)
        self.be = np.zeros((p.buffer_echoes, 7))
        self.bi = np.zeros((p.buffer_echoes, 2), np.int64)

    def add_points(self, points: FloatArray, origins: FloatArray | None = None) -> int:
        """Feed echoes in order; return the change in the number of live segments.

        Parameters
        ----------
        points : (N, 2) echo positions in the world frame [m]; rows with a NaN (no echo)
            are skipped
        origins : (N, 2) where each echo's beam starts [m] (the transducer, or the robot
            centre under the thesis placement E13), or None for bare points
        """
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        E = np.zeros((p.shape[0], 7))
        E[:, 0:2] = p
        if origins is not None:
            o = np.asarray(origins, dtype=np.float64).reshape(-1, 2)
            if o.shape != p.shape:
                raise ValueError(f"origins {o.shape} do not match points {p.shape}")
            d = p - o
            r = np.hypot(d[:, 0], d[:, 1])
            ok = r > 1e-9
            E[:, 2:4] = o
            E[ok, 4] = r[ok]
            E[ok, 5:7] = d[ok] / r[ok, None]
        E = np.ascontiguousarray(E[np.isfinite(E).all(axis=1)])
        before = self.n_segments
        i = 0
        while True:
            rows, buf = _k.Rows(self.sf, self.si), _d.Buffer(self.be, self.bi)
            i, status = _d.process_echoes(E, i, self._settings, self.cnt, rows, buf)
            if status == _d.DONE:
                break
            self._make_rows()
        return self.n_segments - before

    def _make_rows(self) -> None:
        """Room for one detection: compact freed rows, grow, or drop the least confident."""
        n = int(self.cnt[_d.C_NSEG])
        live = self._live()
        room = self.be.shape[0] // self.params.n_thr + 1
        if int(live.sum()) + room > self.params.max_segments:
            order = np.lexsort((np.arange(n), self.sf[:n, _k.F_W]))  # weakest, then oldest
            drop = order[live[order]][: int(live.sum()) + room - self.params.max_segments]
            live[drop] = False
        keep = np.flatnonzero(live)
        rows = self.sf.shape[0]
        while keep.size + room > rows:
            rows *= 2
        rows = max(rows, keep.size + room)
        sf, si = np.zeros((rows, _k.NF)), np.zeros((rows, _k.NI), np.int64)
        sf[: keep.size], si[: keep.size] = self.sf[keep], self.si[keep]
        self.sf, self.si = sf, si
        self.cnt[_d.C_NSEG] = keep.size
        self.cnt[_d.C_HINT] = -1
