"""The two presets: ``thesis`` exactly, ``default`` = thesis + named levers and nothing else."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import pytest

from mpcteleop.avoidance.base import placement_radius_m
from mpcteleop.avoidance.registry import ASSISTS, make_assist
from mpcteleop.config import params_to_dict, preset
from mpcteleop.errors import ConfigError
from mpcteleop.params import SystemParams
from mpcteleop.presets import LEVERS, default_params


def _flat(d: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        out |= _flat(v, key + ".") if isinstance(v, dict) else {key: v}
    return out


def _diff(a: SystemParams, b: SystemParams) -> set[str]:
    fa, fb = _flat(params_to_dict(a)), _flat(params_to_dict(b))
    return {k for k in fa if fa[k] != fb[k]}


def test_thesis_preset_is_the_plain_parameters() -> None:
    assert preset("thesis") == SystemParams()


def test_every_lever_departs_and_default_is_their_union() -> None:
    thesis, default = preset("thesis"), preset("default")
    changed: set[str] = set()
    for lever in LEVERS:
        own = _diff(thesis, lever.apply(thesis))
        assert own, f"lever {lever.name} changes nothing"
        # The default without this lever is the default with exactly these fields reset.
        assert _diff(default, preset(f"default~{lever.name}")) == own
        changed |= own
    assert _diff(thesis, default) == changed  # nothing departs that no lever names


def test_unknown_presets_and_levers_are_errors() -> None:
    with pytest.raises(ConfigError, match="unknown lever"):
        preset("default~no-such-lever")
    with pytest.raises(ConfigError, match="unknown preset"):
        preset("fancy")


def _radius(assist: Any) -> float:
    """The radius the assistance keeps: the MPC's r, or a baseline's envelope."""
    mpc = getattr(assist, "mpc", None)
    return float(mpc.radius_m if mpc is not None else assist.envelope.radius_m)


@pytest.mark.parametrize(
    "params",
    [default_params(), replace(SystemParams(), sonar=replace(SystemParams().sonar, mode="sensor"))],
    ids=["default", "thesis+sensor-placement"],
)
@pytest.mark.parametrize("name", [n for n in ASSISTS if n != "none"])
def test_no_assistance_keeps_less_than_its_placement_needs(params: SystemParams, name: str) -> None:
    assist = make_assist(name, params)
    assert _radius(assist) >= placement_radius_m(params) - 1e-12


def test_centre_placement_needs_the_transducer_offset_on_top_of_the_footprint() -> None:
    thesis = SystemParams()
    # E22: the thesis's r = 0.15 m is below what its centre placement needs for a guarantee.
    # The farthest front transducers sit at (0.166, +-0.027) m (p3dx-sh.p).
    assert placement_radius_m(thesis) == pytest.approx(0.25 + math.hypot(0.166, 0.027))
    assert thesis.mpc.radius_m < placement_radius_m(thesis)


def test_the_turn_weight_prices_a_steering_torque_as_a_full_push() -> None:
    """E26: under `default`, holding the operator's 0.5 N m steering torque costs in (4.21)
    what cancelling a push at the 5 N force bound does, Q_theta 0.5^2 = Q_x 5^2, so the
    MPC brakes rather than turning the robot side-on to the push (Q = diag(1, 1, 100))."""
    p = preset("default")
    q, bound = p.mpc.force_weight, p.mpc.force_threshold[0]
    assert bound == 5.0 and q[0] == q[1] == 1.0
    assert q[2] * 0.5**2 == pytest.approx(q[0] * bound**2)
    assert q[2] == pytest.approx(100.0)
    assert SystemParams().mpc.force_weight[2] == pytest.approx(0.1)  # Table 6.1, E20
