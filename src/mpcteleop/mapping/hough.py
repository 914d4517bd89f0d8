"""Incremental Hough segment extractor of Table 5.3 with the end points of Table 5.2.

Points arrive one by one (or a sweep at a time) and the stack of segments is updated after
each, in real time, as in section 5.3 of the thesis:

1. a point within ``membership_tol_m`` of a stored segment is discarded (line 1, E11),
   measured by the exact point-segment distance (5.13) with the r of Appendix A (E10);
2. otherwise its curve rho = x cos(theta) + y sin(theta) (5.6) votes in one cell per theta
   bin, and each cell keeps the state of lines 6-29 (accumulator, first points P1 and P2,
   end points LE and RE with the slack variables Ld and Rd of Table 5.2, E12), accepting a
   vote only if it extends the cell's segment by less than LThr (lines 11 and 19, E11);
3. the cell with the largest accumulator over all cells (line 31, E11) is pushed onto the
   stack as ``[LE, RE]`` once it holds NThr points, and cleared.

Conventions
-----------
Theta is sampled at ``k * Res_theta``, k = 0 .. n_theta - 1, spanning [0, pi); rho is signed,
measured from the world origin, and binned by rounding to the nearest multiple of Res_rho,
so cell (k, j) holds the lines with theta = k Res_theta and rho in ((j - 1/2), (j + 1/2))
Res_rho. The rho range is unbounded, so the accumulator is a sparse hash of the cells hit.

Memory policy
-------------
The accumulator holds at most ``max_cells`` cells. When a new point could overflow it, every
cell not hit by any of the last H = max_cells / (4 n_theta) points that voted (182 with the
defaults) is evicted, except the cells that have reached NThr and wait for line 31. Each
vote touches n_theta cells, so at most a quarter of the table survives and evictions are
rare (every 550 voting points at worst, when every point is new). An evicted cell had
missed the last H votes, so it rarely matters: a wall that keeps being seen keeps its
cells alive (with the thesis's 8 sonars, H votes span at least 23 sweeps, 4.6 s, and about
100 sweeps in the freiburg-079 replay). The stack is the output
and is kept whole, as in the thesis; it grows only when a new wall is found.

Duplicates
----------
Line 35 clears cell* only. The cells of the neighbouring theta bins (and rho bins) hold many
of the same points, and once cell* is pushed they reach NThr with the next points that are
not on the new segment, pushing near-copies of it: on dense laser data a wall comes out as
many overlapping short segments. That is the thesis's algorithm and the default; the
``clear_explained`` option withdraws the votes the new segment explains, as the progressive
probabilistic Hough transform (Matas et al., 2000) does after each detection.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError
from ..geometry import FloatArray
from ..params import MapperParams
from . import _hough_kernel as _k
from . import _stack_grid as _g

__all__ = ["HoughMapper", "HoughState", "table52_end_points"]

IntArray = NDArray[np.int64]

_STACK0 = 256  # initial stack capacity [segments], doubled when full
_GRID0 = 4096  # initial grid hash capacity [grid cells], doubled when half full
_ENTRIES0 = 8192  # initial (grid cell, segment) entries, doubled when full


def table52_end_points(points: FloatArray) -> tuple[FloatArray, FloatArray]:
    """End points LE, RE of a set of points forming a line, Table 5.2 [thesis]; see E12.

    Prod_i = (P_i - P1) . (P2 - P1), unnormalised; RE is the first point with the largest
    Prod among P2 (Prod = Rd = |P2 - P1|^2) and P3..Pn, LE the first with the smallest Prod
    among P1 (Prod = Ld = 0) and P3..Pn. That is the loop of Step 2 written with argmax and
    argmin: its strict comparisons keep the earliest point on ties, as argmax does.

    Parameters
    ----------
    points : (n, 2) [m], n >= 2, in the order they were observed

    Returns
    -------
    LE, RE : (2,) each [m]
    """
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    if p.shape[0] < 2:
        raise ValueError("Table 5.2 needs at least two points")
    prod = (p - p[0]) @ (p[1] - p[0])
    right = np.concatenate((prod[1:2], prod[2:]))  # candidates P2, P3, ..., Pn
    left = np.concatenate((np.zeros(1), prod[2:]))  # candidates P1, P3, ..., Pn
    i_r = int(np.argmax(right))
    i_l = int(np.argmin(left))
    re = p[1] if i_r == 0 else p[i_r + 1]
    le = p[0] if i_l == 0 else p[i_l + 1]
    return le.copy(), re.copy()


def _empty_cells(table_size: int) -> IntArray:
    cint = np.zeros((table_size, 3), np.int64)
    cint[:, 0] = _g.EMPTY
    return cint


@dataclass(slots=True)
class HoughState:
    """The explicit state of a :class:`HoughMapper`; see ``_hough_kernel`` for the layout."""

    cnt: IntArray
    cint: IntArray
    cf: FloatArray
    ready: IntArray
    segs: FloatArray
    skeys: IntArray
    gkeys: IntArray
    ghead: IntArray
    eseg: IntArray
    enext: IntArray

    @classmethod
    def empty(cls, table_size: int) -> HoughState:
        """A state with no cells, segments or grid entries, and ``table_size`` slots (a power of
        two) in the cell hash table."""
        return cls(
            cnt=np.zeros(_g.N_COUNTERS, np.int64),
            cint=_empty_cells(table_size),
            cf=np.zeros((table_size, 10)),
            ready=np.zeros(table_size, np.int64),
            segs=np.zeros((_STACK0, 4)),
            skeys=np.zeros(_STACK0, np.int64),
            gkeys=np.full(_GRID0, _g.EMPTY, np.int64),
            ghead=np.full(_GRID0, -1, np.int64),
            eseg=np.zeros(_ENTRIES0, np.int64),
            enext=np.zeros(_ENTRIES0, np.int64),
        )

    def cells(self) -> _k.Cells:
        """The accumulator's arrays, as the kernels take them."""
        return _k.Cells(self.cnt, self.cint, self.cf, self.ready)

    def stack(self) -> _g.Stack:
        """The stack and its grid, as the kernels take them (the arrays of now: they are
        replaced when they grow)."""
        return _g.Stack(self.segs, self.skeys, self.cnt, self.gkeys, self.ghead, self.eseg,
                        self.enext)  # fmt: skip

    def nbytes(self) -> int:
        """Bytes held by the state arrays."""
        return sum(int(getattr(self, f).nbytes) for f in self.__slots__)


