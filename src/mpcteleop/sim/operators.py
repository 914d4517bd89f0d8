"""Simulated operators: the hand that holds the master handle.

Each operator is a block with a step ``view -> action`` once a tick (:class:`Operator`); what
it remembers (its progress, its clutch, its delay line) lives in the object. The hand force is
what the master's F/T sensor reads (f_m). The thesis has no operator model; these are the
project's:

- :class:`PathOperator` wants to follow an intended path of waypoints. A hand impedance
  pulls the handle toward the master pose that a carrot ``lookahead_m`` ahead on the path
  asks for; it perceives the robot ``reaction_delay_s`` late and cannot push beyond its
  force limit. It does not see the walls, so a path cut too close collides unassisted.
- :class:`CarelessOperator` pushes with a constant force straight ahead (in the robot's
  start heading) or toward a target.
- :class:`ReplayOperator` replays a recorded force time series (CSV ``t, f_x, f_y, tau``,
  optionally ``clutch``: a drive recorded in the cockpit, see :func:`write_hand_csv`).

Operators that drive (path, careless) index when the handle nears the workspace edge: they
hold the clutch until the handle is back at the centre.

Until it changes its clutch, the force of a driving operator is a law of the handle, the
robot and its own memory (:class:`~.hand.HandLaw`, compiled in :mod:`.hand`): such an
operator is a :class:`LawOperator`, whose ticks the loop may run compiled, a stretch at a
time (:mod:`.plant`), with the force :meth:`step` would give.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from .._input import MAX_FORCE_N, MAX_REPLAY_TIME_S, MAX_TORQUE_N_M, read_text
from ..errors import FormatError
from ..geometry import FloatArray, robot_to_world
from ..params import OperatorParams
from .hand import (
    LAW_CONSTANT,
    LAW_PATH,
    LAW_PUSH,
    NEVER,
    NO_PATH,
    HandLaw,
    PathPlan,
    delay_push,
    indexing_law,
    law_force,
    path_force,
    path_memory,
    polyline_arclength,
)

__all__ = [
    "CarelessOperator",
    "LawOperator",
    "Operator",
    "OperatorAction",
    "OperatorView",
    "PathOperator",
    "ReplayOperator",
    "read_force_csv",
    "read_hand_csv",
    "write_hand_csv",
]


_Z3 = np.zeros(3)  # the laws' unused vectors (read, never written)


@dataclass(frozen=True, slots=True)
class OperatorView:
    """What the operator perceives at one tick.

    Attributes
    ----------
    t_s : time [s]
    x_h, xd_h : (3,) handle pose and velocity about the workspace centre (proprioception)
    x_s : (3,) the robot pose as seen now (the operator applies its own delay)
    offset : (3,) indexing offset: the master pose the controller uses is ``x_h + offset``
    scaling : (3,) k_p
    workspace : (3,) handle half-range [m, m, rad]
    centred : asks whether the handle is back at the centre (to release the clutch)
    """

    t_s: float
    x_h: FloatArray
    xd_h: FloatArray
    x_s: FloatArray
    offset: FloatArray
    scaling: FloatArray
    workspace: FloatArray
    centred: Callable[[], bool]


@dataclass(frozen=True, slots=True)
class OperatorAction:
    """What the operator does at one tick.

    Attributes
    ----------
    force : (3,) hand force on the handle [N, N, N m] (f_m, as the F/T sensor reads it)
    clutch : whether the clutch is held (indexing: the handle moves without the robot)
    """

    force: FloatArray  # (3,) hand force on the handle [N, N, N m]
    clutch: bool = False


class Operator(Protocol):
    """A simulated (or live) operator: one action a tick from what it perceives."""

    name: str

    def warmup(self) -> None:
        """Compile (or load) the kernels :meth:`step` calls; the loop calls it before its
        clock starts."""

    def step(self, view: OperatorView) -> OperatorAction:
        """The hand force and clutch of this tick, from what the operator perceives in ``view``."""


def _takes_clutch(holding: bool, view: OperatorView, margin: float) -> bool | None:
    """For :meth:`LawOperator.hand_law`: True when the hand holds the clutch at this tick,
    False when it drives, None at the tick it lets go (which :meth:`~Operator.step` does)."""
    if holding:
        return None if view.centred() else True
    return _index_decision(False, view, margin)


@runtime_checkable
class LawOperator(Operator, Protocol):
    """An operator whose force is a :class:`~.hand.HandLaw` until it changes its clutch."""

    def hand_law(self, view: OperatorView) -> HandLaw | None:
        """The law of the force from this tick on, having done what :meth:`step` does at
        this tick outside the law; None (and nothing done) at a tick where the hand lets go
        of the clutch, which :meth:`step` then does."""


def _index_decision(holding: bool, view: OperatorView, margin: float) -> bool:
    """Hold the clutch from the workspace margin until the handle is centred again."""
    if holding:
        return not bool(view.centred())
    x: list[float] = view.x_h.tolist()
    w: list[float] = view.workspace.tolist()
    return abs(x[0]) >= margin * w[0] or abs(x[1]) >= margin * w[1] or abs(x[2]) >= margin * w[2]


class PathOperator:
    """Follows an intended path of waypoints with a hand impedance and a reaction delay.

    The intent (the carrot and the handle pose it asks for) is re-planned every
    ``plan_period_ticks``; the hand impedance acts every tick, as the physical hand does.
    Both are the compiled :func:`~.hand.path_force`, on the memory :attr:`memory`.
    """

    name = "path"

    def __init__(
        self, params: OperatorParams, path: FloatArray, tick_s: float, plan_period_ticks: int = 1
    ) -> None:
        self.params = params
        self.path = np.ascontiguousarray(np.asarray(path, dtype=float).reshape(-1, 2))
        if self.path.shape[0] < 2:
            raise ValueError("an intended path needs at least two waypoints")
        self.s_cum = polyline_arclength(self.path)
        self.plan_period_ticks = plan_period_ticks
        self.memory = path_memory(round(params.reaction_delay_s / tick_s))
        self.holding = False
        self._plan_dt = plan_period_ticks * tick_s
        self._k = np.asarray(params.stiffness, dtype=float)
        self._b = np.asarray(params.damping, dtype=float)
        self._lim = np.asarray(params.force_limit, dtype=float)

    @property
    def progress_m(self) -> float:
        """Arc length of the operator's place on its path [m]."""
        return float(self.memory.progress[0])

    def warmup(self) -> None:
        """Compile (or load) the kernels :func:`~.hand.path_force` and
        :func:`~.hand.delay_push`, on a scratch memory."""
        view = OperatorView(0.0, _Z3, _Z3, _Z3, _Z3, np.ones(3), np.ones(3), lambda: True)
        law = self._law(view)
        scratch = path_memory(self.memory.delay.shape[0] - 1)
        law = law._replace(plan=law.plan._replace(memory=scratch))
        path_force(law, delay_push(scratch, _Z3), _Z3, _Z3, False)

    def step(self, view: OperatorView) -> OperatorAction:
        """The hand impedance's force toward the handle pose that asks for the carrot on the path,
        planned from the delayed robot pose every ``plan_period_ticks``; the clutch held while
        indexing."""
        holding = _index_decision(self.holding, view, self.params.index_margin)
        seen = delay_push(self.memory, view.x_s)
        if holding:
            self.holding = True
            return OperatorAction(force=np.zeros(3), clutch=True)
        replan, self.holding = self.holding, False  # re-plan on letting the clutch go
        return OperatorAction(force=path_force(self._law(view), seen, view.x_h, view.xd_h, replan))

    def hand_law(self, view: OperatorView) -> HandLaw | None:
        """The path law (its re-plans included), or the clutch held until the handle is
        centred."""
        clutch = _takes_clutch(self.holding, view, self.params.index_margin)
        if clutch is None:
            return None
        law = self._law(view)
        if clutch:
            self.holding = True
            return indexing_law(view.workspace, law.plan)
        return law

    def _law(self, view: OperatorView) -> HandLaw:
        plan = PathPlan(  # plain float and int: the compiled kernels' types stay fixed
            True, self.path, self.s_cum, float(self.params.lookahead_m),
            int(self.plan_period_ticks), float(self._plan_dt),
            np.asarray(view.offset, dtype=float), np.asarray(view.scaling, dtype=float),
            self.memory,
        )  # fmt: skip
        index_limit = self.params.index_margin * np.asarray(view.workspace, dtype=float)
        scaling = plan.scaling
        return HandLaw(
            LAW_PATH, NEVER, _Z3, _Z3, self._k, self._b, self._lim, scaling, index_limit, plan
        )

    @property
    def done(self) -> bool:
        """Whether the operator's progress reached the end of the path."""
        return self.progress_m >= float(self.s_cum[-1]) - 1e-6


