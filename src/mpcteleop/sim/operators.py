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

Between two re-plans the force of a driving operator is a law of the handle and the robot
(:class:`HandLaw`): such an operator is a :class:`LawOperator`, whose ticks the loop may run
compiled, a stretch at a time (:mod:`.plant`), with the same force :meth:`step` would give.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

from .._input import MAX_FORCE_N, MAX_REPLAY_TIME_S, MAX_TORQUE_N_M, read_text
from .._jit import jit
from ..errors import FormatError
from ..geometry import FloatArray, robot_to_world, segment_projection
from ..params import OperatorParams

__all__ = [
    "LAW_CONSTANT",
    "LAW_GIVEN",
    "LAW_IMPEDANCE",
    "LAW_PUSH",
    "CarelessOperator",
    "HandLaw",
    "LawOperator",
    "Operator",
    "OperatorAction",
    "OperatorView",
    "PathOperator",
    "ReplayOperator",
    "given_force",
    "law_force",
    "read_force_csv",
    "read_hand_csv",
    "write_hand_csv",
]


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


LAW_GIVEN = 0  # the force as given (any operator's step, one tick)
LAW_CONSTANT = 1  # a constant force
LAW_IMPEDANCE = 2  # the hand impedance toward a handle pose (hand_force)
LAW_PUSH = 3  # a push toward a world point, the handle turned toward it

_NEVER = 1 << 62  # a law that holds until the hand takes the clutch
_Z3 = np.zeros(3)


class HandLaw(NamedTuple):
    """The hand force as a law of the handle and the robot, for up to ``ticks`` ticks.

    Attributes
    ----------
    kind : one of the ``LAW_*`` codes (:func:`law_force` gives the force of each)
    ticks : ticks from now for which the law holds (the next re-plan), at most
    force : (3,) LAW_GIVEN, LAW_CONSTANT: the force [N, N, N m]; LAW_PUSH: the push
        (f_x, f_y, -) in the frame of the heading toward ``target``
    target : (3,) LAW_IMPEDANCE: the handle pose aimed at; LAW_PUSH: the world point
        (x, y, -) pushed toward [m]
    stiffness, damping, limit : (3,) the hand impedance (LAW_PUSH: the torque's)
    scaling : (3,) k_p (LAW_PUSH: turns the robot's heading error into handle rotation)
    index_limit : (3,) handle offsets from the centre at which the hand takes the clutch
    """

    kind: int
    ticks: int
    force: FloatArray
    target: FloatArray
    stiffness: FloatArray
    damping: FloatArray
    limit: FloatArray
    scaling: FloatArray
    index_limit: FloatArray


def given_force(force: FloatArray) -> HandLaw:
    """The law of one tick at which the hand force is ``force`` (3,), whatever it is."""
    inf = np.full(3, np.inf)  # never indexes: the operator decided its clutch itself
    return HandLaw(LAW_GIVEN, 1, force, _Z3, _Z3, _Z3, _Z3, _Z3, inf)


@jit
def law_force(law: HandLaw, x_s: FloatArray, x_h: FloatArray, xd_h: FloatArray) -> FloatArray:
    """The hand force (3,) [N, N, N m] of ``law`` at a tick where the robot is at ``x_s`` and
    the handle at ``x_h`` with velocity ``xd_h`` (3,).

    LAW_IMPEDANCE is :func:`hand_force`. LAW_PUSH turns ``force`` toward the target and adds
    the torque ``clip(K_theta e / k_p,theta)`` of the heading error e, wrapped to [-pi, pi).
    """
    out = np.empty(3)
    if law.kind == LAW_IMPEDANCE:
        hand_force(law.stiffness, law.damping, law.limit, law.target, x_h, xd_h, out)
    elif law.kind == LAW_PUSH:
        heading = math.atan2(law.target[1] - x_s[1], law.target[0] - x_s[0])
        theta = x_s[2]
        err = theta + (heading - theta + math.pi) % (2.0 * math.pi) - math.pi - theta
        lim = law.limit[2]
        out[2] = max(-lim, min(lim, law.stiffness[2] * err / law.scaling[2]))
        c, s = math.cos(heading), math.sin(heading)
        out[0] = c * law.force[0] - s * law.force[1]
        out[1] = s * law.force[0] + c * law.force[1]
    else:
        out[:] = law.force
    return out


@runtime_checkable
class LawOperator(Operator, Protocol):
    """An operator whose force is a :class:`HandLaw` between its re-plans."""

    def hand_law(self, view: OperatorView) -> HandLaw | None:
        """Do what :meth:`step` does at this tick before it computes the force, and return
        the law of the force from this tick on; None (and nothing done) when the hand holds
        or takes the clutch at this tick, which :meth:`step` then does."""

    def advance(self, poses: FloatArray) -> None:
        """Do what :meth:`step` does, before the force, at each further tick the loop ran
        under the law; ``poses`` (k, 3) are the robot poses at those ticks."""


