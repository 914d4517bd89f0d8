"""The simulated hand's force laws, compiled: what the operators of :mod:`.operators` do at
each tick, written once for their own ``step`` and for the loop's compiled stretches.

A :class:`HandLaw` says how the hand force follows from the handle and the robot over the
ticks to come (:func:`law_force`). The path operator's law (``LAW_PATH``) carries its
memory (:class:`PathMemory`: the delay line of what it sees, its progress, its aim), which
the compiled tick updates in place: its re-plans (100 Hz) then run inside a stretch too.

The thesis has no operator model, so these kernels cite no equation of it: the laws are the
project's (see :mod:`.operators`), in SI units (forces [N], torques [N m], poses [m, rad]).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .._jit import jit, jitable
from ..geometry import FloatArray, segment_projection_xy
from ..master import CENTRED_SHARE

__all__ = [
    "LAW_CONSTANT",
    "LAW_GIVEN",
    "LAW_IMPEDANCE",
    "LAW_INDEXING",
    "LAW_PATH",
    "LAW_PUSH",
    "NEVER",
    "NO_PATH",
    "HandLaw",
    "PathMemory",
    "PathPlan",
    "delay_push",
    "given_force",
    "hand_force",
    "indexing_law",
    "law_force",
    "path_force",
    "path_memory",
    "polyline_arclength",
]

LAW_GIVEN = 0  # the force as given (any operator's step, one tick)
LAW_CONSTANT = 1  # a constant force
LAW_IMPEDANCE = 2  # the hand impedance toward a handle pose (hand_force)
LAW_PUSH = 3  # a push toward a world point, the handle turned toward it
LAW_INDEXING = 4  # no force, the clutch held, until the handle is centred
LAW_PATH = 5  # the path operator: re-plans its aim, the hand impedance toward it

NEVER = 1 << 62  # the ticks of a law that holds until the hand changes its clutch

_PROGRESS_WINDOW_M = 1.0  # how far ahead of its last place the operator looks for the next
_STALL_SPEED_M_S = 0.03  # the robot counts as held still below this speed
_STALL_S = 1.0  # after this long held still, the operator re-aims ...
_REAIM_SPEED_M_S = 0.3  # ... moving its aim along the path at this speed
_CARROT_TURN_M = 0.05  # nearer than this to the carrot, the operator keeps its heading


class PathMemory(NamedTuple):
    """What a path operator remembers, as arrays the compiled ticks update in place.

    Attributes
    ----------
    delay : (D + 1, 3) ring of the robot poses of the last D + 1 ticks (D ticks of reaction
        delay: after the m-th push, from 0, the pose of push ``max(0, m - D)`` comes out)
    progress : (1,) arc length of its place on the path [m]
    stalled : (1,) how long the robot has been held still [s]
    last_seen : (2,) where it saw the robot at the last plan [m] (NaN before the first)
    target : (3,) the handle pose it aims at [m, m, rad] (NaN before the first plan)
    pushes : (1,) int: poses pushed into the delay line
    driven : (1,) int: ticks driven (it re-plans every ``period`` of them)
    """

    delay: FloatArray
    progress: FloatArray
    stalled: FloatArray
    last_seen: FloatArray
    target: FloatArray
    pushes: np.ndarray
    driven: np.ndarray


class PathPlan(NamedTuple):
    """How a path operator plans (``active``), and its :class:`PathMemory`.

    path : (N, 2) waypoints [m]; s_cum : (N,) their arc lengths [m]; lookahead : the carrot's
    distance ahead on the path [m]; period : ticks between re-plans; plan_dt : their time [s];
    offset, scaling : (3,) the indexing offset and k_p of the master pose that asks for a
    robot pose (``X_s = k_p (x_h + offset)``)
    """

    active: bool
    path: FloatArray
    s_cum: FloatArray
    lookahead: float
    period: int
    plan_dt: float
    offset: FloatArray
    scaling: FloatArray
    memory: PathMemory


def path_memory(delay_ticks: int) -> PathMemory:
    """A fresh memory with ``delay_ticks`` of reaction delay."""
    return PathMemory(
        delay=np.zeros((delay_ticks + 1, 3)),
        progress=np.zeros(1),
        stalled=np.zeros(1),
        last_seen=np.full(2, np.nan),
        target=np.full(3, np.nan),
        pushes=np.zeros(1, dtype=np.int64),
        driven=np.zeros(1, dtype=np.int64),
    )


_Z3 = np.zeros(3)
#: The plan of laws that are not the path operator's (never read).
NO_PATH = PathPlan(False, np.zeros((2, 2)), np.zeros(2), 0.0, 1, 0.0, _Z3, _Z3, path_memory(0))


class HandLaw(NamedTuple):
    """The hand force as a law of the handle and the robot, for up to ``ticks`` ticks.

    Attributes
    ----------
    kind : one of the ``LAW_*`` codes (:func:`law_force` gives the force of each)
    ticks : ticks from now for which the law holds, at most
    force : (3,) LAW_GIVEN, LAW_CONSTANT: the force [N, N, N m]; LAW_PUSH: the push
        (f_x, f_y, -) in the frame of the heading toward ``target``
    target : (3,) LAW_IMPEDANCE: the handle pose aimed at; LAW_PUSH: the world point
        (x, y, -) pushed toward [m]
    stiffness, damping, limit : (3,) the hand impedance (LAW_PUSH: the torque's)
    scaling : (3,) k_p (LAW_PUSH: turns the robot's heading error into handle rotation)
    index_limit : (3,) handle offsets from the centre at which the hand takes the clutch
        (LAW_INDEXING: within which the handle is centred, and the hand lets it go)
    plan : the path operator's (LAW_PATH, and LAW_INDEXING when it indexes), else
        :data:`NO_PATH`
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
    plan: PathPlan


def given_force(force: FloatArray) -> HandLaw:
    """The law of one tick at which the hand force is ``force`` (3,), whatever it is."""
    inf = np.full(3, np.inf)  # never indexes: the operator decided its clutch itself
    return HandLaw(LAW_GIVEN, 1, force, _Z3, _Z3, _Z3, _Z3, _Z3, inf, NO_PATH)


def indexing_law(workspace: FloatArray, plan: PathPlan = NO_PATH) -> HandLaw:
    """The law of a hand that holds the clutch until the handle is centred within
    :data:`~mpcteleop.master.CENTRED_SHARE` of its ``workspace`` (3,); ``plan``: the path
    operator's, whose delay line goes on seeing the robot."""
    centred = CENTRED_SHARE * np.asarray(workspace, dtype=float)
    return HandLaw(LAW_INDEXING, NEVER, _Z3, _Z3, _Z3, _Z3, _Z3, _Z3, centred, plan)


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


@jitable
def _unwrap_near(angle: float, reference: float) -> float:
    """``angle`` moved by whole turns into [reference - pi, reference + pi)."""
    return reference + (angle - reference + math.pi) % (2.0 * math.pi) - math.pi


@jit
def law_force(law: HandLaw, x_s: FloatArray, x_h: FloatArray, xd_h: FloatArray) -> FloatArray:
    """The hand force (3,) [N, N, N m] of ``law`` at a tick where the robot is at ``x_s`` and
    the handle at ``x_h`` with velocity ``xd_h`` (3,).

    LAW_IMPEDANCE is :func:`hand_force`. LAW_PUSH turns ``force`` toward the target and adds
    the torque ``clip(K_theta e / k_p,theta)`` of the heading error e, wrapped to [-pi, pi).
    LAW_PATH is :func:`path_force` on the pose the delay line gives out (the path operator
    pushes the robot pose into it at every tick, indexing too). The others give ``force``
    (zero while indexing).
    """
    out = np.empty(3)
    if law.kind == LAW_IMPEDANCE:
        hand_force(law.stiffness, law.damping, law.limit, law.target, x_h, xd_h, out)
    elif law.kind == LAW_PUSH:
        heading = math.atan2(law.target[1] - x_s[1], law.target[0] - x_s[0])
        theta = x_s[2]
        err = _unwrap_near(heading, theta) - theta
        lim = law.limit[2]
        out[2] = max(-lim, min(lim, law.stiffness[2] * err / law.scaling[2]))
        c, s = math.cos(heading), math.sin(heading)
        out[0] = c * law.force[0] - s * law.force[1]
        out[1] = s * law.force[0] + c * law.force[1]
    elif law.kind == LAW_PATH:
        seen = delay_push(law.plan.memory, x_s)
        out[:] = path_force(law, seen, x_h, xd_h, False)
    else:
        if law.plan.active:  # the path operator indexing: it still sees the robot
            delay_push(law.plan.memory, x_s)
        out[:] = law.force
    return out


@jit
def delay_push(memory: PathMemory, x: FloatArray) -> FloatArray:
    """Push this tick's robot pose ``x`` (3,) into the delay line; return the pose (3,) that
    comes out (see :class:`PathMemory`)."""
    ring = memory.delay
    size = ring.shape[0]
    m = memory.pushes[0]
    ring[m % size] = x
    memory.pushes[0] = m + 1
    seen: FloatArray = ring[max(0, m - (size - 1)) % size].copy()
    return seen


@jit
def path_force(
    law: HandLaw, seen: FloatArray, x_h: FloatArray, xd_h: FloatArray, replan: bool
) -> FloatArray:
    """The path operator at one tick where it drives: it re-plans from ``seen`` (3,), the
    robot pose its delay line gave out, when ``replan`` (the clutch was just released), on
    its first tick and every ``period`` ticks driven (:func:`_plan`); the hand impedance
    pulls toward the aim. Returns the force (3,) [N, N, N m]."""
    plan = law.plan
    memory = plan.memory
    if replan or math.isnan(memory.target[0]) or memory.driven[0] % plan.period == 0:
        _plan(plan, seen)
    memory.driven[0] += 1
    out = np.empty(3)
    hand_force(law.stiffness, law.damping, law.limit, memory.target, x_h, xd_h, out)
    return out


@jit
def _plan(plan: PathPlan, seen: FloatArray) -> None:
    """Re-plan the aim (``memory.target``): the carrot ``lookahead`` ahead of the progress
    on the path, at the heading toward it, as the handle pose that asks for that pose.

    A stalled operator (the robot held still for a while) aims further along the path, as a
    person does at a corner the robot cannot take.
    """
    memory = plan.memory
    progress = _project_progress(plan.path, plan.s_cum, seen[:2], memory.progress[0])
    dt = plan.plan_dt
    moved = 1.0
    if not math.isnan(memory.last_seen[0]):
        moved = math.hypot(seen[0] - memory.last_seen[0], seen[1] - memory.last_seen[1])
    memory.last_seen[0], memory.last_seen[1] = seen[0], seen[1]
    memory.stalled[0] = memory.stalled[0] + dt if moved < _STALL_SPEED_M_S * dt else 0.0
    if memory.stalled[0] > _STALL_S:
        progress = min(progress + _REAIM_SPEED_M_S * dt, plan.s_cum[-1])
    memory.progress[0] = progress
    carrot = _point_at(plan.path, plan.s_cum, progress + plan.lookahead)
    to_x, to_y = carrot[0] - seen[0], carrot[1] - seen[1]
    heading = seen[2]
    if math.hypot(to_x, to_y) > _CARROT_TURN_M:
        heading = _unwrap_near(math.atan2(to_y, to_x), heading)
    memory.target[0] = carrot[0] / plan.scaling[0] - plan.offset[0]
    memory.target[1] = carrot[1] / plan.scaling[1] - plan.offset[1]
    memory.target[2] = heading / plan.scaling[2] - plan.offset[2]


def polyline_arclength(path: FloatArray) -> FloatArray:
    """Arc length (N,) [m] at each waypoint of the polyline ``path`` (N, 2)."""
    seg = np.hypot(*np.diff(path, axis=0).T)
    return np.concatenate([[0.0], np.cumsum(seg)])


@jit
def _point_at(path: FloatArray, s_cum: FloatArray, s: float) -> FloatArray:
    """The point (2,) at arc length ``s`` (clamped to the path) of the polyline ``path``."""
    s = min(max(s, 0.0), s_cum[-1])
    return np.array([np.interp(s, s_cum, path[:, 0]), np.interp(s, s_cum, path[:, 1])])


@jit
def _project_progress(path: FloatArray, s_cum: FloatArray, p: FloatArray, s_min: float) -> float:
    """Arc length of the path point nearest to p within ``[s_min, s_min + window]``.

    Progress never goes back, and never jumps to a far leg of the route that happens to
    pass near the robot (a pushed-back robot keeps its place on the path). Each leg a -> b
    is projected on with the clamped (5.12) (r = 0 at a, 1 at b), its arc length held in
    the window and on the leg; the nearest such point wins, the first of equals.
    """
    window = _PROGRESS_WINDOW_M
    best_d, best_s = math.inf, s_min
    for j in range(path.shape[0] - 1):
        ax, ay, bx, by = path[j, 0], path[j, 1], path[j + 1, 0], path[j + 1, 1]
        abx, aby = bx - ax, by - ay
        length = math.sqrt(max(abx * abx + aby * aby, 1e-18))  # > 0 at a repeated waypoint
        r = segment_projection_xy(p[0], p[1], bx, by, ax, ay)[0]
        s = min(max(s_cum[j] + r * length, s_min), s_min + window)
        s = min(max(s, s_cum[j]), s_cum[j + 1])  # stay on the leg
        r = (s - s_cum[j]) / length
        d = math.hypot(ax + r * abx - p[0], ay + r * aby - p[1])
        if s >= s_min - 1e-9 and s <= s_min + window + 1e-9 and d < best_d:
            best_d, best_s = d, s
    return max(best_s, s_min)
