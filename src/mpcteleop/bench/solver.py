"""Solver benchmark: every solver on the same MPC problems near walls, timed in one run.

Problems come in *episodes*, sequences of consecutive solves, so that each solver is
warm-started from its own previous plan as in the loop (E19). Until recorded closed-loop
problems are given (:mod:`.problem_io`), episodes are synthetic: a robot 0.3-1.0 m from a
wall, heading toward it (incidence up to 60 deg) at 0.3-1 m/s with the operator pushing
2-8 N toward it; the plant is the closed-loop model (4.14) driven by the production MPC.
Sets: ``seg10`` / ``seg40`` (a room plus clutter), ``seg10k`` (the seg10 room inside a
10,000-segment map: culling), ``pts240`` (30 sweeps x 8 sonars of the seg10 room, axis
rays as in (4.15), 1 cm range noise). Statistics per solver and set: p50/p99/max step time,
success rate (status OK or INACTIVE, at the status tolerances of the parameters' solver
settings for every solver), cost gap and worst violations against the last solver
named, and the speed-up over it; the same against each reference that ran (``slsqp``,
scipy's SLSQP on the project's kernels, and ``ipopt``, CasADi's IPOPT on the problem written
again symbolically); and the machine load and speed around each solver's run.

Every solver runs inside the loop's assistance built from the same
:class:`~mpcteleop.params.SystemParams` (:class:`BenchAssistance`): its collision radius and
field of view are the system's :class:`~mpcteleop.avoidance.base.Envelope`, so the problems
are the loop's, the unseen arc (E21, E30) included when ``mpc.unseen`` is ``occupied``, and
each plan is judged on the very problem it was solved for.
"""

from __future__ import annotations

import gc
import math
import os
import time
from collections.abc import Sequence
from dataclasses import replace
from typing import Any, Literal

import numpy as np

from ..avoidance.base import Observation, Status
from ..avoidance.mpc.assistance import MpcAssistance
from ..avoidance.mpc.model import rollout
from ..avoidance.mpc.problem import MpcProblem, objective, violations
from ..avoidance.mpc.sqp import SolveResult
from ..geometry import FloatArray, point_segment_distance, ray_cast, world_to_robot
from ..params import SystemParams

__all__ = [
    "JUDGED_AT",
    "REFERENCES",
    "SETS",
    "BenchAssistance",
    "cpu_probe_ms",
    "make_episodes",
    "run_solver_bench",
]

SETS: dict[str, tuple[Literal["points", "segments"], int]] = {
    "seg10": ("segments", 10),
    "seg40": ("segments", 40),
    "seg10k": ("segments", 10_000),
    "pts240": ("points", 10),
}
REFERENCES = ("slsqp", "ipopt")  # the reference solvers, each compared with when run
JUDGED_AT = (1e-4, 1e-6)  # collision [m] and hard tolerances of every plan's objective
_SONAR_DEG = np.array([90.0, 50.0, 30.0, 10.0, -10.0, -30.0, -50.0, -90.0])
Episode = list[Observation]


class BenchAssistance(MpcAssistance):
    """The loop's MPC assistance, keeping the problem of its last solve (:attr:`solved`),
    on which the benchmark judges the plan."""

    solved: MpcProblem | None = None

    def solve(self, problem: MpcProblem, starts: FloatArray) -> SolveResult:
        """Solve as the assistance does, keeping ``problem``."""
        self.solved = problem
        return super().solve(problem, starts)