class CarelessOperator:
    """Pushes with a constant force, straight ahead or toward a target, and never looks."""

    name = "careless"

    def __init__(
        self, params: OperatorParams, start_heading: float, target: FloatArray | None = None
    ) -> None:
        self.params = params
        self.start_heading = start_heading
        self.target = None if target is None else np.asarray(target, dtype=float)
        self.holding = False

    def warmup(self) -> None:
        """Compile (or load) the kernel :func:`law_force`."""
        view = OperatorView(0.0, _Z3, _Z3, _Z3, _Z3, np.ones(3), np.ones(3), lambda: True)
        law_force(self._law(view), _Z3, _Z3, _Z3)

    def step(self, view: OperatorView) -> OperatorAction:
        """The constant push turned to the start heading or toward ``target`` (then with a
        torque that turns the robot there); the clutch held while indexing."""
        self.holding = _index_decision(self.holding, view, self.params.index_margin)
        if self.holding:
            return OperatorAction(force=np.zeros(3), clutch=True)
        return OperatorAction(force=law_force(self._law(view), view.x_s, view.x_h, view.xd_h))

    def hand_law(self, view: OperatorView) -> HandLaw | None:
        """The push of :meth:`step`, or the clutch held until the handle is centred."""
        clutch = _takes_clutch(self.holding, view, self.params.index_margin)
        if clutch is None:
            return None
        self.holding = clutch
        return indexing_law(view.workspace) if clutch else self._law(view)

    def _law(self, view: OperatorView) -> HandLaw:
        p = self.params
        fx, fy, tau = p.push
        index_limit = p.index_margin * np.asarray(view.workspace, dtype=float)
        scaling = np.asarray(view.scaling, dtype=float)
        if self.target is None:
            h = self.start_heading
            wx, wy = robot_to_world(math.cos(h), math.sin(h), fx, fy)
            force = np.array([wx, wy, tau])
            return HandLaw(
                LAW_CONSTANT, NEVER, force, _Z3, _Z3, _Z3, _Z3, scaling, index_limit, NO_PATH
            )
        # Pushed toward the target, the handle turned there with the hand's stiffness.
        target = np.array([self.target[0], self.target[1], 0.0])
        stiffness = np.asarray(p.stiffness, dtype=float)
        limit = np.asarray(p.force_limit, dtype=float)
        force = np.array([fx, fy, 0.0])
        return HandLaw(
            LAW_PUSH, NEVER, force, target, stiffness, _Z3, limit, scaling, index_limit, NO_PATH
        )


