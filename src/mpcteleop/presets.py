"""The ``default`` preset: the configuration the project recommends, and why.

``thesis`` (``SystemParams()``) is Tables 6.1 and 6.2 exactly and is what ``reproduce``
runs. ``default`` starts from it and departs where held-out sweeps showed the thesis design
colliding or stalling (E20-E30, docs/ERRATA.md). Each departure is one *lever* below, with its
reason; nothing else differs. ``default~NAME`` is the default with lever NAME left at the
thesis value: the ablation of ``mpcteleop bench closed-loop --ablation``.

Not a lever: the segment extractor. The loop keeps Table 5.3's stack (``mapper.extractor =
"thesis"``) and carves it; the ``explaining`` extractor of :mod:`mpcteleop.mapping.segments`,
far better on maps (precision 0.92 against 0.38 on the MobileSim maps), gave ``mpc-lines``
no gain in closed loop (60 train cases: goal 28 against 28, one collision against none,
0.76 N against 0.56 N), so it serves ``mpcteleop lines`` (its default there) and map
building.

The ``near-echoes`` lever hands ``mpc-lines`` only the near and recent echoes that no
segment explains (E28). Handing it the whole point memory (4.17) instead closed the one
held-out contact of ``mpc-lines`` but lost goals on train (47 of 100 against 51) and on the
held-out sweep (79 of 200 against 87, and two other contacts against one).

Not a lever either: echo support (E34, ``mapper.support_gap_m``). Cutting the stretches of
the handed segments that no echo of the last 30 sweeps supports over more than the robot's
width raised their precision on generated post fields from 0.38 to 0.52 and halved their
phantom share, but left ``mpc-lines`` where it was in closed loop (40 train cases of post
fields, furniture and mixed rooms: 8 goals with it and 8 without, paired difference 0).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

from .errors import ConfigError
from .params import SystemParams

__all__ = [
    "DEFAULT_MARGIN_M",
    "LEVERS",
    "NEAR_ECHO_EXPLAINED_M",
    "NEAR_ECHO_SWEEPS",
    "SILENT_RING_S",
    "STEERING_TORQUE_NM",
    "SUSPECT_BEAM_SWEEPS",
    "Lever",
    "default_params",
    "variant",
]

DEFAULT_MARGIN_M = 0.05  # clearance kept beyond the footprint: sonar noise and a 0.2 s ZOH


@dataclass(frozen=True, slots=True)
class Lever:
    """One departure of ``default`` from the thesis: a name, the reason, and the change."""

    name: str
    reason: str
    apply: Callable[[SystemParams], SystemParams]


def _sensor_placement(p: SystemParams) -> SystemParams:
    return replace(p, sonar=replace(p.sonar, mode="sensor"))


def _default_radius_m(p: SystemParams) -> float:
    """The collision radius r of ``default`` [m]: the footprint plus the margin. The
    assistances take r from :class:`~mpcteleop.avoidance.base.Envelope`; under ``default``
    that is this value (r is at least the footprint in sensor placement)."""
    return p.robot.radius_m + DEFAULT_MARGIN_M


def _footprint_radius(p: SystemParams) -> SystemParams:
    return replace(p, mpc=replace(p.mpc, radius_m=_default_radius_m(p)))


def _unseen_occupied(p: SystemParams) -> SystemParams:
    return replace(p, mpc=replace(p.mpc, unseen="occupied"))


def _force_tolerance(p: SystemParams) -> SystemParams:
    return replace(p, solver=replace(p.solver, hard_tol=0.01))


def _plan_fallback(p: SystemParams) -> SystemParams:
    return replace(p, mpc=replace(p.mpc, fallback="plan"))


STEERING_TORQUE_NM = 0.5  # the torque an operator holds on the handle to steer (E26)


def _soft_guard(p: SystemParams) -> SystemParams:
    return replace(p, mpc=replace(p.mpc, soft_guard="any"))


def _turn_weight(p: SystemParams) -> SystemParams:
    fx = p.mpc.force_threshold[0]
    q = p.mpc.force_weight
    return replace(
        p, mpc=replace(p.mpc, force_weight=(q[0], q[1], q[0] * (fx / STEERING_TORQUE_NM) ** 2))
    )


def _carve_free_space(p: SystemParams) -> SystemParams:
    return replace(p, mapper=replace(p.mapper, carve=True))


NEAR_ECHO_SWEEPS = 3  # 0.6 s: one dropped echo does not make an obstacle blink out
NEAR_ECHO_EXPLAINED_M = 0.05  # an echo on its wall lies within 5 cm of it (sensor placement)


def _near_echoes(p: SystemParams) -> SystemParams:
    # Reach: the robot's own collision radius plus one model step at its top speed, so an
    # obstacle joins the problem at least one step T_s before the plan must hold it off.
    # The default's radius, not the envelope of p: each lever's ablation resets its own
    # fields only (tests/test_presets.py), so this reach does not follow footprint-radius.
    reach = _default_radius_m(p) + p.robot.max_speed_m_s * p.mpc.step_s
    mapper = replace(
        p.mapper,
        echo_points=True,
        echo_sweeps=NEAR_ECHO_SWEEPS,
        echo_near_m=reach,
        echo_explained_m=NEAR_ECHO_EXPLAINED_M,
    )
    return replace(p, mapper=mapper)


def _fast_resolve(p: SystemParams) -> SystemParams:
    return replace(p, sim=replace(p.sim, solve_period_ticks=20))


def _infeasible_floor(p: SystemParams) -> SystemParams:
    return replace(p, mpc=replace(p.mpc, infeasible="floor"))


def _collision_monitor(p: SystemParams) -> SystemParams:
    return replace(p, monitor=replace(p.monitor, enabled=True))


# From rest at 3 m/s^2 a robot covers 1.5 T^2 in T and as much again braking: the hold at
# 0.3 s (one silent sweep and half a period) stops it within 0.27 m of where it started,
# short of a wall 0.4 m from its footprint; two silent sweeps (0.4 s) would take all 0.4 m.
SILENT_RING_S = 0.3
# A live ring showed 3 at most (40 train cases); 5 sweeps (1 s of evidence) is past it.
SUSPECT_BEAM_SWEEPS = 5


def _silent_ring(p: SystemParams) -> SystemParams:
    watchdog = replace(
        p.watchdog, silent_ring_s=SILENT_RING_S, suspect_beam_sweeps=SUSPECT_BEAM_SWEEPS
    )
    return replace(p, watchdog=watchdog)


LEVERS: tuple[Lever, ...] = (
    Lever(
        "sensor-placement",
        "E13, E22: echoes placed from the transducer poses lie on the walls, so the radius "
        "can be stated against the real footprint; centre placement leaves holes at convex "
        "corners and wall ends",
        _sensor_placement,
    ),
    Lever(
        "footprint-radius",
        "E22, thesis section 7: r follows the 0.25 m footprint plus a 5 cm margin, instead "
        "of 0.15 m relative to centre-placed echoes",
        _footprint_radius,
    ),
    Lever(
        "unseen-occupied",
        "E21, E30: the sector behind the sonar ring is never sensed; treating it as "
        "occupied (no data, no go), with the arc held where the robot backed away from "
        "(mpc.unseen_anchor, 'held' by default), keeps position teleoperation from "
        "reversing the robot into it at any solve rate",
        _unseen_occupied,
    ),
    Lever(
        "force-tolerance",
        "E23: the force bound (4.13) binds with equality when the operator pushes at the "
        "device's 5 N; a 1 % tolerance keeps rounding from labelling such solves failed",
        _force_tolerance,
    ),
    Lever(
        "plan-fallback",
        "E23: a failed solve whose plan keeps every obstacle constraint is applied (else "
        "the previous plan, else the brake) instead of a brake that cancels the operator",
        _plan_fallback,
    ),
    Lever(
        "soft-guard",
        "E16, E29: a SOFT plan (collision slack) is applied unless its first move closes on an "
        "obstacle the robot is within r of; checking only the nearest one let a push the "
        "5 N bound cannot hold spread the slack onto a wall behind the robot and back it "
        "into that wall for 34 s (held-out clutter case 1000190, after near-echoes). Any "
        "obstacle counts, but a move may close on one down to mpc.soft_band_m = 2.5 cm "
        "(half the 5 cm margin) inside r: braking every closing move held robots inside r "
        "at L-turn corners for good",
        _soft_guard,
    ),
    Lever(
        "turn-weight",
        "E20, E26: with Q = diag(1, 1, 0.1) and a_theta = 10 a corrective turn is nearly "
        "free; the MPC then stops a robot pushed at a wall by turning it side-on (it cannot "
        "move sideways) and holding the operator's steering torque, a deadlock. Weighting "
        "the torque so that holding a 0.5 N m steering torque costs what cancelling a 5 N "
        "push does, Q33 = Q11 (5 N / 0.5 N m)^2 = 100, makes braking the cheaper stop",
        _turn_weight,
    ),
    Lever(
        "fast-resolve",
        "the plan is solved again every 20 ms (50 Hz) with the 0.2 s model step kept, so it "
        "reacts to the operator's force steps within 20 ms instead of 200 ms",
        _fast_resolve,
    ),
    Lever(
        "carve-free-space",
        "E25: a stored segment never leaves the stack, so a phantom one (a chord across a "
        "doorway, a wall end smeared past a convex corner) stalls mpc-lines for good; the "
        "inner cone of each echoing beam clears what it saw through (Moravec and Elfes, "
        "1985) from the segments the MPC is handed",
        _carve_free_space,
    ),
    Lever(
        "near-echoes",
        "E28: Table 5.3 stores a segment once a Hough cell holds n_thr = 10 echoes and ends "
        "it at its last echo, so a box seen by a few echoes and the tip of a convex corner "
        "are free space to mpc-lines. The echoes of the last 3 sweeps within reach of the "
        "robot (its collision radius plus one 0.2 s step at 1 m/s: 0.5 m) that no handed "
        "segment explains within 5 cm join the segments as points (E10). So near, an echo "
        "placed on its beam's axis lies within about 1 cm of what reflected it; the whole "
        "6 s memory at any range also held the echoes the 30 degree cone smears into "
        "doorways, and cost goals",
        _near_echoes,
    ),
    Lever(
        "collision-monitor",
        "E32: the corrective force is bounded by the device's 5 N, so a harder hand drives the "
        "robot through the assistance: pushed from 0.65 m at a wall by 20, 50 or 100 N, "
        "both MPCs collided within 1.3 s (tests/test_monitor.py). A monitor on the velocity "
        "command (Nav2's approach model, on the assistance's own obstacle model) limits "
        "the forward speed to what the onboard loop can brake at 3 m/s^2 within the free "
        "arc ahead of the footprint plus monitor.margin_m = 2 cm (inside the MPC's 2.5 cm "
        "soft band, so it acts only where the assistance did not hold the robot); turning "
        "and moving away are never limited",
        _collision_monitor,
    ),
    Lever(
        "silent-ring",
        "E31: a deaf ring (every beam fires and reports no echo) reads as free space, and "
        "the MPCs drive into a wall as the unassisted robot does (a ring whose readings stop "
        "arriving is stale sensing, held in every preset). With no echo for 0.3 s while one "
        "is due (a recent echo of the ring in a beam's cone within 1 m), translation is held "
        "and turning in place stays free: from rest at 3 m/s^2 the robot stops within "
        "0.27 m, short of a wall 0.4 m ahead. Holding every silence held robots in open space "
        "for good (18 goals of 40 train cases against 29). A beam silent at 5 sweeps on the "
        "move where another beam's recent echo lies in its cone within 1 m is counted "
        "suspect (not held): a live ring showed 3 such sweeps at most",
        _silent_ring,
    ),
    Lever(
        "infeasible-floor",
        "E33: an infeasible problem (E16) pays 1e5 per metre of collision slack, so 0.1 mm "
        "weighs as much as a 1.5 rad/s turn; pinned at a wall with the unseen arc behind it, "
        "mpc-lines bought tenths of a millimetre with turns the operator never asked for, "
        "from one side to the other as the start of lowest merit changed (yaw rate p95 "
        "0.50 rad/s, 2.6 reversals per s on office.map). The problem is solved again with "
        "each obstacle held, step by step, at what the slack plan or the brake keeps "
        "(both meet it): the cost picks among the plans no worse than those",
        _infeasible_floor,
    ),
)


def default_params(without: str | None = None) -> SystemParams:
    """The recommended preset: the thesis with every lever of :data:`LEVERS` applied.

    ``without`` leaves that lever at the thesis value (an ablation).
    """
    names = [lever.name for lever in LEVERS]
    if without is not None and without not in names:
        raise ConfigError(f"unknown lever {without!r}; known: {', '.join(names)}")
    params = SystemParams()
    for lever in LEVERS:
        if lever.name != without:
            params = lever.apply(params)
    return params


def variant(name: str) -> SystemParams:
    """``default`` or ``default~LEVER`` (the default without one lever)."""
    if name == "default":
        return default_params()
    base, sep, lever = name.partition("~")
    if base != "default" or not sep:
        raise ConfigError(f"unknown preset {name!r}; known: thesis, default, default~LEVER")
    return default_params(without=lever)