def _room(rng: np.random.Generator, n_segments: int) -> tuple[FloatArray, FloatArray]:
    """A room with the robot at the origin near its east wall; returns (segments, start)."""
    d = rng.uniform(0.3, 1.0)  # distance to the wall ahead [m]
    half_w, back = rng.uniform(0.9, 1.5), rng.uniform(1.5, 3.0)
    walls = [[d, -half_w, d, half_w], [-back, half_w, d, half_w], [-back, -half_w, d, -half_w]]
    walls.append([-back, -half_w, -back, half_w])
    segs = [list(map(float, w)) for w in walls]
    n_local = n_segments if n_segments <= 40 else 10
    while len(segs) < n_local:
        c = np.array([rng.uniform(-back, d), rng.uniform(-half_w, half_w)])
        a, L = rng.uniform(0.0, math.pi), rng.uniform(0.2, 0.8)
        s = [c[0] - L * math.cos(a) / 2, c[1] - L * math.sin(a) / 2]
        s += [c[0] + L * math.cos(a) / 2, c[1] + L * math.sin(a) / 2]
        if point_segment_distance(np.zeros((1, 2)), np.array([s]))[0, 0] > 0.45:
            segs.append(s)
    out = np.array(segs)
    if n_segments > 40:  # far clutter: the seg10k map
        far = rng.uniform(-100.0, 100.0, (n_segments - out.shape[0], 2))
        far = far[np.hypot(far[:, 0], far[:, 1]) > 6.0]
        while far.shape[0] < n_segments - out.shape[0]:
            more = rng.uniform(-100.0, 100.0, (n_segments, 2))
            far = np.vstack([far, more[np.hypot(more[:, 0], more[:, 1]) > 6.0]])
        far = far[: n_segments - out.shape[0]]
        ang = rng.uniform(0.0, math.pi, far.shape[0])
        dxy = 0.5 * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        out = np.vstack([out, np.hstack([far - dxy, far + dxy])])
    return out, np.array([d])


def _sweep(pose: FloatArray, segs: FloatArray, rng: np.random.Generator) -> FloatArray:
    """Echo points of the 8 front sonars, (4.15) with 1 cm range noise; no echo dropped."""
    ang = pose[2] + np.radians(_SONAR_DEG)
    ranges, _ = ray_cast(np.tile(pose[:2], (8, 1)), ang, segs, 1.7)
    ranges = ranges + rng.normal(0.0, 0.01, 8)
    ok = np.isfinite(ranges) & (ranges <= 1.7)
    return np.stack([pose[0] + ranges * np.cos(ang), pose[1] + ranges * np.sin(ang)], 1)[ok]


def make_episodes(
    kind: Literal["points", "segments"],
    n_segments: int,
    n_episodes: int,
    n_steps: int,
    seed: int = 0,
    params: SystemParams | None = None,
) -> list[Episode]:
    """Synthetic closed-loop episodes near walls (see the module notes)."""
    p = params or SystemParams()
    mpc = p.mpc
    rng = np.random.default_rng(seed)
    driver = BenchAssistance(p, kind, warmup=False)
    model = driver.model
    episodes: list[Episode] = []
    for _ in range(n_episodes):
        segs, _d = _room(rng, n_segments)
        heading = rng.uniform(-math.pi / 3, math.pi / 3)
        speed, push = rng.uniform(0.3, 1.0), rng.uniform(2.0, 8.0)
        rot = rng.uniform(-math.pi, math.pi)  # rotate the whole world
        Rw = np.array([[math.cos(rot), -math.sin(rot)], [math.sin(rot), math.cos(rot)]])
        segs = np.hstack([segs[:, :2] @ Rw.T, segs[:, 2:] @ Rw.T])
        th = rot + heading
        x = np.array([0.0, 0.0, th, speed * math.cos(th), speed * math.sin(th), 0.0])
        trend = rng.normal(0.0, 1.0, 3) * np.array([1.0, 1.0, 0.1])
        sweeps = [
            _sweep(np.array([-speed * j * mpc.step_s * math.cos(th),
                             -speed * j * mpc.step_s * math.sin(th), th]), segs, rng)
            for j in range(60, 0, -1)
        ]  # fmt: skip
        driver.reset()
        episode: Episode = []
        for step in range(n_steps):
            t = step * mpc.step_s
            hist_t = t + np.arange(-20, 1) * 0.01
            f_dir = np.array([math.cos(x[2]), math.sin(x[2]), 0.0])
            force = push * f_dir[None, :] + (hist_t - t)[:, None] * trend[None, :]
            force = force + rng.normal(0.0, 0.05, force.shape)
            sweeps.append(_sweep(x[:3], segs, rng))
            pts = np.vstack(sweeps)[-240:]
            obs = Observation(t_s=t, x_s=x[:3].copy(), xd_s=x[3:].copy(), force_t_s=hist_t,
                              force=force, points=pts, segments=segs)  # fmt: skip
            episode.append(obs)
            cmd = driver.step(obs)
            z = np.zeros(2 * mpc.horizon_steps)
            x0 = x.copy()  # [X_s; X_s_dot], the problem's x0
            z[:2] = np.linalg.lstsq(model.arrays.cd_map, _body(cmd.c_d, x[2]), rcond=None)[0]
            f_now = np.tile(force[-1], (mpc.horizon_steps, 1))
            x = rollout(model, x0, f_now, z, with_jacobian=False).states[1]
        episodes.append(episode)
    return episodes


