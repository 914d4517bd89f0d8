"""The loop: rates, determinism, the trace and its physics."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from mpcteleop.avoidance.base import AssistCommand, NoAssistance, Observation, Status
from mpcteleop.params import SimParams, SonarParams, SystemParams
from mpcteleop.report.metrics import lateral_velocity, run_metrics, tracking_error
from mpcteleop.sim.loop import Simulation, run
from mpcteleop.sim.operators import CarelessOperator
from mpcteleop.sim.scenarios import get_scenario
from mpcteleop.sim.session import RunSpec, simulate
from mpcteleop.sim.trace import Trace

REQUIRED = {"t": 1, "x_s": 3, "xd_s": 3, "x_m": 3, "f_m": 3, "f_c": 3, "c_d": 3, "collision": 1}


@pytest.fixture(scope="module")
def wall_run() -> Trace:
    return simulate(
        RunSpec(scenario="wall", operator="careless", duration_s=14.0, seed=3), SystemParams()
    )


def test_trace_has_the_required_arrays(wall_run: Trace) -> None:
    n = round(14.0 / 1e-3)
    for name, cols in REQUIRED.items():
        arr = wall_run[name]
        assert arr.shape[0] == n and (arr.ndim == 1 if cols == 1 else arr.shape[1] == cols)
    assert wall_run["collision"].dtype == bool
    m = wall_run["sonar_t"].shape[0]
    assert wall_run["sonar_range"].shape == (m, 8) and wall_run["sonar_points"].shape == (m, 8, 2)
    np.testing.assert_allclose(wall_run["t"], np.arange(n) * 1e-3)  # time is tick * dt


def test_rates_are_integer_tick_counts(wall_run: Trace) -> None:
    # A sweep at every multiple of 200 ticks, starting at tick 0.
    np.testing.assert_allclose(wall_run["sonar_t"], np.arange(0, 14000, 200) * 1e-3)
    np.testing.assert_allclose(wall_run["mpc_t"], np.arange(0, 14000, 200) * 1e-3)


def test_careless_run_hits_the_wall_without_penetration(wall_run: Trace) -> None:
    m = run_metrics(wall_run)
    assert m["collisions"] >= 1 and m["contact_time_s"] > 0
    assert wall_run["clearance"].min() >= -1e-12
    assert np.abs(lateral_velocity(wall_run)).max() < 1e-6
    free = ~wall_run["collision"] & ~wall_run["clutch"]
    assert tracking_error(wall_run)[free].max() < 0.05


def test_same_seed_same_trace_other_seed_other_sonar(wall_run: Trace) -> None:
    again = simulate(
        RunSpec(scenario="wall", operator="careless", duration_s=14.0, seed=3), SystemParams()
    )
    for name in wall_run.arrays:
        np.testing.assert_array_equal(again[name], wall_run[name])
    other = simulate(
        RunSpec(scenario="wall", operator="careless", duration_s=14.0, seed=4), SystemParams()
    )
    assert not np.array_equal(
        np.nan_to_num(other["sonar_range"]), np.nan_to_num(wall_run["sonar_range"])
    )


def test_trace_round_trip(tmp_path: Path, wall_run: Trace) -> None:
    wall_run.save(tmp_path)
    back = Trace.load(tmp_path)
    assert back.manifest == wall_run.manifest
    for name, arr in wall_run.arrays.items():
        np.testing.assert_array_equal(back[name], arr)


def test_manifest_records_order_seed_and_params(wall_run: Trace) -> None:
    m = wall_run.manifest
    assert m["tick_order"] == ["sense", "avoid", "operate", "teleoperate", "integrate", "record"]
    assert m["seed"] == 3 and m["params"]["teleop"]["scaling"] == [15.0, 15.0, 2.0]


class _Probe:
    """An assistance that records what it saw and commands a constant c_d."""

    name = "probe"
    obstacles = "none"

    def __init__(self) -> None:
        self.seen: list[Observation] = []

    def reset(self) -> None:
        self.seen.clear()

    def warmup(self) -> None:
        return None

    def step(self, obs: Observation) -> AssistCommand:
        self.seen.append(obs)
        return AssistCommand(c_d=np.array([0.05, 0.0, 0.0]), status=Status.OK)


def test_latency_delays_the_command_and_the_hold_keeps_it() -> None:
    sc = get_scenario("empty")
    params = SystemParams(
        mpc=SystemParams().mpc.__class__(latency_s=0.05), sim=SimParams(solve_period_ticks=100)
    )
    probe = _Probe()
    op = CarelessOperator(params.operator, 0.0)
    trace = run(sc.world, params, probe, op, 1.0, 0)
    c = trace["c_d"][:, 0]
    assert np.all(c[:50] == 0.0) and np.all(c[50:] == 0.05)
    assert len(probe.seen) == 10
    # The force history handed over ends just before the solve instant.
    obs = probe.seen[3]
    assert obs.t_s == pytest.approx(0.3)
    assert obs.force_t_s[-1] == pytest.approx(0.299)


def test_sequential_sonar_fires_eight_times_as_often() -> None:
    sc = get_scenario("wall")
    params = SystemParams(sonar=SonarParams(schedule="sequential"))
    trace = run(sc.world, params, NoAssistance(), CarelessOperator(params.operator, 0.0), 1.0, 0)
    assert trace["sonar_t"].shape[0] == 40
    fired = np.isfinite(trace["sonar_range"])
    assert fired.sum(axis=1).max() <= 1


@pytest.mark.parametrize("assist", ["none", "mpc-lines"])
def test_empty_world_metrics_are_finite(assist: str) -> None:
    """In the empty world every metric is a finite number (strict JSON) but the documented
    nulls, no wall (clearance) and no intervention (cos nu); nothing is touched, the robot
    never slides (3.1), every MPC solve is clean and the felt force is E14's at most; held
    at no obstacle, the held measures are null too (``held_s`` 0)."""
    params = SystemParams()
    spec = RunSpec(scenario="empty", assist=assist, operator="path", duration_s=3.0)
    m = run_metrics(simulate(spec, params))
    json.dumps(m, allow_nan=False)
    # No wall, no intervention, never held at an obstacle (report/held.py)
    held = {"held_heading_excursion_deg", "held_yaw_rate_p95_rad_s", "held_yaw_sign_changes_per_s"}
    nulls = {"min_clearance_m", "cos_nu_mean_active"} | held
    assert {k for k, v in m.items() if v is None} == nulls
    for key, value in m.items():
        if key not in nulls | {"scenario", "assist", "operator"}:
            assert isinstance(value, int | float) and not isinstance(value, bool), key
            assert math.isfinite(value) and value >= 0, key
    assert (m["scenario"], m["assist"], m["operator"], m["seed"]) == ("empty", assist, "path", 0)
    assert m["collisions"] == 0 and m["contact_time_s"] == 0.0
    assert m["duration_s"] == 3.0 and m["mpc_solves"] == round(3.0 / params.mpc.step_s)
    assert m["mpc_infeasible"] == 0 and m["mpc_failed"] == 0
    assert m["max_lateral_velocity_m_s"] < 1e-9
    assert 0.0 < m["path_length_m"] <= params.robot.max_speed_m_s * 3.0
    assert m["realtime_factor"] > 0.0 and m["operator_effort_n"] > 0.0
    assert m["mpc_active_constraints_mean"] == 0.0  # nothing in reach
    # Free space: f_c at most (lambda eps / (2 q))^(1/3) (E14; q = 1, the push is planar), far
    # below the 0.1 N of an intervention; exactly 0 without assistance.
    e14 = (params.mpc.angle_weight * params.mpc.eps / 2.0) ** (1.0 / 3.0)
    assert m["intervention_time_s"] == 0.0
    assert max(m["f_c_mean_n"], m["f_c_p95_n"]) <= e14 * (1.0 + 1e-6)
    if assist == "none":
        assert m["f_c_p95_n"] == 0.0
    else:
        assert m["f_c_p95_n"] > 0.5 * e14


def test_stop_when_ends_the_run_at_the_first_check_after_it_holds() -> None:
    sc = get_scenario("empty")
    params = SystemParams()
    op = CarelessOperator(params.operator, 0.0)
    full = run(sc.world, params, NoAssistance(), op, 6.0, 0)
    op = CarelessOperator(params.operator, 0.0)
    stopped = run(sc.world, params, NoAssistance(), op, 6.0, 0, stop_when=lambda p: p[0] > 0.5)
    n = stopped["t"].shape[0]
    crossed = int(np.argmax(full["x_s"][:, 0] > 0.5))
    assert crossed > 0 and crossed <= n - 1 <= crossed + 100  # checked every 100 ticks
    for name in ("x_s", "f_m", "c_d", "hold"):  # the same run, cut short
        np.testing.assert_array_equal(stopped[name], full[name][:n])
    assert stopped.manifest["duration_s"] == pytest.approx(n * params.sim.tick_s)


def test_a_growing_simulation_steps_to_the_trace_run_gives() -> None:
    """The stepping object behind run(): from a small record that grows (as in the cockpit)
    it reaches the same trace, and its snapshot shows the last tick."""
    sc = get_scenario("wall")
    params = SystemParams()
    ref = run(sc.world, params, NoAssistance(), CarelessOperator(params.operator, 0.0), 2.0, 5)
    sim = Simulation(
        sc.world, params, NoAssistance(), CarelessOperator(params.operator, 0.0), 5,
        capacity_ticks=7,
    )  # fmt: skip
    for _ in range(2000):
        sim.step()
    trace = sim.trace()
    for name in ref.arrays:
        if name != "mpc_solve_ms":  # wall time
            np.testing.assert_array_equal(trace[name], ref[name], err_msg=name)
    snap = sim.snapshot()
    assert snap.tick == 2000 and snap.t_s == pytest.approx(2.0)
    np.testing.assert_array_equal(snap.x_s, sim.pose)
    np.testing.assert_array_equal(snap.f_m, ref["f_m"][-1])
    np.testing.assert_array_equal(snap.sonar_range, ref["sonar_range"][-1], strict=False)
    assert snap.sweep == ref["sonar_t"].shape[0] and snap.solves == ref["mpc_t"].shape[0]


def test_a_simulation_that_keeps_a_window_still_feeds_the_force_history() -> None:
    sc = get_scenario("empty")
    params = SystemParams(sim=SimParams(solve_period_ticks=100))
    probe, kept = _Probe(), _Probe()
    op = CarelessOperator(params.operator, 0.0)
    run(sc.world, params, probe, op, 3.0, 0)
    sim = Simulation(
        sc.world, params, kept, CarelessOperator(params.operator, 0.0), 0,
        capacity_ticks=16, keep_ticks=10,
    )  # fmt: skip
    for _ in range(3000):
        sim.step()
    assert len(kept.seen) == len(probe.seen)
    for a, b in zip(kept.seen, probe.seen, strict=True):
        np.testing.assert_array_equal(a.force, b.force)
    with pytest.raises(RuntimeError):
        sim.trace()  # early ticks are gone


def test_tracking_rms_measures_the_free_ticks_not_the_indexing() -> None:
    """(3.8) holds while the clutch is free: the robot tracks the scaled handle to a few
    millimetres. While indexing the handle returns to its centre with the robot held, so
    |X_s - k_p X_m| grows to the stroke (over 1 m): that is no tracking error, and
    ``tracking_rms_m`` leaves those ticks out."""
    trace = simulate(RunSpec(scenario="corridor", duration_s=12.0, seed=1), SystemParams())
    clutch = trace["clutch"].astype(bool)
    error = tracking_error(trace)
    assert clutch.sum() > 500 and error[clutch].max() > 1.0
    assert not trace["collision"].any()
    rms = run_metrics(trace)["tracking_rms_m"]
    assert rms < 0.01
    assert rms == pytest.approx(float(np.sqrt(np.mean(error[~clutch] ** 2))))
