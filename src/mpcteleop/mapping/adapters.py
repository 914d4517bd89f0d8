"""The obstacle models as the loop uses them: push a sweep, read points or segments.

An assistance declares the model it needs (``obstacles`` of
:class:`~mpcteleop.avoidance.base.Assistance`); :func:`make_obstacle_model` builds it.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Protocol

import numpy as np

from ..geometry import FloatArray, point_segment_distance
from ..params import SystemParams
from ..sonar import transducer_poses, world_points
from .carve import carve_segments
from .hough import HoughMapper
from .points import PointMemory
from .segments import SegmentExtractor
from .support import EchoCells, split_unsupported

__all__ = ["ObstacleModelAdapter", "PointsModel", "SegmentsModel", "make_obstacle_model"]


class ObstacleModelAdapter(Protocol):
    """What the loop needs of an obstacle model: push each sweep, read points or segments."""

    def warmup(self) -> None:
        """Compile (or load) the kernels of :meth:`push`; the loop calls it before its clock
        starts."""

    def push(self, sweep_points: FloatArray, pose: FloatArray | None = None) -> None:
        """Feed one sweep: (n_units, 2) world points [m], NaN rows for no echo; ``pose`` (3,)
        [m, m, rad] the robot pose at the sweep, if known."""

    def points(self) -> FloatArray:
        """(P, 2) obstacle points [m] for a point-based assistance; empty if the model has none."""

    def segments(self) -> FloatArray:
        """(S, 4) obstacle segments ``x1, y1, x2, y2`` [m]; empty if the model has none."""


class PointsModel:
    """The point memory (4.17) of the last ``n_sample`` sweeps."""

    def __init__(self, params: SystemParams) -> None:
        self.memory = PointMemory(params.mapper, n_beams=len(params.sonar.units))

    def warmup(self) -> None:
        """Nothing to compile: the point memory is plain numpy."""
        return None  # plain numpy: nothing compiled

    def push(self, sweep_points: FloatArray, pose: FloatArray | None = None) -> None:
        """Store the sweep in the point memory (4.17); ``pose`` is not needed by it."""
        self.memory.push(sweep_points)

    def points(self) -> FloatArray:
        """(P, 2) finite points of the stored sweeps [m], oldest first (4.17)."""
        return self.memory.points()

    def segments(self) -> FloatArray:
        """Always empty, (0, 4): the point memory has no segments."""
        return np.zeros((0, 4))


class SegmentsModel:
    """The segment extractor chosen by ``params.mapper.extractor``.

    'thesis' is the incremental Hough extractor of Table 5.3 as printed; 'explaining' the
    :class:`~mpcteleop.mapping.segments.SegmentExtractor`, told the beam cone and, when
    :meth:`push` gets the robot pose, where each echo's beam starts (the transducer under
    the ``sensor`` placement, the robot centre under ``thesis``, E13), and handing out only
    the segments whose confidence reaches ``min_confidence``. Segments are in the frame of
    the echoes, so under the thesis placement they sit where (4.15) puts the echoes.
    Non-finite points (no echo) are skipped. With ``mapper.carve`` the beams of the last
    ``carve_sweeps`` sweeps carve the segments handed out (:mod:`.carve`, E25); with
    ``mapper.support_gap_m`` their stretches no echo supports are cut out (:mod:`.support`,
    E34). With
    ``mapper.echo_points`` the recent echoes no handed segment explains are handed out too,
    as zero-length segments (see :class:`~mpcteleop.params.MapperParams`).
    """

    def __init__(self, params: SystemParams) -> None:
        self.mapper: HoughMapper | SegmentExtractor
        self._units = transducer_poses(params.sonar.units)
        self._mode = params.sonar.mode
        self._min_confidence = params.mapper.min_confidence
        if params.mapper.extractor == "explaining":
            self.mapper = SegmentExtractor(
                params.mapper,
                beam_width_deg=params.sonar.beam_width_deg,
                max_incidence_deg=min(90.0, params.sonar.max_incidence_deg),
            )
        else:
            self.mapper = HoughMapper(params.mapper)
        m = params.mapper
        self._carve = m.carve
        self._carve_args = (
            math.radians(m.carve_half_angle_deg),
            math.radians(params.sonar.max_incidence_deg),
            m.carve_range_tol_m,
        )
        self._beams: deque[FloatArray] = deque(maxlen=m.carve_sweeps)  # rows ox, oy, ux, uy, R
        self._handed: FloatArray | None = None  # what segments() hands out, per sweep
        kept = m.n_sample if m.echo_sweeps is None else m.echo_sweeps
        self._echoes = PointMemory(kept, n_beams=len(self._units)) if m.echo_points else None
        self._explained_m = m.echo_explained_m
        self._near_m = m.echo_near_m
        self._robot_xy: FloatArray | None = None  # at the latest sweep with a pose
        self._gap_m = m.support_gap_m
        self._cells = (
            EchoCells(m.support_cell_m, m.support_sweeps) if m.support_gap_m is not None else None
        )

    def warmup(self) -> None:
        """Compile (or load) the kernels of the chosen extractor."""
        self.mapper.warmup()

    def push(self, sweep_points: FloatArray, pose: FloatArray | None = None) -> None:
        """Feed one sweep (n_units, 2) [m], NaN for no echo; ``pose`` (3,) at the sweep."""
        pts = np.asarray(sweep_points, dtype=float).reshape(-1, 2)
        finite = np.all(np.isfinite(pts), axis=1)
        if self._cells is not None:
            self._cells.add(pts[finite])  # a sweep without echoes ages the window too
            self._handed = None
        if self._echoes is not None and pts.shape[0] == self._units.shape[0]:
            self._echoes.push(pts)  # a sweep without echoes ages the memory too (4.17)
            self._handed = None
            if pose is not None:
                self._robot_xy = np.asarray(pose, dtype=float)[:2].copy()
        if not finite.any():
            return  # nothing new for the extractor or the carving
        self._handed = None
        origins = None
        if pose is not None and pts.shape[0] == self._units.shape[0]:
            origins = world_points(pose, np.zeros(pts.shape[0]), self._units, self._mode)
            if self._carve:
                self._beams.append(_beams(origins[finite], pts[finite]))
            origins = origins[finite]
        if isinstance(self.mapper, HoughMapper):
            self.mapper.add_points(pts[finite])
        else:
            self.mapper.add_points(pts[finite], origins)

    def points(self) -> FloatArray:
        """Always empty, (0, 2): the segment models hand out segments only."""
        return np.zeros((0, 2))

    def segments(self) -> FloatArray:
        """(S, 4) segments [m] for the MPC (the confident ones under 'explaining'; carved when
        ``mapper.carve``, cut where unsupported with ``mapper.support_gap_m``; followed by the
        unexplained echoes when ``mapper.echo_points``)."""
        if not (self._carve or self._echoes is not None or self._cells is not None):
            return self.stored()
        if self._handed is None:  # once per sweep: the loop asks at every solve
            segs = self.stored()
            if self._carve:
                beams = np.vstack(self._beams) if self._beams else np.zeros((0, 5))
                segs = carve_segments(
                    segs, beams[:, :2], beams[:, 2:4], beams[:, 4], *self._carve_args
                )
            if self._cells is not None and self._gap_m is not None:
                segs = split_unsupported(segs, self._cells, self._gap_m)
            if self._echoes is not None:
                segs = np.vstack([segs, _unexplained(self._near(), segs, self._explained_m)])
            self._handed = segs
        return self._handed.copy()

    def _near(self) -> FloatArray:
        """The remembered echoes (P, 2) within ``echo_near_m`` of the robot (all without
        that limit or before the first pose)."""
        pts = self._echoes.points() if self._echoes is not None else np.zeros((0, 2))
        if self._near_m is None or self._robot_xy is None:
            return pts
        d = pts - self._robot_xy
        return pts[d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] <= self._near_m * self._near_m]

    def stored(self) -> FloatArray:
        """(S, 4) segments [m] of the extractor (the confident ones under 'explaining')."""
        if isinstance(self.mapper, HoughMapper):
            return self.mapper.segments()
        return self.mapper.segments_with_confidence(self._min_confidence)[:, :4].copy()

    def confidence(self) -> FloatArray:
        """(S,) confidence of each segment of :meth:`stored` (NThr-reached: inf, thesis)."""
        if isinstance(self.mapper, HoughMapper):
            return np.full(self.mapper.n_segments, np.inf)
        return self.mapper.segments_with_confidence(self._min_confidence)[:, 4].copy()


def _unexplained(echoes: FloatArray, segments: FloatArray, tol_m: float) -> FloatArray:
    """The echoes (P, 2) farther than ``tol_m`` from every segment, as zero-length
    segments (Q, 4) [m]."""
    if segments.shape[0] and echoes.shape[0]:
        echoes = echoes[point_segment_distance(echoes, segments).min(axis=1) > tol_m]
    return np.hstack([echoes, echoes])


def _beams(origins: FloatArray, echoes: FloatArray) -> FloatArray:
    """Rows (origin x, y, unit axis x, y, range) of beams that echoed [m]."""
    v = echoes - origins
    r = np.hypot(v[:, 0], v[:, 1])
    ok = r > 1e-9
    return np.column_stack([origins[ok], v[ok] / r[ok, None], r[ok]])


def make_obstacle_model(kind: str, params: SystemParams) -> PointsModel | SegmentsModel | None:
    """The model for an assistance's ``obstacles``: 'points', 'segments', or None ('none')."""
    if kind == "points":
        return PointsModel(params)
    if kind == "segments":
        return SegmentsModel(params)
    return None