def _body(c_d: FloatArray, theta: float) -> FloatArray:
    x, y = world_to_robot(math.cos(theta), math.sin(theta), float(c_d[0]), float(c_d[1]))
    return np.array([x, y, c_d[2]])


def _run(
    solver: str, episodes: Sequence[Episode], kind: Literal["points", "segments"],
    p: SystemParams,
) -> dict[str, Any]:  # fmt: skip
    """Walk every episode with one solver; per problem: step time, status, objective, plan.

    The solver settings are ``p.solver`` (``sqp:N`` caps the iterations at N; ``sqp-all``
    sets ``multi_start``: the SQP from every candidate start), whose status
    tolerances classify every solver's plans; the objective judges them all at the fixed
    :data:`JUDGED_AT` tolerances, so that a looser status does not lower a cost.
    """
    mpc = p.mpc
    name, _, cap = solver.partition(":")
    settings = replace(p.solver, max_iter=int(cap)) if cap else p.solver
    if name == "sqp-all":
        name, settings = "sqp", replace(settings, multi_start=True)
    assist = BenchAssistance(p, kind, name, settings=settings)
    for episode in episodes:  # IPOPT: build every graph first, as a CasADi user would
        for obs in episode:
            assist.prepare(obs)
    times: list[float] = []
    status: list[int] = []
    objs: list[float] = []
    col: list[float] = []
    hard: list[float] = []
    gc.disable()
    try:
        for episode in episodes:
            assist.reset()
            for obs in episode:
                assist.solved = None
                t0 = time.perf_counter()
                cmd = assist.step(obs)
                times.append((time.perf_counter() - t0) * 1e3)
                status.append(cmd.status)
                plan, prob = assist.plan, assist.solved
                if prob is None:  # every step solves: not reached
                    raise RuntimeError(f"{solver}: a step returned without solving")
                z = plan if plan is not None else np.zeros(2 * mpc.horizon_steps)
                objs.append(objective(prob, z, *JUDGED_AT))
                c, h = violations(prob, z)
                col.append(c)
                hard.append(h)
    finally:
        gc.enable()
    return {"ms": np.array(times), "status": np.array(status), "obj": np.array(objs),
            "col": np.array(col), "hard": np.array(hard)}  # fmt: skip


def run_solver_bench(
    sets: Sequence[str] = ("seg10", "seg40", "seg10k", "pts240"),
    solvers: Sequence[str] = ("sqp", "slsqp"),
    *,
    n_episodes: int = 10,
    n_steps: int = 8,
    seed: int = 0,
    recorded: Sequence[Episode] | None = None,
    recorded_kind: Literal["points", "segments"] = "segments",
    params: SystemParams | None = None,
) -> dict[str, dict[str, dict[str, float]]]:
    """Time every solver on the same problems against the references among them.

    Parameters
    ----------
    sets : synthetic problem sets (keys of :data:`SETS`)
    solvers : 'sqp', 'slsqp', 'ipopt' (CasADi, needs casadi), 'sqp-all' (multi-start);
        'sqp:N' or 'sqp-all:N' caps the SQP at N
        iterations. The last one named is *the* reference; every reference run
        (:data:`REFERENCES`) is compared with as well
    n_episodes, n_steps, seed : size of each synthetic set
    recorded : episodes of recorded problems (problem_io) to add as the set ``recorded``
    recorded_kind : the obstacle model of the recorded problems

    Returns
    -------
    ``{set: {solver: {p50_ms, p99_ms, max_ms, success_rate, speedup_vs_reference, cost_gap,
    cost_gap_p95, worse_1pct_rate, better_1pct_rate, max_collision_violation_m,
    max_hard_violation, n, ...}}}``;
    cost_gap is the median of ``(J - J_ref) / max(1, |J_ref|)`` with J the penalised
    objective of each plan at :data:`JUDGED_AT` (1e-4 m, 1e-6), speedup the ratio of
    the p50 times, both against the last solver named. For each reference R that was run,
    the same five as ``speedup_vs_R``, ``cost_gap_vs_R``, ``cost_gap_p95_vs_R``,
    ``worse_1pct_rate_vs_R``, ``better_1pct_rate_vs_R`` (the shares of problems where the
    plan costs over 1 % more, or less, than the reference's: a non-convex problem's solvers
    can end in different local minima, either way). The machine load around each solver's run:
    ``load_{1m,5m,15m}_{before,after}`` (``os.getloadavg()``), ``cpu_count``, and
    ``cpu_probe_ms_{before,after}`` (:func:`cpu_probe_ms`). IPOPT's
    CasADi graphs are built before its timed run (one per problem shape).
    """
    p = params or SystemParams()
    jobs: list[tuple[str, Literal["points", "segments"], Sequence[Episode]]] = []
    for name in sets:
        kind, n_seg = SETS[name]
        jobs.append((name, kind, make_episodes(kind, n_seg, n_episodes, n_steps, seed, p)))
    if recorded is not None:
        jobs.append(("recorded", recorded_kind, recorded))
    out: dict[str, dict[str, dict[str, float]]] = {}
    for name, kind, episodes in jobs:
        runs, loads = {}, {}
        for s in solvers:
            before, probe = os.getloadavg(), cpu_probe_ms()
            runs[s] = _run(s, episodes, kind, p)
            loads[s] = _load(before, os.getloadavg()) | {
                "cpu_probe_ms_before": probe,
                "cpu_probe_ms_after": cpu_probe_ms(),
            }
        refs = {"reference": solvers[-1]} | {r: r for r in REFERENCES if r in runs}
        out[name] = {s: _stats(r, {k: runs[v] for k, v in refs.items()}) | loads[s]
                     for s, r in runs.items()}  # fmt: skip
    return out


