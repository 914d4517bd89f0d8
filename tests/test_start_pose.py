"""Start poses are refused where the world is made: a footprint in a wall, an implausible
pose; and the manifest says which world file (path, SHA-256) and which start a run used."""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np
import pytest

from mpcteleop.cli import main
from mpcteleop.errors import ScenarioError
from mpcteleop.params import RobotParams, SystemParams
from mpcteleop.sim.scenarios import SCENARIOS
from mpcteleop.sim.session import RunSpec, resolve_world, simulate
from mpcteleop.sim.world import World, check_start, load_world

# A 3 m square room; the west wall (0, 0)-(0, 3) m is on line 5 of the file.
ROOM = '2D-Map\nNumLines: 4\nCairn: RobotHome {home} 0 "" ICON "Home"\nLINES\n' + (
    "0 0 0 3000\n0 3000 3000 3000\n3000 3000 3000 0\n3000 0 0 0\nDATA\n"
)
R = SystemParams().robot.radius_m


def _room(folder: Path, home: str = "1500 1500") -> Path:
    f = folder / "room.map"
    f.write_text(ROOM.format(home=home))
    return f


@pytest.mark.parametrize("x", [R - 1e-6, 0.0, -0.1])
def test_footprint_into_a_wall_is_refused(tmp_path: Path, x: float) -> None:
    # The centre x from the west wall: the footprint (radius R) overlaps it for x < R.
    world = load_world(_room(tmp_path)).with_start(np.array([x, 1.5, 0.0]), origin="--start")
    with pytest.raises(ScenarioError) as err:
        check_start(world, R)
    message = str(err.value)
    assert "--start" in message and f"robot.radius_m = {R:g} m" in message
    assert "(0, 0)-(0, 3) m" in message and "room.map:5" in message


def test_footprint_clear_of_the_walls_is_accepted(tmp_path: Path) -> None:
    # Just outside the radius of the west and south walls: the closest legal start.
    world = load_world(_room(tmp_path)).with_start(np.array([R + 1e-6, R + 1e-6, 0.0]))
    check_start(world, R)


def test_the_bound_is_the_robot_radius(tmp_path: Path) -> None:
    # 0.4 m from the west wall: clear of a 0.25 m robot, inside a 0.5 m one.
    world = load_world(_room(tmp_path)).with_start(np.array([0.4, 1.5, 0.0]))
    check_start(world, 0.25)
    with pytest.raises(ScenarioError, match=r"robot\.radius_m = 0\.5 m"):
        check_start(world, RobotParams(radius_m=0.5).radius_m)


def test_the_maps_own_start_is_checked_and_named(tmp_path: Path) -> None:
    # RobotHome 0.1 m from the south wall: the message names the file and the cairn.
    spec = RunSpec(world_file=str(_room(tmp_path, home="1500 100")), operator="careless")
    with pytest.raises(ScenarioError) as err:
        resolve_world(spec, SystemParams())
    message = str(err.value)
    assert "room.map (Cairn: RobotHome)" in message and "(3, 0)-(0, 0) m" in message
    assert "room.map:8" in message and "0.100 m from it" in message


def test_every_built_in_scenario_starts_clear() -> None:
    for scenario in SCENARIOS.values():
        check_start(scenario.world, R)


def test_implausible_start_of_a_world_built_in_code_is_refused() -> None:
    world = World(name="w", walls=np.zeros((0, 4)), start=np.array([2e4, 0.0, 0.0]))
    with pytest.raises(ScenarioError, match="20000 m is beyond"):
        check_start(world, R)


def test_simulate_refuses_a_start_in_a_wall_before_any_work(tmp_path: Path, capsys) -> None:
    out = tmp_path / "run"
    code = main(
        ["simulate", "--world", str(_room(tmp_path)), "--start=0.1,1.5,180",
         "--operator", "careless", "--duration", "1", "--out", str(out), "--quiet"]
    )  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and not out.exists()
    assert "--start (0.1 m, 1.5 m, 180 deg)" in err and "room.map:5" in err


@pytest.mark.parametrize(
    ("value", "fragment"),
    [
        ("1e300,0,0", "1e+300 m is beyond +-10000 m"),
        ("20000,0,0", "20000 m is beyond +-10000 m"),
        ("0,-20000,0", "-20000 m is beyond +-10000 m"),
        ("0,0,1e9", "heading 1e+09 deg"),
    ],
)
@pytest.mark.parametrize("command", ["simulate", "drive"])
def test_start_option_is_range_checked(
    tmp_path: Path, capsys, command: str, value: str, fragment: str
) -> None:
    with pytest.raises(SystemExit) as exc:
        main([command, "--scenario", "wall", f"--start={value}", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and "argument --start" in err
    assert fragment in err and repr(value) in err


def test_manifest_names_the_world_file_and_the_start(tmp_path: Path) -> None:
    room = _room(tmp_path)
    spec = RunSpec(
        world_file=str(room), start=(1.0, 2.0, math.pi / 2), operator="careless", duration_s=0.01
    )
    m = simulate(spec, SystemParams()).manifest
    assert m["world_file"] == {
        "path": str(room.resolve()),
        "sha256": hashlib.sha256(room.read_bytes()).hexdigest(),
    }
    assert m["start"] == {"x_m": 1.0, "y_m": 2.0, "theta_rad": math.pi / 2, "source": "--start"}
    own = simulate(RunSpec(world_file=str(room), operator="careless", duration_s=0.01),
                   SystemParams()).manifest  # fmt: skip
    assert own["start"] == {"x_m": 1.5, "y_m": 1.5, "theta_rad": 0.0, "source": "Cairn: RobotHome"}


def test_manifest_of_a_scenario_run_has_its_start_and_no_file() -> None:
    spec = RunSpec(scenario="corner", operator="careless", duration_s=0.01)
    m = simulate(spec, SystemParams()).manifest
    start = SCENARIOS["corner"].world.start
    assert start is not None and m["world_file"] is None
    assert m["start"]["source"] == "scenario"
    assert [m["start"][k] for k in ("x_m", "y_m", "theta_rad")] == start.tolist()
