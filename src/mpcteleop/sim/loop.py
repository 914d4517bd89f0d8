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

Steps 3-6 are one compiled kernel (:mod:`.plant`). Between two events of steps 1-2 (and
the re-plans of the operator) the force of a driving operator is a law of the handle and
the robot, and the kernel runs the whole stretch of ticks in one call
(:meth:`Simulation.advance`); every tick is the same as when stepped alone.

Guards (:mod:`.watchdog`) stand between the hardware and the rest: the hand-force reading
is checked before anything uses it, a command that is not finite becomes zero, an
assistance that raises is held (the run goes on), and an assistance that needs sensing
holds the robot while the sonar data is stale. Faults (:mod:`.faults`, ``[faults]``) are
injected at the same places, so the guards can be tested.

Every block, the obstacle model, the operator and the assistance compile (or load from the
cache) their kernels before the wall clock starts (:func:`_warm_up`): the manifest's
``realtime_factor`` and ``wall_time_s`` time the loop only, ``warmup_s`` the rest.

:class:`Simulation` holds the wiring and the state, and :meth:`Simulation.step` is the one
tick above; :func:`run` advances it for a fixed duration, the cockpit steps it against the
wall clock, and viewers read :meth:`Simulation.snapshot`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from typing import Protocol

import numpy as np

from .. import __version__
from ..avoidance.base import Assistance, AssistCommand, Observation, Status
from ..avoidance.monitor import LIMITED_TICKS, ONSETS, monitor_obstacles, monitor_state
from ..config import params_to_dict
from ..geometry import FloatArray, segments_near
from ..mapping.adapters import make_obstacle_model
from ..master import Master, MasterState
from ..params import SystemParams
from ..robot import Robot
from ..sonar import SonarRing
from ..teleop import TeleopController
from . import plant as pl
from .faults import FaultInjector
from .hand import LAW_INDEXING, HandLaw, given_force
from .operators import LawOperator, Operator, OperatorView
from .record import Recorder, assemble, pad_prediction
from .snapshot import Snapshot
from .trace import Trace
from .watchdog import Hold, RingMonitor, Watchdog, WatchdogState
from .world import World

__all__ = ["RunInfo", "Simulation", "run"]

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