def cpu_probe_ms(n: int = 100_000, repeats: int = 3) -> float:
    """The best of ``repeats`` timings (ms) of a fixed pure-Python loop of ``n`` steps.

    The load average misses a slow virtual CPU (a shared host can halve a core's speed with
    no load on this machine), so each solver's figures carry this probe: figures from two
    runs compare only as far as their probes agree.
    """
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        acc = 0
        for i in range(n):
            acc += i * i % 7
        best = min(best, time.perf_counter() - t0)
    return best * 1e3


def _load(before: tuple[float, ...], after: tuple[float, ...]) -> dict[str, float]:
    """The machine load around one solver's run: ``os.getloadavg()`` and ``os.cpu_count()``."""
    keys = ("load_1m", "load_5m", "load_15m")
    out = {f"{k}_before": float(v) for k, v in zip(keys, before, strict=True)}
    out |= {f"{k}_after": float(v) for k, v in zip(keys, after, strict=True)}
    return out | {"cpu_count": float(os.cpu_count() or 0)}


def _stats(r: dict[str, Any], refs: dict[str, dict[str, Any]]) -> dict[str, float]:
    """One solver's figures; speed-up and cost gap against each reference run in ``refs``
    (``reference``: the last solver named, with the historical key names)."""
    ok = np.isin(r["status"], [Status.OK, Status.INACTIVE])
    out = {
        "p50_ms": float(np.percentile(r["ms"], 50)),
        "p99_ms": float(np.percentile(r["ms"], 99)),
        "max_ms": float(r["ms"].max()),
        "success_rate": float(ok.mean()),
    }
    for label, ref in refs.items():
        gap = (r["obj"] - ref["obj"]) / np.maximum(1.0, np.abs(ref["obj"]))
        speedup = float(np.median(ref["ms"]) / np.median(r["ms"]))
        if label == "reference":
            out |= {
                "speedup_vs_reference": speedup,
                "cost_gap": float(np.median(gap)),
                "cost_gap_p95": float(np.percentile(gap, 95)),
                "worse_1pct_rate": float((gap > 0.01).mean()),
                "better_1pct_rate": float((gap < -0.01).mean()),
            }
        else:
            out |= {
                f"speedup_vs_{label}": speedup,
                f"cost_gap_vs_{label}": float(np.median(gap)),
                f"cost_gap_p95_vs_{label}": float(np.percentile(gap, 95)),
                f"worse_1pct_rate_vs_{label}": float((gap > 0.01).mean()),
                f"better_1pct_rate_vs_{label}": float((gap < -0.01).mean()),
            }
    return out | {
        "max_collision_violation_m": float(r["col"].max()),
        "max_hard_violation": float(r["hard"].max()),
        "n": float(r["ms"].size),
    }
