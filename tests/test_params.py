"""Parameters: thesis defaults, validation, and configuration files."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import pytest

from mpcteleop.config import load_params, params_from_mapping, params_to_dict, preset
from mpcteleop.errors import ConfigError
from mpcteleop.params import MapperParams, MpcParams, SystemParams, TeleopParams


def test_thesis_preset_is_table_6_1_and_6_2() -> None:
    p = preset("thesis")
    assert p.teleop.admittance == (0.1, 0.1, 10.0)
    assert p.teleop.scaling == (15.0, 15.0, 2.0)
    assert p.teleop.omega == (0.2, 0.2, 0.2)
    assert p.teleop.cutoff_rad_s == pytest.approx(100 * math.pi)
    assert (p.teleop.w_x, p.teleop.w_c) == (1.0, 1.0)
    assert p.mpc.radius_m == 0.15 and p.mpc.horizon_steps == 5 and p.mpc.step_s == 0.2
    assert p.mpc.step_weights == (1.0,) * 5 and p.mpc.angle_weight == 0.4
    assert p.mpc.force_weight == (1.0, 1.0, 0.1) and p.mpc.force_threshold == (5.0, 5.0, 2.0)
    assert p.mpc.eps == 1e-4
    assert p.mapper == MapperParams(
        n_sample=30, n_thr=10, l_thr_m=0.6, res_rho_m=0.04, res_theta_deg=2.0, membership_tol_m=0.04
    )
    assert p.sonar.max_range_m == 1.7 and p.robot.max_speed_m_s == 1.0
    assert p.sim.tick_s == 0.001 and p.sim.sonar_period_ticks * p.sim.tick_s == pytest.approx(0.2)


@pytest.mark.parametrize(
    ("cls", "kwargs", "field"),
    [
        (TeleopParams, {"admittance": (0.1, -0.1, 10.0)}, "admittance[1]"),
        (TeleopParams, {"w_c": 0.0}, "w_c"),
        (MpcParams, {"step_weights": (1.0, 1.0)}, "step_weights"),
        (MpcParams, {"distance": "approximate"}, "distance"),
        (MapperParams, {"n_thr": 0}, "n_thr"),
    ],
)
def test_bad_values_name_the_field(cls: type, kwargs: dict[str, object], field: str) -> None:
    with pytest.raises(ConfigError, match=field.replace("[", r"\[").replace("]", r"\]")):
        cls(**kwargs)


def test_toml_file_overrides_and_keeps_defaults(tmp_path: Path) -> None:
    f = tmp_path / "p.toml"
    f.write_text("[mpc]\nradius_m = 0.3\nforce_weight = [1, 1, 1]\n[teleop]\nw_c = 2\n")
    p = load_params(f)
    assert p.mpc.radius_m == 0.3 and p.mpc.force_weight == (1.0, 1.0, 1.0)
    assert p.teleop.w_c == 2.0 and p.teleop.admittance == SystemParams().teleop.admittance


def test_yaml_file_round_trips_through_dict(tmp_path: Path) -> None:
    import yaml

    f = tmp_path / "p.yaml"
    f.write_text(yaml.safe_dump(params_to_dict(SystemParams())))
    assert load_params(f) == SystemParams()


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[mpc]\nradius = 0.3\n", "unknown key 'mpc.radius'"),
        ("[mpcc]\nradius_m = 0.3\n", "unknown key 'mpcc'"),
        ('[mpc]\nradius_m = "big"\n', "mpc.radius_m: expected a number"),
        ("[mpc]\nhorizon_steps = 5.5\n", "mpc.horizon_steps: expected an integer"),
        ("[teleop]\nadmittance = [1, 2]\n", "teleop.admittance: expected 3 entries"),
        ("[mpc]\nradius_m = -1\n", "radius_m must be a positive"),
        # A boolean is an int to Python, never a number to a parameter file.
        ("[mpc]\nradius_m = true\n", "mpc.radius_m: expected a number, got bool True"),
        ("[teleop]\nadmittance = [0.1, false, 10]\n", "teleop.admittance[1]: expected a number"),
        ("[mpc]\nhorizon_steps = true\n", "mpc.horizon_steps: expected an integer, got bool"),
    ],
)
def test_bad_files_name_file_and_key(tmp_path: Path, text: str, message: str) -> None:
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_params(f)
    assert str(f) in str(err.value) and message in str(err.value)


def test_mapping_rejects_non_table_group() -> None:
    with pytest.raises(ConfigError, match="mpc: expected a table"):
        params_from_mapping({"mpc": 3})


@pytest.mark.parametrize("steps", [1, 10, 20])
def test_a_horizon_alone_keeps_uniform_step_weights(tmp_path: Path, steps: int) -> None:
    """(4.21) weighs every step alike in Table 6.1 (w = 1): a new horizon given alone keeps
    that weight at every one of its steps; the rest of the group stays the base's."""
    f = tmp_path / "long.toml"
    f.write_text(f"[mpc]\nhorizon_steps = {steps}\n")
    p = load_params(f)
    assert p.mpc.horizon_steps == steps and p.mpc.step_weights == (1.0,) * steps
    assert replace(p.mpc, horizon_steps=5, step_weights=(1.0,) * 5) == SystemParams().mpc


def test_a_horizon_alone_over_weights_that_differ_is_refused(tmp_path: Path) -> None:
    base = SystemParams()
    base = replace(base, mpc=replace(base.mpc, step_weights=(1.0, 1.0, 1.0, 1.0, 3.0)))
    f = tmp_path / "long.toml"
    f.write_text("[mpc]\nhorizon_steps = 10\n")
    with pytest.raises(ConfigError, match=r"long.toml: mpc.horizon_steps = 10 without"):
        load_params(f, base)
    f.write_text("[mpc]\nhorizon_steps = 2\nstep_weights = [1.0, 3.0]\n")
    assert load_params(f, base).mpc.step_weights == (1.0, 3.0)


def test_a_horizon_far_beyond_the_bound_alone_is_refused_naming_it(tmp_path: Path) -> None:
    """``[mpc] horizon_steps`` given alone, far past MAX_HORIZON_STEPS (the fuzzer's 1e20),
    is the field's own ConfigError, not an overflow while the step weights are stretched."""
    from mpcteleop.config import load_params
    from mpcteleop.params import MAX_HORIZON_STEPS

    for steps in (MAX_HORIZON_STEPS + 1, 99999999999999999999):
        f = tmp_path / "p.toml"
        f.write_text(f"[mpc]\nhorizon_steps = {steps}\n", encoding="utf-8")
        with pytest.raises(ConfigError, match="horizon_steps"):
            load_params(f)