_CSV_HEADER = ("t", "f_x", "f_y", "tau")
_CLUTCH = "clutch"  # optional fifth column: 1 while the clutch is held, else 0
# Bound of each column: time from the start of the run, then hand force and torque.
_CSV_LIMITS = (MAX_REPLAY_TIME_S, MAX_FORCE_N, MAX_FORCE_N, MAX_TORQUE_N_M)
_CSV_UNITS = ("s", "N", "N", "N m")


def read_force_csv(path: str | Path) -> tuple[FloatArray, FloatArray]:
    """Read a force time series: the header ``t,f_x,f_y,tau``, then one sample a row.

    Columns are ``t [s], f_x [N], f_y [N], tau [N m]``; blank lines and lines starting
    with ``#`` are skipped. Times count from the start of the run and must increase
    strictly, within ``[0, MAX_REPLAY_TIME_S]`` (a day); forces stay within
    ``MAX_FORCE_N`` (1 kN) and torques within ``MAX_TORQUE_N_M`` (100 N m), see
    :mod:`mpcteleop._input`. A fifth column ``clutch`` (0 or 1) may follow; see
    :func:`read_hand_csv`, which returns it.

    Returns
    -------
    t : (N,) increasing times [s]; force : (N, 3)

    Raises
    ------
    FormatError
        Naming the file and line of a missing header, a row of the wrong length, a value
        that is not a finite number or lies out of its range, a time that does not
        increase; or the file, when it is not UTF-8 text or holds no sample.
    """
    times, forces, _ = read_hand_csv(path)
    return times, forces


