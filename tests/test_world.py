"""World files: the YAML/JSON format and MobileSim maps."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from mpcteleop.errors import FormatError
from mpcteleop.sim.scenarios import SCENARIOS
from mpcteleop.sim.world import load_world, world_to_mapping


@pytest.mark.parametrize("name", sorted(SCENARIOS))
@pytest.mark.parametrize("suffix", [".yaml", ".json"])
def test_world_round_trip(tmp_path: Path, name: str, suffix: str) -> None:
    world = SCENARIOS[name].world
    f = tmp_path / f"w{suffix}"
    data = world_to_mapping(world)
    f.write_text(json.dumps(data) if suffix == ".json" else yaml.safe_dump(data))
    back = load_world(f)
    np.testing.assert_allclose(back.walls.reshape(-1, 4), world.walls.reshape(-1, 4))
    assert back.start is not None and world.start is not None
    np.testing.assert_allclose(back.start, world.start)
    np.testing.assert_allclose(back.path, world.path)


def test_start_theta_is_in_degrees_in_the_file(tmp_path: Path) -> None:
    f = tmp_path / "w.yaml"
    f.write_text("walls: [[0, 0, 1, 0]]\nstart: [0.5, 0.5, 90]\n")
    assert load_world(f).start[2] == pytest.approx(math.pi / 2)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("walls: [[0, 0, 1]]\n", "walls[0]: expected 4 numbers"),
        ("wall: [[0, 0, 1, 0]]\n", "unknown key"),
        ("start: [0, 0, 0]\n", "missing key 'walls'"),
        ("walls: [[0, 0, 1, x]]\n", "walls[0][3]: expected a number"),
        ("walls: [[0, 0, 1, 0]]\npath: [[0, 0]]\n", "at least two waypoints"),
        ("walls: [[0, 0, 1, 0]\n", ""),
    ],
)
def test_malformed_world_names_the_file(tmp_path: Path, text: str, message: str) -> None:
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    with pytest.raises(FormatError) as err:
        load_world(f)
    assert str(f) in str(err.value) and message in str(err.value)


def test_mobilesim_map_becomes_a_world(tmp_path: Path) -> None:
    f = tmp_path / "tiny.map"
    f.write_text(
        "2D-Map\nLineMinPos: 0 0\nLineMaxPos: 4000 3000\nNumLines: 2\n"
        'Cairn: RobotHome 1000 1500 90 "" ICON "Home"\n'
        "LINES\n0 0 4000 0\n4000 0 4000 3000\nDATA\n100 200\n"
    )
    world = load_world(f)
    np.testing.assert_allclose(world.walls, [[0, 0, 4, 0], [4, 0, 4, 3]])
    np.testing.assert_allclose(world.start, [1.0, 1.5, math.pi / 2])


def test_real_mobilesim_maps_load(shared_data: Path) -> None:
    maps = sorted((shared_data / "maps").glob("*.map"))
    assert len(maps) >= 3  # the shared data's building maps are there to be read
    for f in maps:
        world = load_world(f)
        assert world.walls.shape[0] > 0 and world.start is not None
