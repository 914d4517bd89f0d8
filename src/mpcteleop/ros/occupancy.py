"""The world's walls rasterised into the cells of a ``nav_msgs/OccupancyGrid``.

A cell is the half-open square ``[ox + i r, ox + (i + 1) r) x [oy + j r, oy + (j + 1) r)``;
it is occupied (100) exactly when a point of a wall lies in it (the wall's supercover:
a wall along a grid line marks the cells above or right of the line, one cell thick), and
free (0) otherwise. The grid spans the walls' bounding box and :data:`MARGIN_M` more on
each side; the cells' centres lie on the multiples of the resolution, so that walls given
on round coordinates run through the middle of their cells, not along grid lines where a
reader's rounding (the message's resolution is a float32) would pick the cell beside them.
Every cell of the grid is known (the walls are the whole world); what lies off the grid is
unknown, as ROS reads a map.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..geometry import FloatArray

__all__ = ["FREE", "MARGIN_M", "OCCUPIED", "RESOLUTION_M", "OccupancyRaster", "rasterise_walls"]

RESOLUTION_M = 0.05  # map_server's usual cell [m]; the walls are thinner than any cell
MARGIN_M = 0.5  # free cells around the walls' box [m]: two robot radii
OCCUPIED = 100
FREE = 0
# Cell units: a point within 1e-9 of a cell's lower edge belongs to that cell (0.05 is not
# exact in binary: a wall on a grid line must not mark a cell for one end, not the other).
_EDGE = 1e-9


@dataclass(frozen=True, slots=True)
class OccupancyRaster:
    """Cells of a grid: ``cells[j, i]`` (row j along y, column i along x), int8.

    Attributes
    ----------
    origin_xy_m : the lower-left corner of cell (0, 0) [m]
    resolution_m : the cell's side [m]
    cells : (H, W) :data:`OCCUPIED` or :data:`FREE`
    """

    origin_xy_m: tuple[float, float]
    resolution_m: float
    cells: np.ndarray


def _cells_of(u: FloatArray, v: FloatArray) -> tuple[np.ndarray, np.ndarray]:
    """The columns and rows of points in cell units (floor, half-open cells)."""
    return np.floor(u + _EDGE).astype(np.int64), np.floor(v + _EDGE).astype(np.int64)


def _crossings(a: float, b: float) -> FloatArray:
    """The parameters t in (0, 1) where a + t (b - a) crosses an integer."""
    lo, hi = min(a, b), max(a, b)
    k = np.arange(math.ceil(lo), math.floor(hi) + 1, dtype=float)
    if k.size == 0 or a == b:
        return np.zeros(0)
    t = (k - a) / (b - a)
    return t[(t > 0.0) & (t < 1.0)]


def _supercover(ua: float, va: float, ub: float, vb: float) -> tuple[np.ndarray, np.ndarray]:
    """Every cell holding a point of the segment (ua, va)-(ub, vb), in cell units.

    Between two consecutive grid-line crossings the segment stays in one cell (its
    midpoint's); each crossing point and end point lies in a cell of its own (the one the
    segment enters, or a cell it only touches at a corner).
    """
    ts = np.unique(np.concatenate(([0.0, 1.0], _crossings(ua, ub), _crossings(va, vb))))
    t = np.concatenate((ts, 0.5 * (ts[:-1] + ts[1:])))
    return _cells_of(ua + t * (ub - ua), va + t * (vb - va))


def rasterise_walls(
    walls: FloatArray, resolution_m: float = RESOLUTION_M, margin_m: float = MARGIN_M
) -> OccupancyRaster:
    """The occupancy grid of ``walls`` (W, 4) ``x1, y1, x2, y2`` [m] (see the module).

    With no walls, one free cell at the origin.
    """
    segs = np.asarray(walls, dtype=float).reshape(-1, 4)
    r = float(resolution_m)
    if not len(segs):
        return OccupancyRaster((0.0, 0.0), r, np.zeros((1, 1), dtype=np.int8))
    xy = segs.reshape(-1, 2)
    lo = (np.floor((xy.min(axis=0) - margin_m) / r) - 0.5) * r  # cell centres on k r
    width, height = (int(v) + 1 for v in np.floor((xy.max(axis=0) + margin_m - lo) / r + _EDGE))
    cells = np.full((height, width), FREE, dtype=np.int8)
    for x1, y1, x2, y2 in segs.tolist():
        i, j = _supercover((x1 - lo[0]) / r, (y1 - lo[1]) / r, (x2 - lo[0]) / r, (y2 - lo[1]) / r)
        cells[j, i] = OCCUPIED
    return OccupancyRaster((float(lo[0]), float(lo[1])), r, cells)