class Simulation:
    """The teleoperated robot in ``world``, advanced one tick at a time.

    Parameters
    ----------
    world : walls and a start pose (required)
    params : every parameter of the run
    assist : the assistance method (``NoAssistance`` for plain teleoperation)
    operator : the hand; asked once per tick
    seed : seeds the sonar noise and the faults; the same seed gives the same trace
    info : labels for the manifest (default from the world, assistance and operator)
    handle_start : (3,) initial handle pose about the workspace centre (default centred);
        a displaced handle starts the run with a tracking error ``-k_p handle_start``
    capacity_ticks : ticks to preallocate for the record (a run's length)
    keep_ticks : None records every tick (for :meth:`trace`); otherwise only about the last
        ``keep_ticks`` are kept, for a drive of open length (at least the force window)

    Notes
    -----
    Building one compiles (or loads) every kernel it will call, so that :meth:`step` never
    does. It is not thread-safe: one thread steps it and takes its snapshots.
    """

    def __init__(
        self,
        world: World,
        params: SystemParams,
        assist: Assistance,
        operator: Operator,
        seed: int,
        info: RunInfo | None = None,
        handle_start: FloatArray | None = None,
        capacity_ticks: int = 1 << 16,
        keep_ticks: int | None = None,
    ) -> None:
        if world.start is None:
            raise ValueError(f"world {world.name!r} has no start pose; give one")
        self.world, self.params, self.assist, self.operator = world, params, assist, operator
        self.info = info or RunInfo(world.name, assist.name, operator.name, seed)
        sim = params.sim
        self.dt = dt = sim.tick_s
        self._rng = np.random.default_rng(seed)

        self._teleop = teleop = TeleopController(params.teleop, dt)
        self._robot = robot = Robot(params.robot, dt)
        self._master = master = Master(params.master, dt)
        self._ring = SonarRing(params.sonar)
        self._kp = kp = np.asarray(params.teleop.scaling)
        self._workspace = np.asarray(params.master.workspace)
        start = np.asarray(world.start, dtype=float)

        r_state = robot.initial_state(start)
        m_state = master.initial_state(offset=start / kp)  # X_s = k_p X_m at the start
        if handle_start is not None:
            m_state.x = np.asarray(handle_start, dtype=float).copy()
        self._plant = pl.PlantState(
            pose=r_state.pose,
            xd=r_state.xd,
            speeds=np.zeros(2),
            handle=m_state.x,
            handle_rate=m_state.xd,
            offset=m_state.offset.copy(),
            filt=np.zeros((3, 3)),
            hand=np.zeros(3),
            clock=np.array([-np.inf, 0.0, 0.0]),  # last good hand sample, sweep, echo [s]
            counts=np.zeros(5, dtype=np.int64),
        )
        self._s_state = self._ring.initial_state()
        self._mapper = mapper = make_obstacle_model(assist.obstacles, params)
        self._faults = FaultInjector(params.faults, seed)
        self._watchdog = watchdog = Watchdog(params.watchdog, sim.sonar_period_ticks * dt)
        self._w_state = WatchdogState()
        self._ring_monitor = RingMonitor(params.watchdog, params.sonar)
        self._hold = Hold.NONE
        self._assist_errors: list[str] = []
        self._empty_sweeps = 0  # sweeps that arrived with every reading lost
        self._plant_params = pl.plant_params(
            params, teleop, master, robot, watchdog.sonar_timeout_s, assist.obstacles != "none"
        )
        self._law_operator = operator if isinstance(operator, LawOperator) else None

        self._sonar_every = sim.sonar_period_ticks
        if params.sonar.schedule == "sequential":
            self._sonar_every = max(1, sim.sonar_period_ticks // len(params.sonar.units))
        self._solve_every = sim.solve_period_ticks
        self._latency_ticks = round(params.mpc.latency_s / dt)
        self._window_ticks = max(2, round(params.mpc.forecast_window_s / dt) + 1)
        robot_p = params.robot
        self._near_reach = robot_p.radius_m + 2.0 * robot_p.max_speed_m_s * dt * _NEAR_REFRESH_TICKS
        if keep_ticks is not None:
            keep_ticks = max(keep_ticks, self._window_ticks)
        self._rec = Recorder(capacity_ticks, keep_ticks)
        self._rows_of: dict[str, np.ndarray] | None = None  # the arrays of ...
        self._rows: pl.TickRows | None = None  # ... their rows for the plant kernel
        self._pending: list[tuple[int, FloatArray]] = []
        self._c_d: FloatArray = np.zeros(3)
        self._near = segments_near(world.walls, start[:2], self._near_reach)
        # The collision monitor's obstacles: the latest observation's, and those in reach.
        self._monitor = monitor_state()
        self._mon_all: FloatArray = np.zeros((0, 4))
        self._mon_near: FloatArray = self._mon_all
        mon = self._plant_params.monitor
        stop_m = (robot_p.max_speed_m_s + 0.5 * mon.decel_m_s2 * dt) ** 2 / (2.0 * mon.decel_m_s2)
        self._mon_reach = mon.radius_m + stop_m + self._near_reach - robot_p.radius_m
        self._obs: Observation | None = None  # the last assistance step's input ...
        self._cmd: AssistCommand | None = None  # ... and output, for snapshots
        self.n = 0  # ticks run
        self._wall_s = 0.0  # wall time spent in step [s]
        blocks: list[_WarmsUp] = [teleop, master, robot, operator, assist, _PlantWarmUp(self)]
        self.warmup_s = _warm_up(blocks if mapper is None else [*blocks, mapper])
        assist.reset()

    @property
    def t_s(self) -> float:
        """Simulated time of the ticks run [s] (``n * dt``)."""
        return self.n * self.dt

    @property
    def pose(self) -> FloatArray:
        """(3,) the robot pose now (a copy)."""
        return self._plant.pose.copy()

    def keep_last(self, ticks: int) -> None:
        """From now on keep only about the last ``ticks`` ticks (no :meth:`trace` after)."""
        self._rec.keep_ticks = max(ticks, self._window_ticks)

    def step(self) -> None:
        """Run one tick (the module notes give its order)."""
        self.advance(1)

    def advance(self, limit: int) -> int:
        """Run at least one tick and at most ``limit``; return the ticks run.

        Ticks between two events (a sweep, a solve, a command taking over, a refresh of the
        walls near the robot, a fault of the hand reading, the operator taking or letting go
        of the clutch) run as one compiled stretch when the operator is a
        :class:`~.operators.LawOperator` (:mod:`.plant`); every tick is the same either way.
        """
        wall = time.perf_counter()
        n = self.n
        self._events(n)
        law: HandLaw | None = None
        span = min(limit, self._quiet_ticks(n))
        operator = self._law_operator
        if span > 1 and operator is not None:
            law = operator.hand_law(self._view(n))
        if law is not None:
            clutch = law.kind == LAW_INDEXING
            done = self._run(n, min(span, law.ticks), law, missing=False, clutch=clutch)
        else:
            # 3. operate: any operator, one tick; the reading passes the guard in the kernel
            action = self.operator.step(self._view(n))
            reading = self._faults.hand_reading(n * self.dt, action.force)
            law = given_force(np.zeros(3) if reading is None else np.asarray(reading, dtype=float))
            done = self._run(n, 1, law, missing=reading is None, clutch=action.clutch)
        self._wall_s += time.perf_counter() - wall
        return done

    def _events(self, n: int) -> None:
        """Steps 1 and 2 of tick ``n`` (sense, avoid), and the command that takes over."""
        dt, rec, faults, mapper = self.dt, self._rec, self._faults, self._mapper
        t = n * dt
        x_s = self._plant.pose.copy()
        if n % _NEAR_REFRESH_TICKS == 0:
            self._near = segments_near(self.world.walls, x_s[:2], self._near_reach)
            self._cull_monitor(x_s)

        # 1. sense
        if n % self._sonar_every == 0 and faults.sonar_alive(t):
            self._s_state, sweep = self._ring.sweep(self._s_state, x_s, self.world.walls, self._rng)
            ranges, points = faults.drop_echoes(sweep.ranges, sweep.points)
            if np.isnan(ranges[sweep.fired]).all():
                self._empty_sweeps += 1  # every reading lost: no more sensing than no sweep
            else:
                self._plant.clock[1] = t  # readings arrived: sensing is fresh
            self._ring_monitor.sweep(t, x_s, ranges, sweep.fired, self._plant.clock)
            rec.sonar_t.append(t)
            rec.sonar_range.append(ranges)
            rec.sonar_points.append(points)
            if mapper is not None:
                mapper.push(points, x_s)

        # 2. avoid
        if n % self._solve_every == 0:
            lo = max(0, n - self._window_ticks + 1)
            force_hist = rec.window("f_m", lo, n) if n > 0 else np.zeros((0, 3))
            obs = Observation(
                t_s=t,
                x_s=x_s,
                xd_s=self._plant.xd.copy(),
                force_t_s=np.arange(lo, n) * dt,
                force=force_hist,
                points=mapper.points() if mapper is not None else np.zeros((0, 2)),
                segments=mapper.segments() if mapper is not None else np.zeros((0, 4)),
            )
            cmd, error = _assist_step(self.assist, obs, faults)
            if error is not None:
                self._assist_errors.append(f"t={t:.3f} s: {error}")
            self._hold = Hold.ASSIST_ERROR if cmd.status == Status.ERROR else Hold.NONE
            self._pending.append(
                (n + self._latency_ticks, self._watchdog.command(self._w_state, cmd.c_d))
            )
            rec.mpc_rows.append(
                (t, cmd.status, cmd.solve_ms, cmd.active_constraints, cmd.predicted)
            )
            self._obs, self._cmd = obs, cmd
            if self._plant_params.monitor.enabled:
                # the assistance's own model (an MPC's holds the unseen arc, E21: no data,
                # no go backward either) and the latest sweep's echoes (a wall the mapper
                # has not yet made a segment of is still in the way)
                model = getattr(self.assist, "observe", None)
                mobs = model(obs) if model is not None else obs
                echoes = rec.sonar_points[-1] if rec.sonar_points else np.zeros((0, 2))
                seen = np.vstack([np.reshape(mobs.points, (-1, 2)), echoes])
                self._mon_all = monitor_obstacles(seen, mobs.segments)
                self._cull_monitor(x_s)
        pending = self._pending
        while pending and pending[0][0] <= n:
            self._c_d = np.ascontiguousarray(pending.pop(0)[1], dtype=float)

    def _cull_monitor(self, x_s: FloatArray) -> None:
        """Hand the monitor the obstacles within its reach of ``x_s``: those it can meet
        before the next refresh, stopping from top speed."""
        if self._mon_all.shape[0] or self._mon_near.shape[0]:
            self._mon_near = segments_near(self._mon_all, x_s[:2], self._mon_reach)
            self._monitor.clear[0] = -np.inf  # a new set: search it afresh

    def _quiet_ticks(self, n: int) -> int:
        """Ticks from ``n`` on (n included) before the next event of :meth:`_events`, or a
        change of the hand reading's faults."""
        ahead = [
            _NEAR_REFRESH_TICKS - n % _NEAR_REFRESH_TICKS,
            self._sonar_every - n % self._sonar_every,
            self._solve_every - n % self._solve_every,
            self._faults.hand_clean_ticks(n, self.dt),
        ]
        if self._pending:
            ahead.append(self._pending[0][0] - n)
        return max(1, min(ahead))

    def _run(self, n: int, count: int, law: HandLaw, *, missing: bool, clutch: bool) -> int:
        """Steps 3-6 of ticks ``n`` ... (at most ``count``) in the compiled kernel."""
        rec = self._rec
        rec.row(n + count - 1)  # room for the ticks (may drop early rows: base moves)
        rows = self._rows
        if rows is None or self._rows_of is not rec.arrays:  # grown, or early rows dropped
            self._rows_of = a = rec.arrays
            rows = self._rows = pl.TickRows(*(a[name] for name in pl.TickRows._fields))
        done = pl.run_ticks(
            n, count, n - rec.base, law, missing, clutch, self._c_d, self._hold, self._near,
            self._mon_near, self._monitor, self._plant, self._plant_params, rows,
        )  # fmt: skip
        self.n = n + done
        return int(done)

    def _view(self, n: int) -> OperatorView:
        """What the operator perceives at tick ``n`` (copies: the plant state moves on)."""
        s = self._plant
        m_state = MasterState(
            x=s.handle.copy(),
            xd=s.handle_rate.copy(),
            offset=s.offset.copy(),
            clutch=bool(s.counts[pl.CLUTCH]),
        )
        return OperatorView(
            t_s=n * self.dt,
            x_h=m_state.x,
            xd_h=m_state.xd,
            x_s=s.pose.copy(),
            offset=m_state.offset,
            scaling=self._kp,
            workspace=self._workspace,
            centred=partial(self._master.centred, m_state),
        )

    def snapshot(self) -> Snapshot:
        """The state after the last tick, copied (see :class:`~.snapshot.Snapshot`)."""
        rec, n_units = self._rec, len(self.params.sonar.units)
        last = self.n - 1 - rec.base
        a = rec.arrays

        def tick_row(name: str, width: int) -> FloatArray:
            return a[name][last].copy() if last >= 0 else np.zeros(width)

        obs, cmd = self._obs, self._cmd
        k = self.params.mpc.horizon_steps
        return Snapshot(
            tick=self.n,
            t_s=self.t_s,
            x_s=self._plant.pose.copy(),
            xd_s=self._plant.xd.copy(),
            x_h=self._plant.handle.copy(),
            f_m=tick_row("f_m", 3),
            f_c=tick_row("f_c", 3),
            c_d=tick_row("c_d", 3),
            clutch=bool(a["clutch"][last]) if last >= 0 else False,
            hold=int(a["hold"][last]) if last >= 0 else Hold.NONE,
            in_contact=bool(self._plant.counts[pl.IN_CONTACT]),
            contacts=int(self._plant.counts[pl.CONTACTS]),
            sweep=len(rec.sonar_t),
            sonar_range=_last_or_nan(rec.sonar_range, (n_units,)),
            sonar_points=_last_or_nan(rec.sonar_points, (n_units, 2)),
            solves=len(rec.mpc_rows),
            points=obs.points.copy() if obs is not None else np.zeros((0, 2)),
            segments=obs.segments.copy() if obs is not None else np.zeros((0, 4)),
            predicted=pad_prediction(cmd.predicted, k)
            if cmd is not None
            else np.full((k, 3), np.nan),
            status=int(cmd.status) if cmd is not None else int(Status.OK),
            solve_ms=float(cmd.solve_ms) if cmd is not None else 0.0,
            monitor=float(a["monitor"][last]) if last >= 0 else 1.0,
            active_constraints=int(cmd.active_constraints) if cmd is not None else 0,
        )

    def trace(self) -> Trace:
        """The trace of every tick run so far, with its manifest.

        Raises
        ------
        RuntimeError
            When built with ``keep_ticks``, once early ticks were dropped.
        """
        params, dt, n, info = self.params, self.dt, self.n, self.info
        arrays = assemble(self._rec, n, self.world, params)
        if self._mapper is not None:
            arrays["segments"] = self._mapper.segments()
        elapsed = self._wall_s
        w_state, assist_errors = self._w_state, self._assist_errors
        manifest = {
            "version": __version__,
            "scenario": info.scenario,
            "assist": info.assist,
            "operator": info.operator,
            "seed": info.seed,
            "duration_s": n * dt,
            "wall_time_s": elapsed,
            "warmup_s": self.warmup_s,
            "realtime_factor": (n * dt) / elapsed if elapsed > 0 else math.inf,
            "params": params_to_dict(params),
            "tick_order": ["sense", "avoid", "operate", "teleoperate", "integrate", "record"],
            "guards": {
                "rejected_hand_samples": int(self._plant.counts[pl.REJECTED_HAND]),
                "silent_hand_ticks": int(self._plant.counts[pl.SILENT_TICKS]),
                "rejected_commands": w_state.rejected_command,
                "empty_sweeps": self._empty_sweeps,
                "assist_errors": len(assist_errors),
                "first_assist_errors": assist_errors[:5],
                "monitor_limited_ticks": int(self._monitor.counts[LIMITED_TICKS]),
                "monitor_onsets": int(self._monitor.counts[ONSETS]),
                **self._ring_monitor.guards(arrays["hold"]),
            },
        }
        return Trace(arrays=arrays, manifest=manifest)


def _last_or_nan(rows: list[FloatArray], shape: tuple[int, ...]) -> FloatArray:
    return np.array(rows[-1], dtype=float) if rows else np.full(shape, np.nan)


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
    observer: Callable[[Snapshot], None] | None = None,
) -> Trace:
    """Simulate the teleoperated robot in ``world`` for ``duration_s`` and return its trace.

    Parameters
    ----------
    world, params, assist, operator, seed, info, handle_start : as for :class:`Simulation`
    duration_s : simulated time [s]
    progress : called now and then with the share of the run done, in [0, 1]
    stop_when : asked every ``_STOP_CHECK_TICKS`` with the robot pose (3,); True ends the
        run there (for example at the goal), and the trace holds the ticks run so far
    observer : shown the :meth:`Simulation.snapshot` after ticks 0, 20, 40, ... (every
        ``_OBSERVE_TICKS``: a live view's 50 Hz)
    """
    n_ticks = round(duration_s / params.sim.tick_s)
    sim = Simulation(
        world, params, assist, operator, seed, info, handle_start, capacity_ticks=n_ticks
    )
    checks = [1000] + [_OBSERVE_TICKS] * (observer is not None)
    checks += [_STOP_CHECK_TICKS] * (stop_when is not None)
    while sim.n < n_ticks:
        # Stretches end at the ticks after which the callbacks are due.
        n = sim.n
        limit = min([n_ticks - n] + [(-n) % every + 1 for every in checks])
        n = sim.n + sim.advance(limit) - 1  # the last tick run
        if observer is not None and n % _OBSERVE_TICKS == 0:
            observer(sim.snapshot())
        if progress is not None and n % 1000 == 0:
            progress(n / max(n_ticks, 1))
        if stop_when is not None and n % _STOP_CHECK_TICKS == 0 and stop_when(sim.pose):
            break
    if progress is not None:
        progress(1.0)
    return sim.trace()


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


class _PlantWarmUp:
    """Compiles (or loads) :func:`~.plant.run_ticks` for a run, for both kinds of call, on
    scratch copies of its state and record (the run is left as it was)."""

    def __init__(self, sim: Simulation) -> None:
        self.sim = sim

    def warmup(self) -> None:
        sim = self.sim
        scratch = pl.PlantState(*(np.copy(f) for f in sim._plant))
        record = sim._rec.arrays
        rows = pl.TickRows(
            *(np.zeros((2, *record[k].shape[1:]), record[k].dtype) for k in pl.TickRows._fields)
        )
        law = given_force(np.zeros(3))
        mon = monitor_state()
        args = (np.zeros(3), 0, sim._near, sim._mon_near, mon, scratch, sim._plant_params, rows)
        pl.run_ticks(0, 1, 0, law, False, False, *args)
        if sim._law_operator is not None:
            stretch = law._replace(index_limit=np.full(3, np.inf))
            pl.run_ticks(0, 2, 0, stretch, False, False, *args)
