"""The transport-free node core: the assistance on a live robot, one :meth:`step` at a time.

:class:`NodeCore` holds the state and the blocks of the simulation loop (the assistance
of :func:`~mpcteleop.avoidance.registry.make_assist`, the obstacle model of mapping/, the
watchdog's guards, the collision monitor, the teleoperation map). An adapter hands it every
message as an input of :mod:`.inputs` (:meth:`take`) and calls :meth:`step` on its own
clock every ``node.control_period_s``; what :meth:`step` returns is what it publishes. The
core never reads a clock: time is what the adapter says, so tests drive it with a fake one.

In :meth:`step` at time t, in the loop's order (sense before avoid):

1. **avoid**: on the solve schedule (every ``sim.solve_period_ticks * sim.tick_s`` of the
   node's clock, from the first step; a late step does not queue solves) the assistance
   gets an :class:`~mpcteleop.avoidance.base.Observation` of the latest data and its c_d
   is held until the next solve (a zero-order hold);
2. **operate**: the operator's intent (the latest hand force, or the force of the latest
   joystick twist) becomes the robot command through the teleoperation map
   (:mod:`.command`), with the held c_d;
3. **guard**, each of which is tested:

   - operator input older than ``node.operator_timeout_s``: zero velocity;
   - odometry older than ``node.odom_timeout_s`` (or none yet): zero velocity;
   - an assistance step that raised, or answered with a command that is not finite: zero
     velocity until a good step (a failed or late solve gives the assistance's own
     fallback, E16, which is then checked as any command is);
   - an obstacle stream silent for ``watchdog.sonar_timeout_periods`` of its periods (an
     assistance that needs sensing): no forward translation; turning in place stays free,
     and reversing too, within what the collision monitor lets through on the obstacles
     the assistance last saw (with its own unseen sector, E21, where it keeps one);
     likewise a ring silent while an echo is due (``watchdog.silent_ring_s``);
   - the robot's speed and turn-rate limits, then the collision monitor (when
     ``monitor.enabled``: the speed from which the robot stops before the model, E32),
     then a last check that the command is finite.

Rejected messages (:mod:`.guards`) are counted in :attr:`rejections` and never used.
"""

from __future__ import annotations

import math
import time
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

from ..avoidance.base import STATUS_NAMES, Assistance, AssistCommand, Observation, Status
from ..avoidance.monitor import (
    LIMITED_TICKS,
    limit_speed,
    monitor_limits,
    monitor_obstacles,
    monitor_state,
)
from ..geometry import FloatArray
from ..mapping.adapters import make_obstacle_model
from ..params import SystemParams
from .command import felt_force_of_command, steady_command
from .frames import FrameTree
from .guards import Message, Rejections, check_message
from .inputs import (
    CloudIn,
    NodeOutput,
    OdomIn,
    RangeIn,
    ScanIn,
    SolveReport,
    TransformIn,
    TwistIn,
    WrenchIn,
)
from .params import NodeParams
from .sensing import Sensing, carried_pose

__all__ = ["NodeCore"]

_KIND = {
    TwistIn: "operator twist", WrenchIn: "operator wrench", OdomIn: "odometry",
    ScanIn: "laser scan", CloudIn: "point cloud", RangeIn: "range", TransformIn: "transform",
}  # fmt: skip


