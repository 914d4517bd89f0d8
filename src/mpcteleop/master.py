"""The master: a planar 3-DOF haptic handle (x, y, theta) under a low-level velocity loop.

The handle is a mass driven by actuators and by the operator's hand. Its F/T sensor reads
the hand force f_m. The low-level loop tracks the controller's task velocity command (the
assumption (3.11) of the framework) by cancelling the sensed hand force and closing a
first-order velocity loop; the actuators saturate at ``force_limit``, so a hand pushing
harder than they can resist does move the handle. Workspace limits are hard stops.

Indexing (the clutch): while engaged the robot holds still and the handle is returned to
the centre; on release the master-to-slave offset is re-based so that the tracking error
is zero again. The controller always sees ``x_m + offset``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._jit import jit
from .geometry import FloatArray
from .params import MasterParams

__all__ = ["CENTRED_SHARE", "Master", "MasterState", "handle_tick"]

#: The handle counts as centred (indexing ends) within this share of its workspace.
CENTRED_SHARE = 0.05


@dataclass(slots=True)
class MasterState:
    """Handle pose [m, m, rad] and velocity about the workspace centre; clutch and offset."""

    x: FloatArray
    xd: FloatArray
    offset: FloatArray  # added to x to give the master pose the controller uses [m, m, rad]
    clutch: bool = False


class Master:
    """Block: handle dynamics, low-level velocity loop, workspace limits, clutch."""

    def __init__(self, params: MasterParams, dt_s: float) -> None:
        self.params = params
        self.dt_s = dt_s
        self._mass = np.asarray(params.mass)
        self._limit = np.asarray(params.force_limit)
        self._workspace = np.asarray(params.workspace)
        # Exact decay of the velocity error over one tick for the unsaturated loop.
        self.decay = math.exp(-params.velocity_gain_1_s * dt_s)
        # The handle's return to the centre while indexing [1/s] (:meth:`centring_velocity`).
        self.centring_rate = params.index_return_m_s / self._workspace[0]

    def initial_state(self, offset: FloatArray) -> MasterState:
        """The handle at rest at the workspace centre, clutch released, with indexing ``offset``
        (3,) [m, m, rad]: the master pose X_m starts at ``offset``."""
        return MasterState(x=np.zeros(3), xd=np.zeros(3), offset=np.asarray(offset, dtype=float))

    def pose(self, state: MasterState) -> FloatArray:
        """The master pose X_m the controller uses: handle pose plus the indexing offset."""
        return np.asarray(state.x + state.offset)

    def centring_velocity(self, state: MasterState) -> FloatArray:
        """Velocity command returning the handle to the centre while the clutch is held.

        An exponential return with time constant ``workspace_x / index_return_m_s`` on every
        axis, so all axes arrive together.
        """
        return np.asarray(-self.centring_rate * state.x)

    def centred(self, state: MasterState, share: float = CENTRED_SHARE) -> bool:
        """Whether the handle is within ``share`` of its workspace of the centre on every axis."""
        ws = self.params.workspace
        return all(abs(x) <= share * w for x, w in zip(state.x.tolist(), ws, strict=True))

    def warmup(self) -> None:
        """Compile (or load) the kernel of :meth:`step`."""
        self.step(self.initial_state(np.zeros(3)), np.zeros(3), np.zeros(3))

    def step(self, state: MasterState, xd_des: FloatArray, f_hand: FloatArray) -> MasterState:
        """Advance the handle one tick under the velocity command and the hand force.

        Parameters
        ----------
        xd_des : (3,) task velocity command (3.13) [m/s, m/s, rad/s]
        f_hand : (3,) hand force on the handle, as the F/T sensor reads it [N, N, N m]
        """
        x, xd = np.empty(3), np.empty(3)
        handle_tick(
            state.x,
            state.xd,
            xd_des,
            f_hand,
            self._mass,
            self._limit,
            self._workspace,
            self.decay,
            self.dt_s,
            x,
            xd,
        )
        return MasterState(x=x, xd=xd, offset=state.offset, clutch=state.clutch)


@jit
def handle_tick(
    x: FloatArray,
    xd: FloatArray,
    xd_des: FloatArray,
    f_hand: FloatArray,
    mass: FloatArray,
    limit: FloatArray,
    workspace: FloatArray,
    decay: float,
    dt: float,
    x_new: FloatArray,
    xd_new: FloatArray,
) -> None:
    """One tick of the handle: velocity loop (3.11) with hand-force cancellation, saturation,
    semi-implicit Euler, hard workspace stops.

    The loop aims at ``xd_des + (xd - xd_des) exp(-K dt)``, the exact response of a
    first-order velocity loop of gain K; the actuator effort that does it, less the sensed
    hand force, is clipped at ``limit``.

    The new pose and velocity are written into ``x_new`` and ``xd_new`` (3,).
    """
    for i in range(3):
        target = xd_des[i] + (xd[i] - xd_des[i]) * decay
        effort = mass[i] * (target - xd[i]) / dt - f_hand[i]
        effort = min(limit[i], max(-limit[i], effort))
        v = xd[i] + dt * (effort + f_hand[i]) / mass[i]
        p = x[i] + dt * v
        if p > workspace[i]:
            p, v = workspace[i], 0.0
        elif p < -workspace[i]:
            p, v = -workspace[i], 0.0
        x_new[i] = p
        xd_new[i] = v
