"""The floor of an infeasible problem (E33): obstacles held at what braking keeps.

A SOFT solve (E16) meets an infeasible problem with l1 slack at ``rho_col`` = 1e5 per metre:
0.1 mm of slack weighs as much as a 1.5 rad/s turn held for a step. Pinned at a wall with
the unseen arc (E21) behind it, a robot is within a fraction of a millimetre of r on two
sides, and what little it drifts before a plan can stop it is slack no plan removes. The
solver then buys tenths of a millimetre with large turns the operator never asked for, and
as an infeasible problem has a basin on each side of the obstacle, which turn it finds
follows which start had the lower merit: the heading swings from one side to the other.

The floor asks a better question of such a problem. Each step i keeps from each obstacle j
at least ``r_ij = min(r, d_ij(slack plan), d_ij(brake))``: never nearer than both the slack
plan and the brake would go, and r wherever either keeps r. Both plans meet it, so the
problem is feasible, and the cost (4.21) alone chooses among the plans no worse than those:
the least correction, no turn unless a turn is what keeps the robot clear.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ...geometry import FloatArray
from ._collision import _step_distances
from .problem import MpcProblem, commands, kernel_arrays

__all__ = ["floored", "step_distances"]


def step_distances(problem: MpcProblem, z: FloatArray) -> FloatArray:
    """Distance (k, N) [m] of each predicted position of plan z to each obstacle, by the
    problem's own distance (4.18)/(5.18)."""
    states = np.vstack([problem.x0[None, :3], commands(problem, z)[1]])
    out = np.empty((problem.k, problem.obstacles.shape[0]))
    _step_distances(kernel_arrays(problem)[1], np.ascontiguousarray(states), out)
    return out


def floored(problem: MpcProblem, plans: FloatArray) -> MpcProblem:
    """The problem with the clearance of each step from each obstacle lowered to what the
    nearest of ``plans`` (c, 2k) keeps there, where that is below it (E33)."""
    radius = problem.radius.copy()
    for z in np.atleast_2d(plans):
        np.minimum(radius, step_distances(problem, z), out=radius)
    return replace(problem, radius=radius)