def _index_decision(holding: bool, view: OperatorView, margin: float) -> bool:
    """Hold the clutch from the workspace margin until the handle is centred again."""
    if holding:
        return not bool(view.centred())
    x: list[float] = view.x_h.tolist()
    w: list[float] = view.workspace.tolist()
    return abs(x[0]) >= margin * w[0] or abs(x[1]) >= margin * w[1] or abs(x[2]) >= margin * w[2]


class _Delay:
    """A fixed delay line of robot poses, in ticks: the operator's reaction delay."""

    def __init__(self, ticks: int) -> None:
        self.ticks = ticks
        self.buffer: list[FloatArray] = []
        self.head = 0

    def push(self, x: FloatArray) -> FloatArray:
        """Store this tick's pose (the loop hands over a fresh array) and return the oldest."""
        if len(self.buffer) <= self.ticks:
            self.buffer.append(x)
            return self.buffer[0]
        self.buffer[self.head] = x
        self.head = (self.head + 1) % len(self.buffer)
        return self.buffer[self.head]


def _polyline_arclength(path: FloatArray) -> FloatArray:
    seg = np.hypot(*np.diff(path, axis=0).T)
    return np.concatenate([[0.0], np.cumsum(seg)])


def _point_at(path: FloatArray, s_cum: FloatArray, s: float) -> FloatArray:
    s = min(max(s, 0.0), float(s_cum[-1]))
    return np.array([np.interp(s, s_cum, path[:, 0]), np.interp(s, s_cum, path[:, 1])])


_PROGRESS_WINDOW_M = 1.0  # how far ahead of its last place the operator looks for the next
_STALL_SPEED_M_S = 0.03  # the robot counts as held still below this speed
_STALL_S = 1.0  # after this long held still, the operator re-aims ...
_REAIM_SPEED_M_S = 0.3  # ... moving its aim along the path at this speed


def _project_progress(path: FloatArray, s_cum: FloatArray, p: FloatArray, s_min: float) -> float:
    """Arc length of the path point nearest to p within ``[s_min, s_min + window]``.

    Progress never goes back, and never jumps to a far leg of the route that happens to
    pass near the robot (a pushed-back robot keeps its place on the path).
    """
    a, b = path[:-1], path[1:]
    ab = b - a
    length = np.sqrt(np.maximum((ab * ab).sum(axis=1), 1e-18))  # > 0 at a repeated waypoint
    r, _, _ = segment_projection(p, b, a)  # r = 0 at a, 1 at b
    s = s_cum[:-1] + r * length
    s = np.clip(s, s_min, s_min + _PROGRESS_WINDOW_M)
    s = np.clip(s, s_cum[:-1], s_cum[1:])  # stay on each leg
    r = (s - s_cum[:-1]) / length
    closest = a + r[:, None] * ab
    d = np.hypot(*(closest - p).T)
    inside = (s >= s_min - 1e-9) & (s <= s_min + _PROGRESS_WINDOW_M + 1e-9)
    d = np.where(inside, d, np.inf)
    if not np.isfinite(d).any():
        return s_min
    return max(float(s[int(np.argmin(d))]), s_min)


def _unwrap_near(angle: float, reference: float) -> float:
    return reference + (angle - reference + math.pi) % (2.0 * math.pi) - math.pi


@jit
def hand_force(
    stiffness: FloatArray,
    damping: FloatArray,
    limit: FloatArray,
    target_h: FloatArray,
    x_h: FloatArray,
    xd_h: FloatArray,
    out: FloatArray,
) -> None:
    """Hand impedance ``clip(K (target - x_h) - B xd_h, -limit, limit)`` [N, N, N m] -> out."""
    for i in range(3):
        f = stiffness[i] * (target_h[i] - x_h[i]) - damping[i] * xd_h[i]
        out[i] = min(limit[i], max(-limit[i], f))


