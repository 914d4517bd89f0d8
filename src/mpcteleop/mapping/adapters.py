"""The obstacle models as the loop uses them: push a sweep, read points or segments.

An assistance declares the model it needs (``obstacles`` of
:class:`~mpcteleop.avoidance.base.Assistance`); :func:`make_obstacle_model` builds it.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from ..geometry import FloatArray
from ..params import SystemParams
from .hough import HoughMapper
from .points import PointMemory

__all__ = ["ObstacleModelAdapter", "PointsModel", "SegmentsModel", "make_obstacle_model"]


class ObstacleModelAdapter(Protocol):
    def warmup(self) -> None:
        """Compile (or load) the kernels of :meth:`push`; the loop calls it before its clock
        starts."""

    def push(self, sweep_points: FloatArray) -> None: ...
    def points(self) -> FloatArray: ...
    def segments(self) -> FloatArray: ...


class PointsModel:
    """The point memory (4.17) of the last ``n_sample`` sweeps."""

    def __init__(self, params: SystemParams) -> None:
        self.memory = PointMemory(params.mapper, n_beams=len(params.sonar.units))

    def warmup(self) -> None:
        return None  # plain numpy: nothing compiled

    def push(self, sweep_points: FloatArray) -> None:
        self.memory.push(sweep_points)

    def points(self) -> FloatArray:
        return self.memory.points()

    def segments(self) -> FloatArray:
        return np.zeros((0, 4))


class SegmentsModel:
    """The incremental Hough extractor (Table 5.3); non-finite points (no echo) are skipped."""

    def __init__(self, params: SystemParams) -> None:
        self.mapper = HoughMapper(params.mapper)

    def warmup(self) -> None:
        self.mapper.warmup()

    def push(self, sweep_points: FloatArray) -> None:
        finite = sweep_points[np.all(np.isfinite(sweep_points), axis=1)]
        if finite.shape[0]:
            self.mapper.add_points(finite)

    def points(self) -> FloatArray:
        return np.zeros((0, 2))

    def segments(self) -> FloatArray:
        return self.mapper.segments()


def make_obstacle_model(kind: str, params: SystemParams) -> PointsModel | SegmentsModel | None:
    """The model for an assistance's ``obstacles``: 'points', 'segments', or None ('none')."""
    if kind == "points":
        return PointsModel(params)
    if kind == "segments":
        return SegmentsModel(params)
    return None