class HoughMapper:
    """The incremental line-segment extractor of Table 5.3 [thesis]; see E9-E12.

    Parameters
    ----------
    params : NThr (``n_thr``), LThr (``l_thr_m``), Res_rho, Res_theta (Table 6.2) and the
        line-1 tolerance ``membership_tol_m`` (E11)
    max_cells : most accumulator cells held at once (memory policy in the module notes);
        the default, 65536, is about 15 MB of state and about 700 points' worth of fresh
        cells at 90 theta bins
    grid_cell_m : side of the uniform grid that indexes the stack for line 1 [m]; it changes
        speed only, never the result
    clear_explained : False (the thesis) clears only cell* at line 35. True also clears the
        cells on the curves of cell*'s LE, RE, P1 and P2 whose own LE and RE lie within
        ``membership_tol_m`` of the new segment: their votes are explained by it. Without
        this, on dense data the neighbouring theta cells, which hold the same points, push
        near-copies of each segment at the next points (see the module notes).

    Notes
    -----
    Res_theta must divide 180 degrees. Each point costs one hash look-up per theta bin and
    a look-up of the stored segments near it; see ``benchmarks/bench_hough.py``.
    """

    __slots__ = (
        "_settings",
        "clear_explained",
        "grid_cell_m",
        "max_cells",
        "n_theta",
        "params",
        "state",
    )

    def __init__(
        self,
        params: MapperParams,
        *,
        max_cells: int = 65536,
        grid_cell_m: float = 1.0,
        clear_explained: bool = False,
    ) -> None:
        n_theta = round(180.0 / params.res_theta_deg)
        if n_theta < 1 or abs(n_theta * params.res_theta_deg - 180.0) > 1e-6:
            raise ConfigError(
                f"res_theta_deg must divide 180 degrees, got {params.res_theta_deg!r}"
            )
        if not (isinstance(max_cells, int) and max_cells >= 16 * n_theta):
            raise ConfigError(f"max_cells must be an integer >= {16 * n_theta}, got {max_cells!r}")
        if not (math.isfinite(grid_cell_m) and grid_cell_m > 0):
            raise ConfigError(f"grid_cell_m must be a positive number, got {grid_cell_m!r}")
        self.params = params
        self.max_cells = max_cells
        self.grid_cell_m = float(grid_cell_m)
        self.clear_explained = bool(clear_explained)
        self.n_theta = n_theta
        theta = np.arange(n_theta) * (math.pi / n_theta)
        self._settings = _k.HoughSettings(
            cos_t=np.cos(theta), sin_t=np.sin(theta), inv_res_rho=1.0 / params.res_rho_m,
            lthr2=float(params.l_thr_m) ** 2, tol=float(params.membership_tol_m),
            cell_m=self.grid_cell_m, n_thr=int(params.n_thr), max_live=max_cells,
            clear_explained=self.clear_explained,
        )  # fmt: skip
        table = 1 << (2 * max_cells - 1).bit_length()  # load factor at most 1/2
        self.state = HoughState.empty(table)

    # ----------------------------------------------------------------- queries
    @property
    def theta_res_rad(self) -> float:
        """Width of a theta bin [rad]."""
        return math.pi / self.n_theta

    @property
    def n_segments(self) -> int:
        """Segments on the stack."""
        return int(self.state.cnt[_g.C_SEGS])

    @property
    def n_cells(self) -> int:
        """Accumulator cells held now (at most ``max_cells``)."""
        return int(self.state.cnt[_g.C_LIVE])

    @property
    def n_voted(self) -> int:
        """Points that passed line 1 and voted."""
        return int(self.state.cnt[_g.C_CLOCK])

    @property
    def n_discarded(self) -> int:
        """Points discarded by line 1 (within the tolerance of a stored segment)."""
        return int(self.state.cnt[_g.C_DISCARDED])

    def segments(self) -> FloatArray:
        """The stack, in push order: (S, 4) rows ``LE_x, LE_y, RE_x, RE_y`` [m], world frame."""
        return self.state.segs[: self.n_segments].copy()

    def segment_lines(self) -> FloatArray:
        """The cell each segment came from: (S, 2) rows ``theta`` [rad], ``rho`` [m].

        theta in [0, pi) and rho are the cell's sample values (module notes), so the true
        line of a segment lies within half a bin of them.
        """
        keys = self.state.skeys[: self.n_segments]
        t = np.mod(keys, self.n_theta)
        rb = (keys - t) // self.n_theta
        return np.column_stack((t * self.theta_res_rad, rb * self.params.res_rho_m))

    def memory_bytes(self) -> int:
        """Bytes held by the state (accumulator, stack and its index)."""
        return self.state.nbytes()

    # ----------------------------------------------------------------- updates
    def warmup(self) -> None:
        """Compile (or load) every kernel of the updates, on a scratch extractor of the same
        settings: points along a wall, an eviction and a re-indexing of the stack."""
        scratch = HoughMapper(
            self.params, max_cells=16 * self.n_theta, grid_cell_m=self.grid_cell_m,
            clear_explained=self.clear_explained,
        )  # fmt: skip
        wall = np.column_stack((np.full(40, 1.0), np.linspace(-1.0, 1.0, 40)))
        scratch.add_points(wall)
        scratch._evict()
        scratch._index_pending()

    def reset(self) -> None:
        """Forget every cell and segment."""
        self.state = HoughState.empty(self.state.cint.shape[0])

    def add_point(self, p: FloatArray) -> bool:
        """Feed one world point (2,) [m]; True if a new segment was pushed."""
        return self.add_points(np.asarray(p, dtype=float).reshape(1, 2)) > 0

    def add_points(self, points: FloatArray) -> int:
        """Feed world points in order, each as by Table 5.3; return the number of new segments.

        Parameters
        ----------
        points : (N, 2) [m], world frame; rows with a NaN (no echo) are skipped
        """
        p = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 2))
        s = self.state
        before = self.n_segments
        i = 0
        while True:
            i, status = _k.process_points(p, i, self._settings, s.cells(), s.stack())
            if s.cnt[_g.C_INDEXED] < s.cnt[_g.C_SEGS]:
                self._index_pending()
            if status == _k.DONE:
                break
            if status == _k.NEED_EVICT:
                self._evict()
            elif status == _k.NEED_STACK:
                self._grow_stack()
        return self.n_segments - before

    # ----------------------------------------------------------------- memory
    def _evict(self) -> None:
        s = self.state
        horizon = self.max_cells // (4 * self.n_theta)  # so the survivors fill <= 1/4
        keep_after = int(s.cnt[_g.C_CLOCK]) - horizon
        _k.rebuild_cells(keep_after, self.params.n_thr, self.n_theta, s.cells())

    def _grow_stack(self) -> None:
        s = self.state
        n = s.segs.shape[0]
        s.segs = np.concatenate((s.segs, np.zeros((n, 4))))
        s.skeys = np.concatenate((s.skeys, np.zeros(n, np.int64)))

    def _index_pending(self) -> None:
        """Put the segments the kernel could not index into the grid, growing it as needed."""
        s = self.state
        tol = self.params.membership_tol_m
        while not _g.register_pending(s.stack(), tol, self.grid_cell_m):
            # Rebuild the grid twice as large and index the whole stack again.
            s.gkeys = np.full(2 * s.gkeys.shape[0], _g.EMPTY, np.int64)
            s.ghead = np.full(s.gkeys.shape[0], -1, np.int64)
            s.eseg = np.zeros(2 * s.eseg.shape[0], np.int64)
            s.enext = np.zeros(s.eseg.shape[0], np.int64)
            s.cnt[_g.C_INDEXED] = 0
            s.cnt[_g.C_ENTRIES] = 0
            s.cnt[_g.C_GLIVE] = 0
