"""The multi-rate loop: the only code that knows time, rates and wiring.

One tick is ``params.sim.tick_s`` (1 ms, the thesis's 1 kHz loop); time is ``tick * dt``,
never accumulated. Every rate is an integer number of ticks. Within tick n, in this order:

1. **sense**: on sonar ticks the ring fires at the current pose; its world points feed the
   obstacle model the assistance asked for (point memory (4.17) or Hough segments).
2. **avoid**: on solve ticks the assistance gets an :class:`Observation` of the data at
   t = n dt and returns c_d; the command applies from tick n + latency (a zero-order hold
   until the next solve takes over).
3. **operate**: the operator's hand force f_m on the handle (and the clutch).
4. **teleoperate**: the controller (3.13)-(3.21) turns forces and poses into the master
   velocity command and the robot's (v, omega); the felt force f_c by (3.24).
5. **integrate**: the master handle and the robot advance one tick; contact is resolved.
6. **record** the tick.

Guards (:mod:`.watchdog`) stand between the hardware and the rest: the hand-force reading
is checked before anything uses it, a command that is not finite becomes zero, an
assistance that raises is held (the run goes on), and an assistance that needs sensing
holds the robot while the sonar data is stale. Faults (:mod:`.faults`, ``[faults]``) are
injected at the same places, so the guards can be tested.

Every block, the obstacle model, the operator and the assistance compile (or load from the
cache) their kernels before the wall clock starts (:func:`_warm_up`): the manifest's
``realtime_factor`` and ``wall_time_s`` time the loop only, ``warmup_s`` the rest.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from typing import Any, Protocol

import numpy as np

from .. import __version__
from ..avoidance.base import Assistance, AssistCommand, Observation, Status
from ..config import params_to_dict
from ..geometry import FloatArray, point_segment_distance, segments_near
from ..mapping.adapters import make_obstacle_model
from ..master import Master, MasterState
from ..params import SystemParams
from ..robot import Robot
from ..sonar import SonarRing
from ..teleop import TeleopController, TeleopState
from .faults import FaultInjector
from .operators import Operator, OperatorView
from .trace import Trace
from .watchdog import Hold, Watchdog, WatchdogState
from .world import World

__all__ = ["RunInfo", "run"]

_NEAR_REFRESH_TICKS = 50  # how often the robot's list of nearby walls is refreshed
_STOP_CHECK_TICKS = 100  # how often ``stop_when`` is asked
_OBSERVE_TICKS = 20  # how often ``observer`` is shown the run (50 Hz: a live view's rate)


@dataclass(frozen=True)
class RunInfo:
    """Labels for the manifest."""

    scenario: str
    assist: str
    operator: str
    seed: int


class _Recorder:
    """Preallocated per-tick arrays."""

    def __init__(self, n: int) -> None:
        self.t = np.arange(n) * 0.0
        self.x_s = np.zeros((n, 3))
        self.xd_s = np.zeros((n, 3))
        self.x_m = np.zeros((n, 3))
        self.x_h = np.zeros((n, 3))
        self.f_m = np.zeros((n, 3))
        self.f_c = np.zeros((n, 3))
        self.c_d = np.zeros((n, 3))
        self.qd_s_des = np.zeros((n, 2))
        self.collision = np.zeros(n, dtype=bool)
        self.clutch = np.zeros(n, dtype=bool)
        self.hold = np.zeros(n, dtype=np.int8)

    def truncate(self, n: int) -> None:
        """Keep the first n ticks (a run that stopped early)."""
        for name, value in vars(self).items():
            setattr(self, name, value[:n])


def run(
    world: World,
    params: SystemParams,
    assist: Assistance,
    operator: Operator,
    duration_s: float,
    seed: int,
    info: RunInfo | None = None,
    progress: Callable[[float], None] | None = None,
    handle_start: FloatArray | None = None,
    stop_when: Callable[[FloatArray], bool] | None = None,
    observer: Callable[[dict[str, Any]], None] | None = None,
) -> Trace:
    """Simulate the teleoperated robot in ``world`` for ``duration_s`` and return its trace.

    Parameters
    ----------
    world : walls and a start pose (required)
    params : every parameter of the run
    assist : the assistance method (``NoAssistance`` for plain teleoperation)
    operator : the simulated hand
    duration_s : simulated time [s]
    seed : seeds the sonar noise; the same seed gives the same trace
    progress : called now and then with the share of the run done, in [0, 1]
    handle_start : (3,) initial handle pose about the workspace centre (default centred);
        a displaced handle starts the run with a tracking error ``-k_p handle_start``
    stop_when : asked every ``_STOP_CHECK_TICKS`` with the robot pose (3,); True ends the
        run there (for example at the goal), and the trace holds the ticks run so far
    observer : shown the run every ``_OBSERVE_TICKS`` after the tick is recorded (a live
        view), as a dict of the tick's recorded ``t`` [s], ``x_s``, ``f_m``, ``f_c``, ``c_d``
        (3,) and the latest
        ``sweep`` (U, 2) world points or None, the latest ``predicted`` (k, 3) plan or None,
        and the obstacle model's ``points`` (P, 2) and ``segments`` (S, 4); read-only
    """
    if world.start is None:
        raise ValueError(f"world {world.name!r} has no start pose; give one")
    sim = params.sim
    dt = sim.tick_s
    n_ticks = round(duration_s / dt)
    rng = np.random.default_rng(seed)

    teleop = TeleopController(params.teleop, dt)
    robot = Robot(params.robot, dt)
    master = Master(params.master, dt)
    ring = SonarRing(params.sonar)
    kp = np.asarray(params.teleop.scaling)
    workspace = np.asarray(params.master.workspace)
    start = np.asarray(world.start, dtype=float)

    r_state = robot.initial_state(start)
    m_state = master.initial_state(offset=start / kp)  # X_s = k_p X_m at the start
    if handle_start is not None:
        m_state.x = np.asarray(handle_start, dtype=float).copy()
    t_state = TeleopState.zero()
    s_state = ring.initial_state()
    mapper = make_obstacle_model(assist.obstacles, params)
    blocks: list[_WarmsUp] = [teleop, master, robot, operator, assist]
    warmup_s = _warm_up(blocks if mapper is None else [*blocks, mapper])
    assist.reset()
    faults = FaultInjector(params.faults, seed)
    watchdog = Watchdog(params.watchdog, sim.sonar_period_ticks * dt)
    w_state = WatchdogState()
    needs_sensing = assist.obstacles != "none"
    hold = Hold.NONE
    assist_errors: list[str] = []

    sonar_every = sim.sonar_period_ticks
    if params.sonar.schedule == "sequential":
        sonar_every = max(1, sim.sonar_period_ticks // len(params.sonar.units))
    solve_every = sim.solve_period_ticks
    latency_ticks = round(params.mpc.latency_s / dt)
    window_ticks = max(2, round(params.mpc.forecast_window_s / dt) + 1)
    near_reach = params.robot.radius_m + 2.0 * params.robot.max_speed_m_s * dt * _NEAR_REFRESH_TICKS

    rec = _Recorder(n_ticks)
    sonar_t: list[float] = []
    sonar_range: list[FloatArray] = []
    sonar_points: list[FloatArray] = []
    mpc_rows: list[tuple[float, int, float, int, FloatArray]] = []
    pending: list[tuple[int, FloatArray]] = []
    c_d: FloatArray = np.zeros(3)
    near = segments_near(world.walls, start[:2], near_reach)
    wall_clock = time.perf_counter()

    for n in range(n_ticks):
        t = n * dt
        x_s = r_state.pose
        xd_s = r_state.xd
        if n % _NEAR_REFRESH_TICKS == 0:
            near = segments_near(world.walls, x_s[:2], near_reach)

        # 1. sense
        if n % sonar_every == 0 and faults.sonar_alive(t):
            s_state, sweep = ring.sweep(s_state, x_s, world.walls, rng)
            ranges, points = faults.drop_echoes(sweep.ranges, sweep.points)
            watchdog.sweep_arrived(w_state, t)
            sonar_t.append(t)
            sonar_range.append(ranges)
            sonar_points.append(points)
            if mapper is not None:
                mapper.push(points, x_s)

        # 2. avoid
        if n % solve_every == 0:
            lo = max(0, n - window_ticks + 1)
            force_hist = rec.f_m[lo:n] if n > 0 else np.zeros((0, 3))
            obs = Observation(
                t_s=t,
                x_s=x_s.copy(),
                xd_s=xd_s,
                force_t_s=np.arange(lo, n) * dt,
                force=force_hist,
                points=mapper.points() if mapper is not None else np.zeros((0, 2)),
                segments=mapper.segments() if mapper is not None else np.zeros((0, 4)),
            )
            cmd, error = _assist_step(assist, obs, faults)
            if error is not None:
                assist_errors.append(f"t={t:.3f} s: {error}")
            hold = Hold.ASSIST_ERROR if cmd.status == Status.ERROR else Hold.NONE
            pending.append((n + latency_ticks, watchdog.command(w_state, cmd.c_d)))
            mpc_rows.append((t, cmd.status, cmd.solve_ms, cmd.active_constraints, cmd.predicted))
        while pending and pending[0][0] <= n:
            c_d = pending.pop(0)[1]

        stale = needs_sensing and watchdog.sensing_stale(w_state, t)
        held = Hold.STALE_SONAR if stale else hold

        # 3. operate: the F/T reading passes the watchdog before anything uses it
        action = operator.step(_view(t, m_state, x_s, kp, workspace, master))
        f_m = watchdog.hand(w_state, t, faults.hand_reading(t, action.force))

        # 4. teleoperate
        x_m = m_state.x + m_state.offset
        if action.clutch:
            # Indexing: the robot holds still, the handle returns to the centre.
            xd_m_des = master.centring_velocity(m_state)
            v_des, w_des = 0.0, 0.0
            f_c: FloatArray = np.zeros(3)
            t_state = TeleopState.zero()
        else:
            if m_state.clutch:
                # Released: re-base the offset so that X_s = k_p X_m again.
                m_state.offset = x_s / kp - m_state.x
                x_m = m_state.x + m_state.offset
            t_state, out = teleop.step(
                t_state, x_m=x_m, xd_m=m_state.xd, f_m=f_m, x_s=x_s, xd_s=xd_s, c_d=c_d
            )
            xd_m_des = out.xd_m_des
            v_des, w_des = float(out.qd_s_des[0]), float(out.qd_s_des[1])
            f_c = out.f_c
        m_state.clutch = action.clutch
        if held != Hold.NONE:
            v_des, w_des = 0.0, 0.0  # the robot's own loop brings it to a stop

        # 5. integrate
        m_state = master.step(m_state, xd_m_des, f_m)
        r_state = robot.step(r_state, v_des, w_des, near)

        # 6. record
        rec.t[n] = t
        rec.x_s[n] = x_s
        rec.xd_s[n] = xd_s
        rec.x_m[n] = x_m
        rec.x_h[n] = m_state.x
        rec.f_m[n] = f_m
        rec.f_c[n] = f_c
        rec.c_d[n] = c_d
        rec.qd_s_des[n] = (v_des, w_des)
        rec.collision[n] = r_state.in_contact
        rec.clutch[n] = action.clutch
        rec.hold[n] = held
        if observer is not None and n % _OBSERVE_TICKS == 0:
            observer(
                {
                    "t": t, "x_s": x_s, "f_m": f_m, "f_c": f_c, "c_d": c_d,
                    "sweep": sonar_points[-1] if sonar_points else None,
                    "predicted": mpc_rows[-1][4] if mpc_rows else None,
                    "points": mapper.points() if mapper is not None else np.zeros((0, 2)),
                    "segments": mapper.segments() if mapper is not None else np.zeros((0, 4)),
                }
            )  # fmt: skip
        if progress is not None and n % 1000 == 0:
            progress(n / max(n_ticks, 1))
        if stop_when is not None and n % _STOP_CHECK_TICKS == 0 and stop_when(r_state.pose):
            rec.truncate(n + 1)
            n_ticks = n + 1
            break

    elapsed = time.perf_counter() - wall_clock
    if progress is not None:
        progress(1.0)
    arrays = _assemble(rec, world, sonar_t, sonar_range, sonar_points, mpc_rows, params)
    if mapper is not None:
        arrays["segments"] = mapper.segments()
    info = info or RunInfo(world.name, assist.name, operator.name, seed)
    manifest = {
        "version": __version__,
        "scenario": info.scenario,
        "assist": info.assist,
        "operator": info.operator,
        "seed": info.seed,
        "duration_s": n_ticks * dt,
        "wall_time_s": elapsed,
        "warmup_s": warmup_s,
        "realtime_factor": (n_ticks * dt) / elapsed if elapsed > 0 else math.inf,
        "params": params_to_dict(params),
        "tick_order": ["sense", "avoid", "operate", "teleoperate", "integrate", "record"],
        "guards": {
            "rejected_hand_samples": w_state.rejected_hand,
            "silent_hand_ticks": w_state.silent_ticks,
            "rejected_commands": w_state.rejected_command,
            "assist_errors": len(assist_errors),
            "first_assist_errors": assist_errors[:5],
        },
    }
    return Trace(arrays=arrays, manifest=manifest)


class _WarmsUp(Protocol):
    def warmup(self) -> None: ...


def _warm_up(blocks: list[_WarmsUp]) -> float:
    """Compile (or load) every kernel the run calls; return the time it took [s].

    Before the clock: the real-time factor measures the loop, not the one-off compilation or
    loading of machine code (about 30 s on a cold cache).
    """
    t0 = time.perf_counter()
    for block in blocks:
        block.warmup()
    return time.perf_counter() - t0


def _view(
    t: float,
    m_state: MasterState,
    x_s: FloatArray,
    kp: FloatArray,
    workspace: FloatArray,
    master: Master,
) -> OperatorView:
    return OperatorView(
        t_s=t,
        x_h=m_state.x,
        xd_h=m_state.xd,
        x_s=x_s,
        offset=m_state.offset,
        scaling=kp,
        workspace=workspace,
        centred=partial(master.centred, m_state),
    )


def _assist_step(
    assist: Assistance, obs: Observation, faults: FaultInjector
) -> tuple[AssistCommand, str | None]:
    """One assistance step behind the guards: an injected solver failure takes the
    assistance's own fallback (or a hold, if it has none); an exception becomes a hold and
    a recorded status, never the end of the run (E16)."""
    try:
        if faults.solver_fails():
            fallback = getattr(assist, "fallback", None)
            if fallback is None:
                return AssistCommand(c_d=np.zeros(3), status=Status.ERROR), None
            return fallback(obs), None
        return assist.step(obs), None
    except Exception as exc:  # any failure of the assistance: hold, record, go on
        return AssistCommand(c_d=np.zeros(3), status=Status.ERROR), f"{type(exc).__name__}: {exc}"


def _assemble(
    rec: _Recorder,
    world: World,
    sonar_t: list[float],
    sonar_range: list[FloatArray],
    sonar_points: list[FloatArray],
    mpc_rows: list[tuple[float, int, float, int, FloatArray]],
    params: SystemParams,
) -> dict[str, np.ndarray]:
    n_units = len(params.sonar.units)
    k = params.mpc.horizon_steps
    clearance = _clearance(rec.x_s[:, :2], world.walls) - params.robot.radius_m
    arrays: dict[str, np.ndarray] = {
        "t": rec.t,
        "x_s": rec.x_s,
        "xd_s": rec.xd_s,
        "x_m": rec.x_m,
        "x_h": rec.x_h,
        "f_m": rec.f_m,
        "f_c": rec.f_c,
        "c_d": rec.c_d,
        "qd_s_des": rec.qd_s_des,
        "collision": rec.collision,
        "clutch": rec.clutch,
        "hold": rec.hold,
        "clearance": clearance,
        "sonar_t": np.asarray(sonar_t, dtype=float),
        "sonar_range": np.asarray(sonar_range, dtype=float).reshape(-1, n_units),
        "sonar_points": np.asarray(sonar_points, dtype=float).reshape(-1, n_units, 2),
        "walls": np.asarray(world.walls, dtype=float).reshape(-1, 4),
        "mpc_t": np.array([r[0] for r in mpc_rows], dtype=float),
        "mpc_status": np.array([r[1] for r in mpc_rows], dtype=np.int8),
        "mpc_solve_ms": np.array([r[2] for r in mpc_rows], dtype=float),
        "mpc_active_constraints": np.array([r[3] for r in mpc_rows], dtype=np.int32),
        "mpc_predicted": np.array(
            [_pad_prediction(r[4], k) for r in mpc_rows], dtype=float
        ).reshape(-1, k, 3),
    }
    if world.path is not None:
        arrays["path"] = np.asarray(world.path, dtype=float)
    return arrays


def _pad_prediction(pred: FloatArray, k: int) -> FloatArray:
    out = np.full((k, 3), np.nan)
    p = np.asarray(pred, dtype=float).reshape(-1, 3)[:k]
    out[: p.shape[0]] = p
    return out


def _clearance(xy: FloatArray, walls: FloatArray, chunk: int = 1024) -> FloatArray:
    """Distance from each robot centre to the nearest wall [m].

    Chunked, and exact culling per chunk: no point of a chunk is nearer to its nearest wall
    than ``d(p0) + extent``, so farther walls are skipped.
    """
    if walls.shape[0] == 0:
        return np.full(xy.shape[0], np.inf)
    out = np.empty(xy.shape[0])
    for lo in range(0, xy.shape[0], chunk):
        block = xy[lo : lo + chunk]
        d0 = point_segment_distance(block[:1], walls)[0]
        extent = float(np.hypot(*(block - block[0]).T).max())
        candidates = walls[d0 <= d0.min() + 2.0 * extent + 1e-9]
        out[lo : lo + chunk] = point_segment_distance(block, candidates).min(axis=1)
    return out
