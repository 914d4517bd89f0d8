"""Baseline ``cbf``: a one-step minimally invasive control-barrier-function filter on c_d.

The safety filter of Ames et al. (2017, "Control barrier function based quadratic programs
for safety critical systems", IEEE TAC 62(8); and Ames et al., 2019, ECC, "Control barrier
functions: theory and applications"): for each nearby obstacle point p_i a barrier

    h_i(x) = |p_i - x| - r        (r the collision radius, the MPC's, E13)

must satisfy ``dh_i/dt + alpha h_i >= 0``; of all commands doing so, the one nearest to "no
assistance" (c_d = 0) is applied. One step, no horizon: the contrast to the MPC (4.23).

Model and problem
-----------------
The barrier depends on the position only, and the robot moves along its heading h, so
``dh_i/dt = -(u_i . h) v`` with u_i the unit vector to p_i. The forward speed responds to c_d
as ``v = g_f u + g_c (h . c_d)`` (steady state of (3.13)-(3.21), see
:mod:`.stop_zones`), u = a_x (h . f_m) the operator's forward command. c_d across the heading
changes nothing (E18) and the barrier is blind to rotation, so the decision is the scalar
c = h . c_d, ``c_d = c h``, and with a slack s the QP is

    min_c,s  c^2 + rho s^2   s.t.  k_i c + s >= b_i  (all i),   |c| <= c_max,

``k_i = -g_c (u_i . h)``, ``b_i = (u_i . h) g_f u - alpha h_i``. With the slack it is always
feasible (E16). It is solved exactly in closed form: for fixed c the best slack is
``s(c) = max(0, max_i (b_i - k_i c))``, so the problem is the convex piecewise-quadratic
``f(c) = c^2 + rho s(c)^2`` on [-c_max, c_max]; its minimum is at a stationary point of one
piece (c = 0, or ``c = rho b_i k_i / (1 + rho k_i^2)``) or where pieces meet
(``c = b_i / k_i``, ``c = (b_i - b_j) / (k_i - k_j)``, the bounds), and f is evaluated at
every such candidate. With rho k_i^2 >> 1 the slack is tiny whenever the hard problem is
feasible; the step reports :data:`Status.SOFT` when the slack exceeds ``slack_tol_m_s``.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ...geometry import FloatArray
from ...params import CbfParams, SystemParams
from ..base import AssistCommand, Envelope, Observation, ObstacleModel, Status
from .stop_zones import SpeedResponse, finite_points, operator_forward_command

__all__ = ["CbfFilter", "CbfParams", "solve_scalar_qp"]


def solve_scalar_qp(k: FloatArray, b: FloatArray, rho: float, c_max: float) -> tuple[float, float]:
    """Exact minimiser of ``c^2 + rho s^2`` s.t. ``k_i c + s >= b_i``, ``|c| <= c_max``.

    Parameters
    ----------
    k, b : (N,) constraint coefficients [-] and right-hand sides [m/s]
    rho : slack weight, > 0
    c_max : bound on |c| [m/s], > 0

    Returns
    -------
    c : the command [m/s]
    s : the slack ``max(0, max_i (b_i - k_i c))`` [m/s]
    """
    k = np.asarray(k, dtype=float).reshape(-1)
    b = np.asarray(b, dtype=float).reshape(-1)
    if k.size == 0:
        return 0.0, 0.0
    cand = [np.array([0.0, -c_max, c_max]), rho * b * k / (1.0 + rho * k * k)]
    nz = np.abs(k) > 1e-12
    cand.append(b[nz] / k[nz])
    i, j = np.triu_indices(k.size, 1)
    dk = k[i] - k[j]
    ok = np.abs(dk) > 1e-12
    cand.append((b[i][ok] - b[j][ok]) / dk[ok])
    c = np.clip(np.concatenate(cand), -c_max, c_max)
    s = np.maximum(0.0, (b[None, :] - k[None, :] * c[:, None]).max(axis=1))
    f = c * c + rho * s * s
    best = int(np.argmin(f))
    return float(c[best]), float(s[best])


class CbfFilter:
    """The ``cbf`` assistance: a one-step CBF-QP safety filter on c_d (module notes).

    Parameters
    ----------
    params : the filter
    response : the speed response of the teleoperation controller
    envelope : the collision radius r of the barriers and the bound c_max on |c_d|
    """

    name = "cbf"
    obstacles: ObstacleModel = "points"

    def __init__(self, params: CbfParams, response: SpeedResponse, envelope: Envelope) -> None:
        self.params = params
        self.response = response
        self.envelope = envelope

    @classmethod
    def from_system(cls, params: SystemParams) -> CbfFilter:
        """The filter of ``params.cbf`` with the system's gains and envelope."""
        return cls(params.cbf, SpeedResponse.from_teleop(params.teleop), Envelope.of(params))

    def reset(self) -> None:
        """Nothing to forget: each step is a one-step QP on the observation alone."""
        return None

    def warmup(self) -> None:
        """Nothing to compile: the filter is plain numpy."""
        return None  # plain numpy: nothing compiled

    def constraints(self, obs: Observation, u_m_s: float) -> tuple[FloatArray, FloatArray]:
        """Coefficients (k, b), each (N,), of the barrier constraints ``k c + s >= b``."""
        p = self.params
        pts = finite_points(obs.points)
        if pts.shape[0] == 0:
            return np.zeros(0), np.zeros(0)
        delta = pts - np.asarray(obs.x_s[:2], dtype=float)
        dist = np.hypot(delta[:, 0], delta[:, 1])
        keep = (dist <= p.reach_m) & (dist > 1e-9)
        delta, dist = delta[keep], dist[keep]
        if dist.size > p.n_nearest:
            nearest = np.argpartition(dist, p.n_nearest - 1)[: p.n_nearest]
            delta, dist = delta[nearest], dist[nearest]
        th = float(obs.x_s[2])
        cos_i = (delta[:, 0] * math.cos(th) + delta[:, 1] * math.sin(th)) / dist  # u_i . h
        h = dist - self.envelope.radius_m
        r = self.response
        return -r.g_c * cos_i, cos_i * r.g_f * u_m_s - p.alpha_1_s * h

    def step(self, obs: Observation) -> AssistCommand:
        """The minimally invasive command that keeps every barrier; 0 when none binds."""
        t0 = time.perf_counter()
        r = self.response
        u = operator_forward_command(obs, r.admittance_x)
        if not (math.isfinite(u) and np.all(np.isfinite(obs.x_s))):
            return AssistCommand(c_d=np.zeros(3), status=Status.FAILED)
        k, b = self.constraints(obs, u)
        if k.size == 0 or np.all(b <= 0.0):
            # c = 0 meets every barrier: the filter does not intervene.
            return AssistCommand(
                c_d=np.zeros(3),
                status=Status.INACTIVE,
                solve_ms=1e3 * (time.perf_counter() - t0),
                active_constraints=int(k.size),
            )
        c, s = solve_scalar_qp(k, b, self.params.slack_weight, self.envelope.max_command_m_s)
        th = float(obs.x_s[2])
        status = Status.SOFT if s > self.params.slack_tol_m_s else Status.OK
        return AssistCommand(
            c_d=np.array([c * math.cos(th), c * math.sin(th), 0.0]),
            status=status,
            solve_ms=1e3 * (time.perf_counter() - t0),
            active_constraints=int(k.size),
        )
