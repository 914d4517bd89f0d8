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

__all__ = ["OpenLoopResult", "run_open_loop"]


@dataclass(frozen=True)
class OpenLoopResult:
    """Per solve (S): stamps, commands and statistics; per pose (P): the held command and
    the felt force (3.24) at the pose's heading; the final segment stack."""

    solve_ns: np.ndarray
    c_d: FloatArray  # (S, 3) [m/s, m/s, rad/s]
    status: np.ndarray  # (S,) Status codes
    solve_ms: FloatArray  # (S,)
    active_constraints: np.ndarray  # (S,)
    predicted: list[FloatArray]  # S arrays (k, 3)
    points: list[FloatArray]  # S obstacle point sets (P_i, 2), world
    segments_at_solve: list[FloatArray]  # S segment stacks (L_i, 4), world
    pose_ns: np.ndarray
    c_d_held: FloatArray  # (P, 3)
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
    for k, (s_ns, (points, segments)) in enumerate(zip(solve_ns.tolist(), models, strict=True)):
        i = pose_at[k]
        obs = Observation(
            t_s=s_ns * 1e-9,
            x_s=rec.pose[i].copy(),
            xd_s=rec.xd[i].copy(),
            force_t_s=rec.force_ns[f_lo[k] : f_hi[k]] * 1e-9,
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
    felt = np.array(
        [
            felt_force_of_command(params.teleop, th, c)
            for th, c in zip(rec.pose[:, 2], held, strict=True)
        ]
    )
    if progress is not None:
        progress(1.0)
    return OpenLoopResult(
        solve_ns=solve_ns,
        c_d=c_d,
        status=np.asarray(status, dtype=np.int8),
        solve_ms=np.asarray(solve_ms, dtype=float),
        active_constraints=np.asarray(active, dtype=np.int32),
        predicted=predicted,
        points=pts_log,
        segments_at_solve=seg_log,
        pose_ns=rec.pose_ns,
        c_d_held=held,
        felt=felt.reshape(-1, 3),
        segments=seg_log[-1] if seg_log else np.zeros((0, 4)),
        wall_time_s=elapsed,
    )