def read_hand_csv(path: str | Path) -> tuple[FloatArray, FloatArray, np.ndarray]:
    """Read a hand-force time series with its clutch: ``t,f_x,f_y,tau[,clutch]``.

    As :func:`read_force_csv`; returns also ``clutch`` (N,) bool, all False when the file
    has no ``clutch`` column.
    """
    path = Path(path)
    reader = csv.reader(io.StringIO(read_text(path), newline=""))
    times: list[float] = []
    rows: list[list[float]] = []
    width = 0  # columns of the header: 4, or 5 with the clutch
    try:
        for row in reader:
            line_no = reader.line_num
            if not row or not "".join(row).strip() or row[0].strip().startswith("#"):
                continue
            if not width:
                width = _check_header(row, path, line_no)
                continue
            values = _force_row(row, path, line_no, width)
            if times and values[0] <= times[-1]:
                raise FormatError(
                    path, line_no, f"time {values[0]:g} s does not increase (after {times[-1]:g})"
                )
            times.append(values[0])
            rows.append(values[1:])
    except csv.Error as exc:
        raise FormatError(path, reader.line_num, f"malformed CSV: {exc}") from None
    if not times:
        raise FormatError(path, None, "no force samples")
    table = np.array(rows)
    clutch = table[:, 3] > 0.5 if width == 5 else np.zeros(len(times), dtype=bool)
    return np.array(times), table[:, :3], clutch


def write_hand_csv(path: str | Path, t: FloatArray, force: FloatArray, clutch: np.ndarray) -> None:
    """Write what :func:`read_hand_csv` reads: one row per sample, numbers written so that
    they read back exactly (``repr``), so a replay reproduces the forces bit for bit."""
    lines = [",".join((*_CSV_HEADER, _CLUTCH))]
    for ti, (fx, fy, tau), c in zip(t.tolist(), force.tolist(), clutch.tolist(), strict=True):
        lines.append(f"{ti!r},{fx!r},{fy!r},{tau!r},{int(c)}")
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")


def _check_header(row: list[str], path: Path, line_no: int) -> int:
    """The number of columns the header names (4, or 5 with the clutch)."""
    names = tuple(c.strip() for c in row)
    if names not in (_CSV_HEADER, (*_CSV_HEADER, _CLUTCH)):
        raise FormatError(
            path,
            line_no,
            f"expected the header {','.join(_CSV_HEADER)}[,{_CLUTCH}], got {_short(row)}",
        )
    return len(names)


def _short(row: list[str]) -> str:
    text = ",".join(row)
    return repr(text if len(text) <= 60 else text[:57] + "...")


def _force_row(row: list[str], path: Path, line_no: int, width: int = 4) -> list[float]:
    """One sample ``t, f_x, f_y, tau[, clutch]``: finite numbers, each within its bound."""
    if len(row) != width:
        names = ",".join((*_CSV_HEADER, _CLUTCH)[:width])
        raise FormatError(path, line_no, f"expected {width} columns {names}, got {len(row)}")
    try:
        values = [float(v) for v in row]
    except ValueError:
        raise FormatError(path, line_no, f"not a number in {_short(row)}") from None
    if width == 5 and values[4] not in (0.0, 1.0):
        raise FormatError(path, line_no, f"clutch is 0 or 1, got {row[4].strip()!r}")
    for name, v, limit, unit in zip(_CSV_HEADER, values, _CSV_LIMITS, _CSV_UNITS, strict=False):
        low = 0.0 if name == "t" else -limit  # replay time starts with the run
        if not math.isfinite(v):
            raise FormatError(path, line_no, f"{name} is not a finite number: {v}")
        if not low <= v <= limit:
            raise FormatError(
                path, line_no, f"{name} = {v:g} {unit} is not in [{low:g}, {limit:g}] {unit}"
            )
    return values


class ReplayOperator:
    """Replays a recorded hand-force time series, linearly interpolated; zero after its end.

    A recorded ``clutch`` (N,) holds from each sample to the next (a zero-order hold).
    """

    name = "replay"

    def __init__(
        self, times_s: FloatArray, forces: FloatArray, clutch: np.ndarray | None = None
    ) -> None:
        self.times_s = np.asarray(times_s, dtype=float)
        self.forces = np.asarray(forces, dtype=float)
        self.clutch = None if clutch is None or not np.any(clutch) else np.asarray(clutch, bool)

    def warmup(self) -> None:
        """Nothing to compile."""
        return None  # nothing compiled

    def step(self, view: OperatorView) -> OperatorAction:
        """The recorded force interpolated at ``view.t_s`` (the first sample before the series
        starts, zero after its end) and the recorded clutch (released before the first sample)."""
        t = view.t_s
        if t > self.times_s[-1]:
            return OperatorAction(force=np.zeros(3))
        force = np.array([np.interp(t, self.times_s, self.forces[:, i]) for i in range(3)])
        if self.clutch is None:
            return OperatorAction(force=force)
        j = int(np.searchsorted(self.times_s, t, side="right")) - 1
        return OperatorAction(force=force, clutch=bool(self.clutch[j]) if j >= 0 else False)
