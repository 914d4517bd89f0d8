"""The mapper and the assistance run open loop over a recording: what the MPC would have
done, and what the operator would have felt, on a robot that was driven without it.

The rates and the in-tick order are the loop's (:mod:`mpcteleop.sim.loop`): solves every
``params.sim.solve_period_ticks`` from the first pose; at a solve instant the sweeps stamped
at or before it reach the obstacle model first (sense before avoid), the assistance sees
the latest pose and velocity and the hand forces of the forecast window before the instant
(the loop's window: ``forecast_window_s / tick + 1`` ticks, the current one excluded), and
its command applies from the instant plus ``mpc.latency_s``, held until the next one takes
over. Open loop: the recorded robot does not react, so this is the assistance the operator
would have been offered at each moment of the recording, not a different drive.

Times reach the assistance as the loop's do: seconds since the recording's first message
(:attr:`~.bag_reader.Recording.t0_ns`), computed as ``tick * tick_s`` where a stamp is on the
tick grid, so that a run exported by the project replays its solves on the very numbers
the loop solved (epoch stamps, about 1.7e9 s, would leave the force forecast's line fit
(4.7) a resolution of 0.2 us and its instants off the loop's by rounding). While the
recorded clutch is held the operator feels nothing (the loop's (3.24) is not applied while
indexing), whatever the held command.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..avoidance.base import Assistance, AssistCommand, Observation, Status
from ..geometry import FloatArray
from ..params import SystemParams
from ..teleop import felt_force_of_command
from .bag_reader import Recording
from .frames import to_world
from .obstacle_timeline import model_timeline

__all__ = ["OpenLoopResult", "run_open_loop", "seconds_since"]


@dataclass(frozen=True)
class OpenLoopResult:
    """Per solve (S): stamps, commands and statistics; per pose (P): the held command, the
    clutch and the felt force (3.24) at the pose's heading; the final segment stack.
    ``t0_ns`` is the time origin of ``solve_t_s`` and ``pose_t_s`` [s]."""

    t0_ns: int
    solve_ns: np.ndarray
    solve_t_s: FloatArray  # (S,) [s] since t0_ns
    c_d: FloatArray  # (S, 3) [m/s, m/s, rad/s]
    status: np.ndarray  # (S,) Status codes
    solve_ms: FloatArray  # (S,)
    active_constraints: np.ndarray  # (S,)
    predicted: list[FloatArray]  # S arrays (k, 3)
    points: list[FloatArray]  # S obstacle point sets (P_i, 2), world
    segments_at_solve: list[FloatArray]  # S segment stacks (L_i, 4), world
    pose_ns: np.ndarray
    pose_t_s: FloatArray  # (P,) [s] since t0_ns
    c_d_held: FloatArray  # (P, 3)
    clutch: np.ndarray  # (P,) bool: the recorded clutch held (nothing felt)
    felt: FloatArray  # (P, 3) [N, N, N m]
    segments: FloatArray  # (L, 4) at the end
    wall_time_s: float


def _step(assist: Assistance, obs: Observation) -> AssistCommand:
    # As the loop's guard: an assistance that raises holds (c_d = 0) and says so.
    try:
        cmd = assist.step(obs)
    except Exception:
        return AssistCommand(c_d=np.zeros(3), status=Status.ERROR)
    if not np.all(np.isfinite(cmd.c_d)):
        return AssistCommand(c_d=np.zeros(3), status=Status.ERROR, solve_ms=cmd.solve_ms)
    return cmd


def seconds_since(ns: np.ndarray, t0_ns: int, tick_ns: int, tick_s: float) -> FloatArray:
    """Stamps ``ns`` [ns] as seconds since ``t0_ns``, the loop's way: ``n * tick_s`` for a
    stamp n ticks of ``tick_ns`` after it (the quotient is then exact), a fraction of
    ticks otherwise."""
    ticks = (np.asarray(ns, dtype=np.int64) - np.int64(t0_ns)) / tick_ns
    out: FloatArray = ticks * tick_s
    return out


def run_open_loop(
    rec: Recording,
    params: SystemParams,
    assist: Assistance,
    progress: Callable[[float], None] | None = None,
) -> OpenLoopResult:
    """Run ``assist`` (and the obstacle model it asks for) over ``rec``."""
    dt = params.sim.tick_s
    dt_ns = round(dt * 1e9)
    period_ns = params.sim.solve_period_ticks * dt_ns
    latency_ns = round(params.mpc.latency_s / dt) * dt_ns
    window_ns = (max(2, round(params.mpc.forecast_window_s / dt) + 1) - 1) * dt_ns
    t0, t_end = int(rec.pose_ns[0]), int(rec.pose_ns[-1])
    solve_ns = np.arange(t0, t_end + 1, period_ns, dtype=np.int64)

    def secs(ns: np.ndarray) -> FloatArray:
        return seconds_since(ns, rec.t0_ns, dt_ns, dt)

    solve_t, force_t = secs(solve_ns), secs(rec.force_ns)

    # Each sweep at the pose of its instant (the latest odometry at or before it).
    at = np.clip(np.searchsorted(rec.pose_ns, rec.sweep_ns, side="right") - 1, 0, None)
    sweep_poses = rec.pose[at] if len(at) else np.zeros((0, 3))
    world = [to_world(p, s) for p, s in zip(sweep_poses, rec.sweeps, strict=True)]
    models = model_timeline(assist.obstacles, params, rec.sweep_ns, world, sweep_poses, solve_ns)
    assist.warmup()
    assist.reset()

    cds, status, solve_ms, active, predicted, pts_log, seg_log = [], [], [], [], [], [], []
    pose_at = np.clip(np.searchsorted(rec.pose_ns, solve_ns, side="right") - 1, 0, None)
    f_lo = np.searchsorted(rec.force_ns, solve_ns - window_ns, side="left")
    f_hi = np.searchsorted(rec.force_ns, solve_ns, side="left")
    clock = time.perf_counter()
    for k, (points, segments) in enumerate(models):
        i = pose_at[k]
        obs = Observation(
            t_s=float(solve_t[k]),
            x_s=rec.pose[i].copy(),
            xd_s=rec.xd[i].copy(),
            force_t_s=force_t[f_lo[k] : f_hi[k]],
            force=rec.force[f_lo[k] : f_hi[k]],
            points=points,
            segments=segments,
        )
        cmd = _step(assist, obs)
        cds.append(np.asarray(cmd.c_d, dtype=float))
        status.append(cmd.status)
        solve_ms.append(cmd.solve_ms)
        active.append(cmd.active_constraints)
        predicted.append(np.asarray(cmd.predicted, dtype=float).reshape(-1, 3))
        pts_log.append(points)
        seg_log.append(segments)
        if progress is not None and k % 50 == 0:
            progress(k / max(len(solve_ns), 1))
    elapsed = time.perf_counter() - clock

    c_d = np.asarray(cds, dtype=float).reshape(-1, 3)
    # Zero-order hold of each command from its solve + latency until the next takes over.
    applied = np.searchsorted(solve_ns + latency_ns, rec.pose_ns, side="right") - 1
    held = np.where((applied >= 0)[:, None], c_d[np.clip(applied, 0, None)], 0.0)
    # The clutch of each pose: the latest clutch message at or before it (none: not held).
    clutch = np.zeros(len(rec.pose_ns), dtype=bool)
    if rec.clutch.size:
        at_clutch = np.searchsorted(rec.clutch_ns, rec.pose_ns, side="right") - 1
        clutch = (at_clutch >= 0) & rec.clutch[np.clip(at_clutch, 0, None)]
    felt = np.array(
        [
            np.zeros(3) if idx else felt_force_of_command(params.teleop, th, c)
            for th, c, idx in zip(rec.pose[:, 2], held, clutch, strict=True)
        ]
    )
    if progress is not None:
        progress(1.0)
    return OpenLoopResult(
        t0_ns=rec.t0_ns,
        solve_ns=solve_ns,
        solve_t_s=solve_t,
        c_d=c_d,
        status=np.asarray(status, dtype=np.int8),
        solve_ms=np.asarray(solve_ms, dtype=float),
        active_constraints=np.asarray(active, dtype=np.int32),
        predicted=predicted,
        points=pts_log,
        segments_at_solve=seg_log,
        pose_ns=rec.pose_ns,
        pose_t_s=secs(rec.pose_ns),
        c_d_held=held,
        clutch=clutch,
        felt=felt.reshape(-1, 3),
        segments=seg_log[-1] if seg_log else np.zeros((0, 4)),
        wall_time_s=elapsed,
    )