class PathOperator:
    """Follows an intended path of waypoints with a hand impedance and a reaction delay.

    The intent (the carrot and the handle pose it asks for) is re-planned every
    ``plan_period_ticks``; the hand impedance acts every tick, as the physical hand does.
    """

    name = "path"

    def __init__(
        self, params: OperatorParams, path: FloatArray, tick_s: float, plan_period_ticks: int = 1
    ) -> None:
        self.params = params
        self.path = np.asarray(path, dtype=float).reshape(-1, 2)
        if self.path.shape[0] < 2:
            raise ValueError("an intended path needs at least two waypoints")
        self.s_cum = _polyline_arclength(self.path)
        self.plan_period_ticks = plan_period_ticks
        self.delay = _Delay(ticks=round(params.reaction_delay_s / tick_s))
        self.progress_m = 0.0
        self.holding = False
        self._ticks = 0
        self._tick_s = tick_s
        self._last_seen: FloatArray | None = None
        self._stalled_s = 0.0
        self._target_h: FloatArray | None = None
        self._k = np.asarray(params.stiffness, dtype=float)
        self._b = np.asarray(params.damping, dtype=float)
        self._lim = np.asarray(params.force_limit, dtype=float)
        self._index_limit: FloatArray | None = None

    def _plan(self, seen: FloatArray, view: OperatorView) -> FloatArray:
        self.progress_m = _project_progress(self.path, self.s_cum, seen[:2], self.progress_m)
        # A stalled operator (the robot held still for a while) aims further along the path,
        # as a person does at a corner the robot cannot take.
        dt = self.plan_period_ticks * self._tick_s
        moved = math.hypot(*(seen[:2] - self._last_seen)) if self._last_seen is not None else 1.0
        self._last_seen = seen[:2].copy()
        self._stalled_s = self._stalled_s + dt if moved < _STALL_SPEED_M_S * dt else 0.0
        if self._stalled_s > _STALL_S:
            self.progress_m = min(self.progress_m + _REAIM_SPEED_M_S * dt, float(self.s_cum[-1]))
        carrot = _point_at(self.path, self.s_cum, self.progress_m + self.params.lookahead_m)
        to_carrot = carrot - seen[:2]
        heading = float(seen[2])
        if math.hypot(to_carrot[0], to_carrot[1]) > 0.05:
            heading = _unwrap_near(math.atan2(to_carrot[1], to_carrot[0]), heading)
        # The robot pose the operator asks for, and the handle pose that asks for it.
        wanted = np.array([carrot[0], carrot[1], heading])
        return np.asarray(wanted / view.scaling - view.offset)

    def warmup(self) -> None:
        """Compile (or load) the hand-impedance kernel :func:`hand_force`."""
        hand_force(self._k, self._b, self._lim, np.zeros(3), np.zeros(3), np.zeros(3), np.empty(3))

    def step(self, view: OperatorView) -> OperatorAction:
        """The hand impedance's force toward the handle pose that asks for the carrot on the path,
        planned from the delayed robot pose every ``plan_period_ticks``; the clutch held while
        indexing."""
        seen = self.delay.push(view.x_s)
        was_holding = self.holding
        self.holding = _index_decision(self.holding, view, self.params.index_margin)
        if self.holding:
            return OperatorAction(force=np.zeros(3), clutch=True)
        if self._target_h is None or was_holding or self._ticks % self.plan_period_ticks == 0:
            self._target_h = self._plan(seen, view)
        self._ticks += 1
        force = np.empty(3)
        hand_force(self._k, self._b, self._lim, self._target_h, view.x_h, view.xd_h, force)
        return OperatorAction(force=force)

    def hand_law(self, view: OperatorView) -> HandLaw | None:
        """This tick's delay, clutch decision and re-plan as in :meth:`step`; the hand
        impedance toward the planned handle pose until the next re-plan."""
        if self.holding or _index_decision(False, view, self.params.index_margin):
            return None
        seen = self.delay.push(view.x_s)
        period = self.plan_period_ticks
        if self._target_h is None or self._ticks % period == 0:
            self._target_h = self._plan(seen, view)
        ticks = period - self._ticks % period
        self._ticks += 1
        if self._index_limit is None:
            self._index_limit = self.params.index_margin * np.asarray(view.workspace, dtype=float)
        return HandLaw(
            LAW_IMPEDANCE, ticks, _Z3, self._target_h, self._k, self._b, self._lim,
            np.asarray(view.scaling, dtype=float), self._index_limit,
        )  # fmt: skip

    def advance(self, poses: FloatArray) -> None:
        """The delay line takes ``poses``; no re-plan falls within a law's ticks."""
        for pose in poses:
            self.delay.push(pose)
        self._ticks += poses.shape[0]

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
        """The push of :meth:`step` while the hand does not take the clutch."""
        if self.holding or _index_decision(False, view, self.params.index_margin):
            return None
        return self._law(view)

    def advance(self, poses: FloatArray) -> None:
        """Nothing to do: the push has no memory."""

    def _law(self, view: OperatorView) -> HandLaw:
        p = self.params
        fx, fy, tau = p.push
        index_limit = p.index_margin * np.asarray(view.workspace, dtype=float)
        scaling = np.asarray(view.scaling, dtype=float)
        if self.target is None:
            h = self.start_heading
            wx, wy = robot_to_world(math.cos(h), math.sin(h), fx, fy)
            force = np.array([wx, wy, tau])
            return HandLaw(LAW_CONSTANT, _NEVER, force, _Z3, _Z3, _Z3, _Z3, scaling, index_limit)
        # Pushed toward the target, the handle turned there with the hand's stiffness.
        target = np.array([self.target[0], self.target[1], 0.0])
        stiffness = np.asarray(p.stiffness, dtype=float)
        limit = np.asarray(p.force_limit, dtype=float)
        force = np.array([fx, fy, 0.0])
        return HandLaw(LAW_PUSH, _NEVER, force, target, stiffness, _Z3, limit, scaling, index_limit)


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
