"""The examples run as written, and show what they say they show."""

from __future__ import annotations

import runpy
import sys
from pathlib import Path
from typing import Any

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _as_script(
    name: str, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], *args: str
) -> list[str]:
    """Run ``examples/NAME.py ARGS`` as ``python`` would; return its printed lines."""
    monkeypatch.setattr(sys, "argv", [str(EXAMPLES / f"{name}.py"), *args])
    runpy.run_path(str(EXAMPLES / f"{name}.py"), run_name="__main__")
    return capsys.readouterr().out.splitlines()


def _load(name: str) -> dict[str, Any]:
    return runpy.run_path(str(EXAMPLES / f"{name}.py"))


def test_every_example_is_tested() -> None:
    tested = {"run_from_python", "custom_world", "new_assistance", "sweep"}
    assert {p.stem for p in EXAMPLES.glob("*.py")} == tested


def test_run_from_python_shows_the_mpc_keeping_off_the_wall(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    lines = _as_script("run_from_python", monkeypatch, capsys)
    assert len(lines) == 2 and "none: 1 collision(s)" in lines[0]
    assert "mpc-points: 0 collision(s)" in lines[1]


def test_a_custom_world_file_is_driven_to_its_goal(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "dog-leg.yaml"
    (line,) = _as_script("custom_world", monkeypatch, capsys, str(out))
    assert line.startswith("dog-leg: 0 collision(s)")
    m = _load("custom_world")["main"](out)
    assert m["collisions"] == 0 and m["min_clearance_m"] > 0.0
    assert m["goal_distance_m"] < 0.35  # the sweeps' goal tolerance
    assert out.read_text(encoding="utf-8").startswith("name: dog-leg")


def test_a_registered_assistance_runs_like_a_built_in_one(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import mpcteleop
    from mpcteleop.avoidance.registry import ASSISTS

    monkeypatch.setattr("mpcteleop.avoidance.registry.ASSISTS", dict(ASSISTS))
    none, repel = _as_script("new_assistance", monkeypatch, capsys)
    assert "none: 1 collision(s)" in none and "repel-nearest: 0 collision(s)" in repel
    assist = mpcteleop.make_assist("repel-nearest", mpcteleop.preset("default"))
    assert assist.name == "repel-nearest" and assist.obstacles == "points"
    with pytest.raises(mpcteleop.errors.ConfigError, match="exists"):
        mpcteleop.register_assist("mpc-lines", lambda params: assist)
    with pytest.raises(mpcteleop.errors.ConfigError, match="letters, digits"):
        mpcteleop.register_assist("mpc@thesis", lambda params: assist)


def test_the_sweep_example_summarises_every_run() -> None:
    summary = _load("sweep")["main"](runs=2)
    for method in ("force-field", "mpc-points"):
        row = summary["methods"][method]
        assert row["collided"]["n"] == 2 and row["goal_reached"]["n"] == 2
    assert summary["methods"]["mpc-points"]["collided"]["k"] == 0