class NodeCore:
    """The node's state and its step (module notes).

    Parameters
    ----------
    params : the run's parameters (a preset and ``--params``)
    node : the node's own parameters
    assist : the assistance (``make_assist``)
    warn : where rate-limited warnings go (the adapter's logger)
    """

    def __init__(
        self,
        params: SystemParams,
        node: NodeParams,
        assist: Assistance,
        warn: Callable[[str], None] | None = None,
    ) -> None:
        self.params, self.node, self.assist = params, node, assist
        self.frames = FrameTree(node.base_frame)
        for parent, child, x, y, yaw in node.static_frames:
            self.frames.set(parent, child, (x, y, yaw))
        self.model = make_obstacle_model(assist.obstacles, params)
        self.sensing = Sensing(params, node, self.model, self.frames)
        self.rejections = Rejections(node.warn_interval_s, warn)
        self.needs_sensing = assist.obstacles != "none"
        self.solve_period_s = params.sim.solve_period_ticks * params.sim.tick_s
        self._window_s = params.mpc.forecast_window_s
        # The braking law of the monitor for a command held over a control period.
        self._limits = monitor_limits(params, self.needs_sensing)._replace(
            dt_s=node.control_period_s
        )
        self._reverse_limits = self._limits._replace(enabled=True)
        self._monitor = monitor_state()
        self._mon_obstacles: FloatArray = np.zeros((0, 4))
        self._mon_version = -1
        self._model_obs: Observation | None = None  # the assistance's model of the last solve

        self._pose: FloatArray | None = None
        self._twist = (0.0, 0.0)  # body (v, omega) of the latest odometry
        self._odom_t = -math.inf
        self._hand: FloatArray = np.zeros(3)
        self._hand_t = -math.inf
        self._forces: deque[tuple[float, FloatArray]] = deque()
        self._c_d: FloatArray = np.zeros(3)
        self._assist_failed = False
        self._next_solve: float | None = None
        self.solves = 0
        self.status_counts: Counter[str] = Counter()
        self.holds: Counter[str] = Counter()
        self.rejected_commands = 0
        self.assist_errors: list[str] = []
        self.warmup_s = self._warm_up()
        assist.reset()

    def _warm_up(self) -> float:
        """Compile (or load) every kernel a step calls, before the node's clock starts."""
        t0 = time.perf_counter()
        self.assist.warmup()
        if self.model is not None:
            self.model.warmup()
        scratch = monitor_state()
        limit_speed(
            np.zeros(3), 0.5, 0.0, np.array([[1.0, -1.0, 1.0, 1.0]]), self._reverse_limits, scratch
        )
        felt_force_of_command(self.params.teleop, 0.0, np.zeros(3))
        return time.perf_counter() - t0

    # -- inputs ------------------------------------------------------------------------
    def take(self, msg: Message) -> bool:
        """Use ``msg`` if it passes the checks of :mod:`.guards`; False if rejected."""
        kind = _KIND[type(msg)]
        why = check_message(msg, self.params, self.node)
        if why is None:
            why = self._use(msg)
        if why is not None:
            self.rejections.reject(kind, why, msg.t_s)
            return False
        return True

    def _use(self, msg: Message) -> str | None:
        if isinstance(msg, TwistIn):
            self._hand = self._force_of_twist(msg)
            self._hand_t = msg.t_s
        elif isinstance(msg, WrenchIn):
            self._hand = np.asarray(msg.force, dtype=float)
            self._hand_t = msg.t_s
        elif isinstance(msg, OdomIn):
            return self._odometry(msg)
        elif isinstance(msg, TransformIn):
            self.frames.set(msg.parent, msg.child, msg.pose)
        else:
            pose = self.pose_at(msg.t_s)
            if pose is None:
                return "no odometry yet: the reading cannot be placed"
            if isinstance(msg, ScanIn):
                return self.sensing.scan(msg, pose)
            if isinstance(msg, CloudIn):
                return self.sensing.cloud(msg, pose)
            return self.sensing.range(msg, pose)
        return None

    def _force_of_twist(self, msg: TwistIn) -> FloatArray:
        """The hand force whose steady state is the twist (the inverse map of :mod:`.command`)."""
        from ..teleop import operator_force_for_command

        theta = float(self._pose[2]) if self._pose is not None else 0.0
        qd = np.array([msg.v_m_s, msg.omega_rad_s])
        return operator_force_for_command(self.params.teleop, theta, qd)

    def _odometry(self, msg: OdomIn) -> str | None:
        pose = np.asarray(msg.pose, dtype=float)
        if self._pose is not None and msg.t_s > self._odom_t:
            jump = math.hypot(pose[0] - self._pose[0], pose[1] - self._pose[1])
            if jump > self.node.max_odom_speed_m_s * max(msg.t_s - self._odom_t, 0.05):
                return f"the pose jumped {jump:.3g} m in {msg.t_s - self._odom_t:.3g} s"
        self._pose, self._twist, self._odom_t = pose, (msg.v_m_s, msg.omega_rad_s), msg.t_s
        return None

    def pose_at(self, t_s: float) -> FloatArray | None:
        """The robot pose at ``t_s``: the latest odometry carried along its twist (3,)."""
        if self._pose is None:
            return None
        dt = min(max(t_s - self._odom_t, 0.0), self.node.odom_timeout_s)
        return carried_pose(self._pose, self._twist[0], self._twist[1], dt)

    # -- the step ----------------------------------------------------------------------
    def step(self, now_s: float) -> NodeOutput:
        """Advance the node to ``now_s`` [s] (module notes); what to publish."""
        report = None
        if self._next_solve is None:
            self._next_solve = now_s
        if now_s >= self._next_solve - 1e-9:
            report = self._solve(now_s)
            self._next_solve += self.solve_period_s
            if self._next_solve <= now_s:  # a late step: the schedule starts again from now
                self._next_solve = now_s + self.solve_period_s
        fresh = now_s - self._hand_t <= self.node.operator_timeout_s
        f_m = self._hand if fresh else np.zeros(3)
        self._forces.append((now_s, f_m.copy()))
        while self._forces and self._forces[0][0] < now_s - self._window_s - 1e-9:
            self._forces.popleft()
        pose = self.pose_at(now_s)
        stale: tuple[str, ...] = ()
        share = 1.0
        felt: FloatArray = np.zeros(3)
        if pose is None or now_s - self._odom_t > self.node.odom_timeout_s:
            hold, cmd = "odometry", (0.0, 0.0)
        elif self._assist_failed:
            hold, cmd = "assist_error", (0.0, 0.0)
        else:
            felt = felt_force_of_command(self.params.teleop, float(pose[2]), self._c_d)
            if not fresh:
                hold, cmd = "operator", (0.0, 0.0)
            else:
                hold, cmd, share, stale = self._command(now_s, pose, f_m)
        if not (math.isfinite(cmd[0]) and math.isfinite(cmd[1])):
            self.rejected_commands += 1
            hold, cmd = "assist_error", (0.0, 0.0)
        if not np.all(np.isfinite(felt)):
            felt = np.zeros(3)
        self.holds[hold] += 1
        return NodeOutput(now_s, cmd, felt, hold, share, report, stale)

    def _command(
        self, now_s: float, pose: FloatArray, f_m: FloatArray
    ) -> tuple[str, tuple[float, float], float, tuple[str, ...]]:
        """The guarded command of the operator's force ``f_m`` at ``pose``."""
        rp = self.params.robot
        qd = steady_command(self.params.teleop, float(pose[2]), f_m, self._c_d)
        v = min(rp.max_speed_m_s, max(-rp.max_speed_m_s, float(qd[0])))
        w = min(rp.max_turn_rate_rad_s, max(-rp.max_turn_rate_rad_s, float(qd[1])))
        hold, limits = "none", self._limits
        stale = self.sensing.stale(now_s) if self.needs_sensing else ()
        if stale or (self.needs_sensing and self.sensing.silent_ring(now_s)):
            hold = "stale_sensor" if stale else "silent_ring"
            v = min(v, 0.0)  # no translation forward; reversing passes the monitor below
            limits = self._reverse_limits
        asked = v
        if limits.enabled and v != 0.0:
            v = limit_speed(pose, v, w, self._monitor_obstacles(), limits, self._monitor)
        share = v / asked if asked != 0.0 else 1.0
        return hold, (v, w), share, stale

    def _monitor_obstacles(self) -> FloatArray:
        """The monitor's obstacles: the assistance's model of the last solve (with its
        unseen sector, E21) and the latest echoes of every stream, as the loop's."""
        if self._mon_version != self.sensing.version or self._model_obs is None:
            mobs = self._model_obs
            points = np.reshape(mobs.points, (-1, 2)) if mobs is not None else np.zeros((0, 2))
            segments = mobs.segments if mobs is not None else np.zeros((0, 4))
            seen = np.vstack([points, self.sensing.ring_echoes, self.sensing.extra_points()])
            self._mon_obstacles = monitor_obstacles(seen, segments)
            self._mon_version = self.sensing.version
            self._monitor.clear[0] = -np.inf  # a new set: search it afresh
        return self._mon_obstacles

    def _observation(self, now_s: float, pose: FloatArray) -> Observation:
        times = np.array([t for t, _ in self._forces if t < now_s])
        forces = np.array([f for t, f in self._forces if t < now_s]).reshape(-1, 3)
        v, w = self._twist
        c, s = math.cos(float(pose[2])), math.sin(float(pose[2]))
        extra = self.sensing.extra_points()
        model = self.model
        points = model.points() if model is not None else np.zeros((0, 2))
        segments = model.segments() if model is not None else np.zeros((0, 4))
        if self.assist.obstacles == "points":
            points = np.vstack([points, extra])
        elif self.assist.obstacles == "segments":
            segments = np.vstack([segments, np.hstack([extra, extra])])  # points as E10
        return Observation(
            t_s=now_s, x_s=pose, xd_s=np.array([v * c, v * s, w]), force_t_s=times,
            force=forces, points=points, segments=segments,
        )  # fmt: skip

    def _solve(self, now_s: float) -> SolveReport | None:
        """One assistance step behind the guards (as the loop's): an exception or a
        command that is not finite holds the robot, and is counted."""
        pose = self.pose_at(now_s)
        if pose is None:
            return None
        obs = self._observation(now_s, pose)
        try:
            cmd = self.assist.step(obs)
            error = None
        except Exception as exc:  # any failure of the assistance: hold, count, go on
            cmd, error = (
                AssistCommand(c_d=np.zeros(3), status=Status.ERROR),
                f"{type(exc).__name__}: {exc}",
            )
        c_d = np.asarray(cmd.c_d, dtype=float).reshape(-1)
        if c_d.shape != (3,) or not np.all(np.isfinite(c_d)):
            self.rejected_commands += 1
            error = error or f"the assistance answered c_d = {c_d.tolist()}"
            cmd = replace(cmd, c_d=np.zeros(3), status=Status.ERROR)
            c_d = np.zeros(3)
        if error is not None and len(self.assist_errors) < 100:
            self.assist_errors.append(f"t={now_s:.3f} s: {error}")
        self._assist_failed = cmd.status == Status.ERROR
        self._c_d = c_d
        observe = getattr(self.assist, "observe", None)
        self._model_obs = observe(obs) if observe is not None else obs
        self._mon_version = -1
        self.solves += 1
        self.status_counts[STATUS_NAMES.get(int(cmd.status), str(int(cmd.status)))] += 1
        predicted = np.asarray(cmd.predicted, dtype=float).reshape(-1, 3)
        points = np.asarray(obs.points).reshape(-1, 2)
        segments = np.asarray(obs.segments).reshape(-1, 4)
        return SolveReport(
            now_s, int(cmd.status), float(cmd.solve_ms), int(cmd.active_constraints), c_d,
            predicted, points, segments,
        )  # fmt: skip

    def counters(self) -> dict[str, Any]:
        """The node's counts for ``/diagnostics``: rejections by kind, holds by reason,
        solves by status, commands replaced, monitor limits."""
        return {
            "solves": self.solves,
            "status_counts": dict(self.status_counts),
            "holds": dict(self.holds),
            "rejected": dict(self.rejections.counts),
            "warnings": self.rejections.warnings,
            "rejected_commands": self.rejected_commands,
            "assist_errors": len(self.assist_errors),
            "empty_sweeps": self.sensing.empty_sweeps,
            "monitor_limited_steps": int(self._monitor.counts[LIMITED_TICKS]),
        }
