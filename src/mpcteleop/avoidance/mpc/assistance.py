"""The MPC assistance of chapters 4 and 5 behind the :class:`.base.Assistance` interface.

Each call builds the problem (4.23) (points, ``mpc-points``) or (5.18) (segments,
``mpc-lines``) from the observation, solves it warm-started from the previous plan shifted by
one step (E19; the first solve, or after a failure, starts from the free-space optimum of
E14, and the better of the two starts by the merit is used), and applies only the first move
(4.25). Outcomes (E16), as :class:`.base.Status`:

- OK: every constraint met; INACTIVE: the same with no obstacle in reach;
- SOFT: the problem is infeasible (e.g. the robot already within r) and the plan uses
  collision slack: its first move is applied (it is the least-violating plan), unless it
  brings the robot nearer to any obstacle it is already within r of: the l1 penalty can
  prefer cutting through a thin wall to get clear fast (the speed limit rules this out when
  the robot starts clear, as a step is shorter than 2r), and a push the force bound cannot
  hold spreads the slack over every row, including a wall behind or beside the robot; then
  the brake below is applied;
- FAILED: the solver broke a speed/force constraint or gave a non-finite plan: the fallback
  *brake* is applied, ``c_d = -(w_x/w_c) P(theta) a f_m_hat``, the command that cancels the
  operator's contribution to the predicted velocity (bounded: f_m_hat is clipped, E15);
- LATE: with a ``deadline_s``, a solve that took longer is replaced by the brake too.

``counts`` tallies the statuses (E16). solve_ms is the wall time of the whole step.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import Literal

import numpy as np

from ...geometry import FloatArray
from ...params import SystemParams
from ..base import (
    STATUS_NAMES,
    AssistCommand,
    Envelope,
    Observation,
    ObstacleModel,
    Status,
)
from .floor import floored
from .forecast import history_needed_s
from .ipopt_reference import IpoptReference
from .model import ClosedLoopModel, build_model
from .problem import (
    MpcProblem,
    build_problem,
    commands,
    first_command,
    nearest_point,
    obstacle_distances,
    shift_plan,
    start_plans,
    violations,
)
from .reference import solve_slsqp
from .sqp import SolveResult, SqpSettings, solve_sqp
from .unseen import place, unseen_template

__all__ = ["APPROACH_TOL_M", "SOLVERS", "MpcAssistance", "closes_on"]

SOLVERS = ("sqp", "slsqp", "ipopt")  # production, and the two references

APPROACH_TOL_M = 1e-3  # a SOFT move may slide along an obstacle within r, not close on it


def closes_on(problem: MpcProblem, states: FloatArray) -> bool:
    """Whether the first move of the predicted ``states`` (k + 1, 3) closes on an obstacle
    the robot is already within r of, by the problem's ``mpc.soft_guard``.

    'nearest': the move heads toward (a positive dot product with) the nearest obstacle
    point, if that one is within r. 'any': the move brings the robot nearer, by more than
    :data:`APPROACH_TOL_M`, to any obstacle within r, and ends deeper than
    ``mpc.soft_band_m`` inside r.
    """
    if problem.obstacles.shape[0] == 0 or states.shape[0] < 2:
        return False
    p0, p1 = problem.x0[:2], states[1, :2]
    r = problem.params.radius_m
    if problem.params.soft_guard == "nearest":
        near = nearest_point(problem)
        if near is None or float(np.hypot(*(near - p0))) >= r:
            return False
        return float((p1 - p0) @ (near - p0)) > 0.0
    d0, d1 = obstacle_distances(problem, p0), obstacle_distances(problem, p1)
    deep = d1 < r - problem.params.soft_band_m
    return bool(np.any((d0 < r) & (d1 < d0 - APPROACH_TOL_M) & deep))


class MpcAssistance:
    """Model-predictive collision avoidance, (4.23) on points or (5.18) on segments.

    Parameters
    ----------
    params : the system; the collision radius r and the sonar ring's field of view (the
        unseen sector beyond it, E21) are its :class:`~..base.Envelope`'s
    obstacles : 'points' (name ``mpc-points``) or 'segments' (name ``mpc-lines``)
    solver : 'sqp' (production, :func:`.sqp.solve_sqp`), or a reference: 'slsqp'
        (:func:`.reference.solve_slsqp`) or 'ipopt' (:class:`.ipopt_reference.IpoptReference`,
        needs casadi)
    settings : SQP tuning (default ``params.solver``); its status tolerances also classify
        the references' plans
    deadline_s : if set, a step slower than this [s] wall time returns the brake (LATE)
    warmup : call :meth:`warmup` at construction, so that numba's first compilation (or
        cache load) does not land in a timed loop
    """

    def __init__(
        self,
        params: SystemParams,
        obstacles: str = "segments",
        solver: str = "sqp",
        *,
        settings: SqpSettings | None = None,
        deadline_s: float | None = None,
        warmup: bool = True,
    ) -> None:
        self.envelope = envelope = Envelope.of(params)  # r and the field of view
        mpc, teleop = replace(params.mpc, radius_m=envelope.radius_m), params.teleop
        fov = envelope.fov_half_rad
        if obstacles not in ("points", "segments"):
            raise ValueError(f"obstacles must be 'points' or 'segments', got {obstacles!r}")
        if solver not in SOLVERS:
            raise ValueError(f"solver must be one of {', '.join(SOLVERS)}, got {solver!r}")
        self.name = "mpc-points" if obstacles == "points" else "mpc-lines"
        self._kind: Literal["points", "segments"] = (
            "points" if obstacles == "points" else "segments"
        )
        self.obstacles: ObstacleModel = self._kind
        self.mpc, self.teleop, self.solver = mpc, teleop, solver
        self.settings = settings or params.solver
        st = self.settings  # the references classify their plans at the same tolerances
        self._ipopt = (
            IpoptReference(feas_tol_m=st.feas_tol_m, hard_tol=st.hard_tol)
            if solver == "ipopt"
            else None
        )
        self.fov_half_rad = fov
        self._unseen = unseen_template(  # moved to each solve's pose by observe()
            self._kind, self.mpc.radius_m + self.mpc.unseen_margin_m, fov
        )
        self.deadline_s = deadline_s
        self.model: ClosedLoopModel = build_model(teleop, mpc.step_s)
        self.history_s = history_needed_s(mpc.forecast_window_s)
        self.counts: dict[str, int] = {name: 0 for name in STATUS_NAMES.values()}
        self._plan: FloatArray | None = None
        self._plan_t = 0.0  # the solve instant of _plan [s]
        self._rear: FloatArray | None = None  # centre of the unseen arc (E30), world [m]
        # the arc of the last solve and its observation: observe() of that same observation
        # (the loop's collision monitor, right after the step) need not place it again
        self._placed: tuple[Observation, FloatArray | None] | None = None
        if warmup:
            self.warmup()

    @property
    def plan(self) -> FloatArray | None:
        """The plan (2k,) behind the last command, None after a fallback."""
        return self._plan

    def reset(self) -> None:
        """Forget the previous plan, the unseen arc's centre and the counts."""
        self._plan = None
        self._rear = None
        self._placed = None
        self.counts = {name: 0 for name in STATUS_NAMES.values()}

    def starts(self, problem: MpcProblem, t_s: float | None = None) -> FloatArray:
        """Candidate starting plans (c, 2k): the free-space optimum (E14), the brake, and the
        previous plan moved to the solve instant ``t_s`` (E19): shifted by one step with its
        last step repeated or braking when about T_s has passed (the thesis's rate), or as it
        is when the plan is solved again within half a step (a faster solve rate). The
        solver starts from the one of lowest merit."""
        n = 2 * problem.k
        plan = self._plan if self._plan is not None and self._plan.shape == (n,) else None
        shifted = plan is not None and (
            t_s is None or t_s - self._plan_t >= 0.5 * self.mpc.step_s
        )  # fmt: skip
        rows = np.empty((2 if plan is None else 4 if shifted else 3, n))
        start_plans(problem, out=rows)
        if plan is not None and shifted:
            shift_plan(plan, out=rows[2])
            shift_plan(plan, rows[1, -2:], out=rows[3])  # braking in the new last step
        elif plan is not None:
            rows[2] = plan
        return rows

    def solve(self, problem: MpcProblem, starts: FloatArray) -> SolveResult:
        """Run the configured solver on a problem from the candidate starts."""
        if self.solver == "slsqp":
            st = self.settings
            return solve_slsqp(problem, starts, feas_tol_m=st.feas_tol_m, hard_tol=st.hard_tol)
        if self._ipopt is not None:
            return self._ipopt.solve(problem, starts)
        return solve_sqp(problem, starts, self.settings)

    def prepare(self, obs: Observation) -> None:
        """Build what the solver keeps per problem shape for this observation (IPOPT's CasADi
        graph), so that a timed step does not; nothing for the compiled solvers."""
        if self._ipopt is not None:
            self._ipopt.prepare(build_problem(self.observe(obs), self.model, self.mpc, self._kind))

    def rear_centre(self, pose: FloatArray) -> FloatArray:
        """Centre (2,) [m] of the unseen arc for a solve at ``pose`` (E21, E30).

        Under ``unseen_anchor = 'held'`` the centre stays where it was while the robot is
        behind it (it has backed away along its heading), and moves to the robot once the
        robot is level with it or ahead: the arc then bounds the whole way backward by the
        margin, however often the plan is solved, and turning in place moves it along.
        """
        here = np.asarray(pose[:2], dtype=float)
        if self.mpc.unseen_anchor == "solve" or self._rear is None:
            return here
        heading = (math.cos(float(pose[2])), math.sin(float(pose[2])))
        behind = float((here[0] - self._rear[0]) * heading[0]
                       + (here[1] - self._rear[1]) * heading[1]) < 0.0  # fmt: skip
        return self._rear if behind else here

    def observe(self, obs: Observation) -> Observation:
        """The observation with the unseen sector's virtual obstacles added (E21, E30)."""
        placed = self._placed
        if placed is not None and placed[0] is obs:
            virtual = placed[1]  # the arc the last solve used, at this very observation
        else:
            virtual = self._virtual(obs, self.rear_centre(obs.x_s))
        if virtual is None:
            return obs
        if self._kind == "points":
            return replace(obs, points=np.vstack([np.reshape(obs.points, (-1, 2)), virtual]))
        return replace(obs, segments=np.vstack([np.reshape(obs.segments, (-1, 4)), virtual]))

    def _virtual(self, obs: Observation, centre: FloatArray) -> FloatArray | None:
        """The unseen sector's obstacles about ``centre`` (E21), None unless it is occupied."""
        if self.mpc.unseen != "occupied":
            return None
        return place(self._unseen, np.array([centre[0], centre[1], float(obs.x_s[2])]))

    def _problem(self, obs: Observation) -> MpcProblem:
        """The problem of a solve at obs, the unseen arc placed (E21, E30)."""
        self._rear = self.rear_centre(obs.x_s)
        virtual = self._virtual(obs, self._rear)
        self._placed = (obs, virtual)
        return build_problem(obs, self.model, self.mpc, self._kind, extra=virtual)

    def step(self, obs: Observation) -> AssistCommand:
        """Solve at the observation and return the first move (4.25); see the module notes."""
        t0 = time.perf_counter()
        problem = self._problem(obs)
        starts = self.starts(problem, obs.t_s)
        result = self.solve(problem, starts)
        if result.status == Status.SOFT and self.mpc.infeasible == "floor":
            result = self._floored(problem, starts, result)
        status, z, states = result.status, result.z, result.states
        late = self.deadline_s is not None and time.perf_counter() - t0 > self.deadline_s
        if late:
            status = Status.LATE
        braked = status == Status.SOFT and closes_on(problem, states)
        if braked:  # a fallback: the rejected plan must not warm-start the next solve
            z, states = starts[1], self._states(problem, starts[1])
        if status in (Status.FAILED, Status.LATE):
            z = self._fallback_plan(problem, starts, result if not late else None)
            states = self._states(problem, z)
        elif status == Status.OK and problem.obstacles.shape[0] == 0:
            status = Status.INACTIVE
        kept = status in (Status.OK, Status.INACTIVE, Status.SOFT) and not braked
        self._plan = result.z if kept else None
        self._plan_t = obs.t_s
        return self._command(problem, z, status, states, t0)

    def _floored(self, problem: MpcProblem, starts: FloatArray, soft: SolveResult) -> SolveResult:
        """The plan of the problem floored at what the slack plan and the brake keep (E33),
        from every start and the slack plan; SOFT still, as the problem with r was
        infeasible. The slack plan stands when the floored solve does not meet its floor."""
        floor = floored(problem, np.vstack([soft.z, starts[1]]))
        again = self.solve(floor, np.vstack([soft.z, starts]))
        if again.status != Status.OK:
            return soft
        return replace(again, status=Status.SOFT, iterations=soft.iterations + again.iterations)

    def fallback(self, obs: Observation) -> AssistCommand:
        """The command of a step whose solve is reported failed (an injected solver fault):
        the fallback of ``mpc.fallback`` without the solver's own plan."""
        t0 = time.perf_counter()
        problem = self._problem(obs)
        starts = self.starts(problem, obs.t_s)
        z = self._fallback_plan(problem, starts, None)
        self._plan = None
        return self._command(problem, z, Status.FAILED, self._states(problem, z), t0)

    def _fallback_plan(
        self, problem: MpcProblem, starts: FloatArray, result: SolveResult | None
    ) -> FloatArray:
        """The plan applied after a failed solve (E16, E23; ``mpc.fallback``).

        'brake' (the thesis reading): the plan that cancels the operator's predicted
        motion. 'plan': a plan that misses only a speed or force bound still keeps every
        obstacle constraint, and braking instead would cancel the operator's push (a stall):
        so the solver's plan if it is collision-free, else the previous plan shifted (the
        classic MPC fallback) if that one is, else the brake.
        """
        brake: FloatArray = starts[1]
        if self.mpc.fallback == "brake":
            return brake
        tol = self.settings.feas_tol_m
        clear = result is not None and result.collision_violation_m <= tol
        if result is not None and clear and np.all(np.isfinite(result.z)):
            return result.z
        shifted: FloatArray = starts[2] if starts.shape[0] > 2 else brake
        return shifted if violations(problem, shifted)[0] <= tol else brake

    @staticmethod
    def _states(problem: MpcProblem, z: FloatArray) -> FloatArray:
        return np.vstack([problem.x0[None, :3], commands(problem, z)[1]])

    def _command(
        self, problem: MpcProblem, z: FloatArray, status: int, states: FloatArray, t0: float
    ) -> AssistCommand:
        c_d = first_command(problem, z)
        self.counts[STATUS_NAMES[status]] += 1
        return AssistCommand(
            c_d=np.where(np.isfinite(c_d), c_d, 0.0),
            status=status,
            solve_ms=(time.perf_counter() - t0) * 1e3,
            active_constraints=int(problem.obstacles.shape[0] * problem.k),
            predicted=np.ascontiguousarray(states[1:, :3]),
        )

    def warmup(self) -> None:
        """Compile (or load) the kernels on a tiny problem with one wall ahead; the plan and
        the counts are kept."""
        t = np.linspace(-self.history_s, 0.0, 5)
        obs = Observation(
            t_s=0.0,
            x_s=np.zeros(3),
            xd_s=np.array([0.3, 0.0, 0.0]),
            force_t_s=t,
            force=np.tile([3.0, 0.0, 0.0], (t.size, 1)),
            points=np.array([[0.5, 0.0], [0.5, 0.1]]),
            segments=np.array([[0.5, -1.0, 0.5, 1.0]]),
        )
        plan, counts, rear, placed = self._plan, dict(self.counts), self._rear, self._placed
        self.step(obs)
        self._plan, self.counts, self._rear, self._placed = plan, counts, rear, placed
