"""Measures of a robot *held at an obstacle*: still, near a wall, for a while.

An operator who pushes the robot straight at a wall asks for no turn, so a held robot should
keep its heading. These measures show an assistance that swings the heading back and forth
there instead. They read the trace alone (:func:`held_metrics`, keys of ``metrics.json``).

A tick is *held* when the robot's planar speed is below :data:`HELD_SPEED_M_S` and its
footprint clearance below :data:`HELD_CLEARANCE_M`; a *held span* is a run of held ticks
lasting more than :data:`HELD_MIN_S`. Within the spans, *no turn is asked* where the hand
torque ``|f_m[:, 2]|`` is below :data:`NO_TURN_N_M`. A *reversal* of the yaw rate needs it to
go from above ``+YAW_REVERSAL_RAD_S`` to below ``-YAW_REVERSAL_RAD_S`` or back (hysteresis:
noise within the band is not a turn); reversals are counted within one run of held no-turn
ticks, never across a gap.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..sim.trace import Trace

__all__ = [
    "HELD_CLEARANCE_M",
    "HELD_MIN_S",
    "HELD_SPEED_M_S",
    "NO_TURN_N_M",
    "YAW_REVERSAL_RAD_S",
    "held_metrics",
    "held_spans",
    "yaw_reversals",
]

# Planar speed below which the robot stands [m/s]: a tenth of the sweep's AUTO_SPEED_M_S
# (0.2 m/s, below the operators' median speed), yet above the creep of a robot pushed at a
# wall under an MPC (median 0.003-0.006 m/s: office.map, careless operator, seed 3).
HELD_SPEED_M_S = 0.02
# Footprint clearance below which the robot is *at an obstacle* [m]: the assistances stop it
# a few centimetres to about 0.2 m from a wall (the MPCs at 0.07-0.09 m pushed at the office
# wall, stop-zones' stop box 0.12 m); 0.30 m takes those in, not a robot parked in the open.
HELD_CLEARANCE_M = 0.30
# Shortest stillness that is a hold, not a pause in passing [s]: five MPC steps (T_s = 0.2 s).
HELD_MIN_S = 1.0
# Hand torque below which no turn is asked [N m]. The careless operator's torque is exactly
# 0; the path operator's is 0.6 N m/rad times its handle heading error (limit 1 N m), so
# 0.01 N m is a handle error of about 1 degree; under the yaw admittance of 10 (rad/s)/(N m)
# (Table 6.1) it asks for 0.1 rad/s at most, half the yaw rate target of the sweep summary.
NO_TURN_N_M = 0.01
# Half-width of the hysteresis band of a yaw rate reversal [rad/s]: sonar-driven commands
# jitter by a few hundredths of a rad/s without turning the robot visibly (3 deg/s).
YAW_REVERSAL_RAD_S = 0.05


def _runs(flag: np.ndarray) -> list[tuple[int, int]]:
    """The maximal runs ``[start, stop)`` of True in the boolean array ``flag``."""
    f = np.concatenate(([False], flag.astype(bool), [False]))
    edges = np.flatnonzero(f[1:] != f[:-1])
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def held_spans(
    speed_m_s: np.ndarray, clearance_m: np.ndarray, dt_s: float
) -> list[tuple[int, int]]:
    """The held spans ``[start, stop)`` (tick indices) of a run.

    Parameters
    ----------
    speed_m_s : (N,) planar speed of the robot ``|xd_s[:, :2]|`` [m/s]
    clearance_m : (N,) footprint distance to the nearest wall [m]
    dt_s : the tick [s]

    Returns
    -------
    The runs of ticks slower than :data:`HELD_SPEED_M_S` and nearer than
    :data:`HELD_CLEARANCE_M` that last more than :data:`HELD_MIN_S`, in order.
    """
    held = (speed_m_s < HELD_SPEED_M_S) & (clearance_m < HELD_CLEARANCE_M)
    return [(a, b) for a, b in _runs(held) if (b - a) * dt_s > HELD_MIN_S]


def yaw_reversals(yaw_rate_rad_s: np.ndarray) -> int:
    """Reversals of a contiguous yaw rate series (N,) [rad/s] with hysteresis: from above
    ``+YAW_REVERSAL_RAD_S`` to below ``-YAW_REVERSAL_RAD_S`` or back."""
    w = np.asarray(yaw_rate_rad_s, dtype=float)
    # The sign of each excursion out of the band; the ticks within it keep the last sign.
    sign = np.sign(w[np.abs(w) > YAW_REVERSAL_RAD_S])
    return int(np.count_nonzero(sign[1:] != sign[:-1]))


def held_metrics(trace: Trace) -> dict[str, Any]:
    """The held-at-an-obstacle keys of ``metrics.json`` (see the README for units).

    ``held_s`` is 0 without a held span; the others are NaN then (null in JSON), and the
    two no-turn measures also when a turn was asked throughout the held spans.
    """
    dt = trace.dt_s
    xd = trace["xd_s"]
    spans = held_spans(np.hypot(xd[:, 0], xd[:, 1]), trace["clearance"], dt)
    nan = float("nan")
    excursions: list[float] = []
    no_turn_rates: list[np.ndarray] = []
    reversals = 0
    for a, b in spans:
        heading = np.unwrap(trace["x_s"][a:b, 2])
        excursions.append(float(heading.max() - heading.min()))
        calm = np.abs(trace["f_m"][a:b, 2]) < NO_TURN_N_M
        for c, d in _runs(calm):
            rate = xd[a + c : a + d, 2]
            no_turn_rates.append(rate)
            reversals += yaw_reversals(rate)
    rates = np.concatenate(no_turn_rates) if no_turn_rates else np.zeros(0)
    no_turn_s = rates.size * dt
    return {
        "held_s": float(sum(b - a for a, b in spans) * dt),
        "held_heading_excursion_deg": math.degrees(max(excursions)) if spans else nan,
        "held_yaw_rate_p95_rad_s": (float(np.percentile(np.abs(rates), 95)) if rates.size else nan),
        "held_yaw_sign_changes_per_s": reversals / no_turn_s if rates.size else nan,
    }
