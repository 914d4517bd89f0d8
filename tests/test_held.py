"""Held at an obstacle: synthetic traces with known stillness, heading and yaw rate."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from mpcteleop.bench.summary import summarize, summary_markdown
from mpcteleop.report.held import NO_TURN_N_M, YAW_REVERSAL_RAD_S
from mpcteleop.report.metrics import run_metrics
from mpcteleop.sim.trace import Trace

DT = 1e-3
HELD_KEYS = (
    "held_s",
    "held_heading_excursion_deg",
    "held_yaw_rate_p95_rad_s",
    "held_yaw_sign_changes_per_s",
)


def _trace(
    drive_s: float, hold_s: float, yaw_rate: np.ndarray | None = None, clearance_m: float = 0.1
) -> Trace:
    """``drive_s`` at 0.3 m/s along x in the open (1 m from any wall), then ``hold_s`` still
    at ``clearance_m`` from a wall with the yaw rate ``yaw_rate`` (default 0) [rad/s]; the
    caller sets the heading it integrates to. A careless push of 4 N, no turn asked."""
    n_drive, n_hold = round(drive_s / DT), round(hold_s / DT)
    n = n_drive + n_hold
    xd = np.zeros((n, 3))
    xd[:n_drive, 0] = 0.3
    if yaw_rate is not None:
        xd[n_drive:, 2] = yaw_rate
    x = np.zeros((n, 3))
    x[:, 0] = np.minimum(np.arange(n), n_drive) * DT * 0.3
    clearance = np.full(n, 1.0)
    clearance[n_drive:] = clearance_m
    arrays = {
        "t": np.arange(n) * DT,
        "x_s": x,
        "xd_s": xd,
        "x_m": x / 15.0,
        "f_m": np.tile([4.0, 0.0, 0.0], (n, 1)),
        "f_c": np.zeros((n, 3)),
        "clearance": clearance,
        "collision": np.zeros(n, dtype=bool),
        "clutch": np.zeros(n, dtype=bool),
        "mpc_solve_ms": np.zeros(0),
        "mpc_status": np.zeros(0, dtype=int),
        "mpc_active_constraints": np.zeros(0),
    }
    manifest = {"params": {"sim": {"tick_s": DT}, "teleop": {"scaling": [15.0, 15.0, 2.0]}}}
    return Trace(arrays=arrays, manifest=manifest)


def _swinging(hold_s: float, theta0: float) -> tuple[np.ndarray, np.ndarray]:
    """Yaw rate ``sin(2 pi t)`` (amplitude 1 rad/s, 1 Hz) and its exact integral, the heading
    ``theta0 + (1 - cos(2 pi t)) / (2 pi)`` wrapped to [-pi, pi) as a pose would be."""
    t = np.arange(round(hold_s / DT)) * DT
    heading = theta0 + (1.0 - np.cos(2 * math.pi * t)) / (2 * math.pi)
    return np.sin(2 * math.pi * t), (heading + math.pi) % (2 * math.pi) - math.pi


def _held_metrics(trace: Trace) -> dict[str, float | None]:
    return {k: run_metrics(trace)[k] for k in HELD_KEYS}


def test_a_robot_held_still_at_a_wall_keeps_its_heading() -> None:
    m = _held_metrics(_trace(2.0, 10.0))
    assert m["held_s"] == pytest.approx(10.0)
    assert m["held_heading_excursion_deg"] == 0.0
    assert m["held_yaw_rate_p95_rad_s"] == 0.0
    assert m["held_yaw_sign_changes_per_s"] == 0.0


def test_a_heading_swung_at_1_hz_gives_its_amplitude_its_integral_and_two_reversals_a_second() -> (
    None
):
    # Held facing about pi, the swing crosses the wrap of the heading: still 1/pi rad.
    rate, heading = _swinging(10.0, math.pi - 0.1)
    trace = _trace(2.0, 10.0, yaw_rate=rate)
    trace.arrays["x_s"][2000:, 2] = heading
    m = _held_metrics(trace)
    assert m["held_heading_excursion_deg"] == pytest.approx(math.degrees(1.0 / math.pi), abs=1e-4)
    assert m["held_yaw_rate_p95_rad_s"] == pytest.approx(1.0, abs=0.005)
    # The first half-cycle sets the sign; each of the 19 after it in 10 s reverses it.
    assert m["held_yaw_sign_changes_per_s"] == pytest.approx(19 / 10.0)


def test_slow_in_the_open_or_still_for_under_a_second_is_not_held() -> None:
    rate, _ = _swinging(10.0, 0.0)
    for trace in (
        _trace(2.0, 10.0, yaw_rate=rate, clearance_m=1.0),  # parked in the open
        _trace(2.0, 0.9),  # a pause in passing
    ):
        m = _held_metrics(trace)
        assert m["held_s"] == 0.0
        assert m["held_heading_excursion_deg"] is None
        assert m["held_yaw_rate_p95_rad_s"] is None
        assert m["held_yaw_sign_changes_per_s"] is None
    assert _held_metrics(_trace(2.0, 1.1))["held_s"] == pytest.approx(1.1)


def test_yaw_noise_within_the_band_is_no_reversal() -> None:
    rng = np.random.default_rng(4)
    amplitude = 0.6 * YAW_REVERSAL_RAD_S  # 0.03 rad/s
    noise = amplitude * np.where(rng.random(10_000) < 0.5, -1.0, 1.0)
    m = _held_metrics(_trace(2.0, 10.0, yaw_rate=noise))
    assert m["held_yaw_rate_p95_rad_s"] == pytest.approx(amplitude)
    assert m["held_yaw_sign_changes_per_s"] == 0.0


def test_a_turn_asked_is_left_out_of_the_no_turn_measures() -> None:
    # The operator turns the robot for the first 5 s of the hold, then lets go: the swing
    # counts in the heading excursion, not in the yaw rate or its reversals.
    rate, heading = _swinging(10.0, 0.0)
    rate[5000:] = 0.0
    heading[5000:] = heading[4999]
    trace = _trace(2.0, 10.0, yaw_rate=rate)
    trace.arrays["x_s"][2000:, 2] = heading
    trace.arrays["f_m"][2000:7000, 2] = 50.0 * NO_TURN_N_M
    m = _held_metrics(trace)
    assert m["held_s"] == pytest.approx(10.0)
    assert m["held_heading_excursion_deg"] == pytest.approx(math.degrees(1.0 / math.pi), abs=1e-4)
    assert m["held_yaw_rate_p95_rad_s"] == 0.0
    assert m["held_yaw_sign_changes_per_s"] == 0.0


def test_reversals_are_not_counted_across_a_gap_between_spans() -> None:
    # Held turning left for 2 s, driven on for 1 s, held turning right for 2 s: each span
    # keeps one sign, so there is no reversal, though the yaw rate changed its sign.
    trace = _trace(
        1.0, 5.0, yaw_rate=np.r_[np.full(2000, 0.5), np.zeros(1000), np.full(2000, -0.5)]
    )
    trace.arrays["xd_s"][3000:4000, 0] = 0.3
    m = _held_metrics(trace)
    assert m["held_s"] == pytest.approx(4.0)
    assert m["held_yaw_sign_changes_per_s"] == 0.0


def _record(
    method: str, seed: int, kind: str, p95: float | None, rev: float | None
) -> dict[str, Any]:
    held = 0.0 if p95 is None else 3.0
    return {"method": method, "case_seed": seed, "kind": kind, "collisions": 0,
            "goal_reached": False, "held_s": held, "held_yaw_rate_p95_rad_s": p95,
            "held_yaw_sign_changes_per_s": rev}  # fmt: skip


def test_the_summary_counts_held_cases_and_names_the_worst() -> None:
    recs = [
        _record("mpc-lines", 10, "corridor", 0.5, 2.5),
        _record("mpc-lines", 11, "corridor", 0.9, 1.0),
        _record("mpc-lines", 12, "room", 0.1, 0.0),
        _record("mpc-lines", 13, "room", None, None),  # never held
        _record("mpc-points", 10, "corridor", 0.2, 0.5),  # at the targets, not beyond them
        _record("mpc-points", 11, "corridor", 0.05, 0.0),
        _record("mpc-points", 12, "room", None, None),
        _record("mpc-points", 13, "room", None, None),
    ]
    held = summarize(recs, ["mpc-lines", "mpc-points"])["held"]
    lines, points = held["mpc-lines"], held["mpc-points"]
    assert (lines["runs"], lines["held_cases"], points["held_cases"]) == (4, 3, 2)
    p95, rev = lines["held_yaw_rate_p95_rad_s"], lines["held_yaw_sign_changes_per_s"]
    assert p95["worst"] == {"value": 0.9, "case_seed": 11}
    assert rev["worst"] == {"value": 2.5, "case_seed": 10}
    assert p95["mean"]["value"] == pytest.approx(0.5) and p95["mean"]["n"] == 3
    assert (p95["beyond"], rev["beyond"]) == (2, 2)
    assert points["held_yaw_rate_p95_rad_s"]["beyond"] == 0
    assert points["held_yaw_sign_changes_per_s"]["beyond"] == 0
    room = lines["by_kind"]["room"]
    assert room["held_cases"] == 1 and room["held_yaw_rate_p95_rad_s"]["worst"]["case_seed"] == 12
    table = summary_markdown(summarize(recs, ["mpc-lines", "mpc-points"]))
    assert "## Held at an obstacle (no turn asked)" in table
    assert "| mpc-lines | 3/4 | 0.500 [" in table and "0.900 (seed 11)" in table
