"""MobileSim .map reader and writer: units, sections, cairns, errors with line numbers."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from mpcteleop.errors import FormatError
from mpcteleop.io.mobilesim import MobileSimMap, read_map, write_map

SMALL = """2D-Map
; a comment line
MinPos: 0 0
MaxPos: 2000 1000
NumPoints: 2
Resolution: 100
LineMinPos: 0 0
LineMaxPos: 4000 3000
NumLines: 2
SomeFutureKey: whatever "quoted" 1 2 3
Cairn: RobotHome 1500 -250 90 "" ICON "Home"
Cairn: GoalWithHeading 4000 3000 -45.5 "desc" ICON "Goal 1"
Cairn: ForbiddenLine 0 0 0 "" ICON "fl" 10 20 30 40
LINES
0 0 4000 0
4000 0 4000 3000  ; trailing comment
DATA
2000 1000
-5 7.5
"""


def test_small_map_in_si_units(tmp_path: Path) -> None:
    f = tmp_path / "small.map"
    f.write_text(SMALL)
    m = read_map(f)
    np.testing.assert_allclose(m.lines, [[0, 0, 4, 0], [4, 0, 4, 3]])
    np.testing.assert_allclose(m.points, [[2.0, 1.0], [-0.005, 0.0075]])
    assert m.home is not None
    np.testing.assert_allclose(m.home, (1.5, -0.25, math.pi / 2))
    assert [c[0] for c in m.cairns] == ["RobotHome", "GoalWithHeading", "ForbiddenLine"]
    assert m.cairns[1][4] == "Goal 1"
    assert math.isclose(m.cairns[1][3], math.radians(-45.5))


@pytest.mark.parametrize(
    ("bad_line", "lineno", "match"),
    [
        ("4000 0 4000", 16, "4 numbers"),
        ("4000 0 4000 x", 16, "non-numeric"),
        ("4000 0 4000 nan", 16, "non-finite"),
    ],
)
def test_malformed_lines_row_names_its_line(
    tmp_path: Path, bad_line: str, lineno: int, match: str
) -> None:
    text = SMALL.replace("4000 0 4000 3000  ; trailing comment", bad_line)
    f = tmp_path / "bad.map"
    f.write_text(text)
    with pytest.raises(FormatError, match=match) as err:
        read_map(f)
    assert err.value.line == lineno
    assert str(f) in str(err.value)


def test_malformed_data_row_and_header(tmp_path: Path) -> None:
    f = tmp_path / "bad.map"
    f.write_text(SMALL.replace("-5 7.5", "-5 7.5 3"))
    with pytest.raises(FormatError, match="2 numbers") as err:
        read_map(f)
    assert err.value.line == 19
    f.write_text("3D-Map\nLINES\n")
    with pytest.raises(FormatError, match="2D-Map") as err:
        read_map(f)
    assert err.value.line == 1
    f.write_text(SMALL.replace("Cairn: RobotHome 1500 -250 90", "Cairn: RobotHome 1500 -250"))
    with pytest.raises(FormatError, match="Cairn") as err:
        read_map(f)
    assert err.value.line == 11
    with pytest.raises(FormatError, match="cannot read"):
        read_map(tmp_path / "missing.map")


def test_write_read_round_trip(tmp_path: Path, rng: np.random.Generator) -> None:
    m = MobileSimMap(
        lines=np.round(rng.uniform(-10, 10, (7, 4)), 3),
        points=rng.uniform(-10, 10, (50, 2)),
        home=(1.25, -3.5, math.radians(30.0)),
        cairns=[
            ("RobotHome", 1.25, -3.5, math.radians(30.0), "Home"),
            ("Goal", 2.0, 1.0, -1.0, "goal a"),
        ],
    )
    f = tmp_path / "rt.map"
    write_map(m, f)
    back = read_map(f)
    np.testing.assert_allclose(back.lines, m.lines, atol=1e-12)
    np.testing.assert_allclose(back.points, m.points, atol=1e-9)
    assert back.home is not None
    assert m.home is not None
    np.testing.assert_allclose(np.array(back.home), np.array(m.home), atol=1e-12)
    assert [c[0] for c in back.cairns] == ["RobotHome", "Goal"]
    assert [c[4] for c in back.cairns] == ["Home", "goal a"]
    np.testing.assert_allclose([c[1:4] for c in back.cairns], [c[1:4] for c in m.cairns])


def test_shared_maps(shared_data: Path) -> None:
    files = sorted((shared_data / "maps").glob("*.map"))
    assert files
    for f in files:
        m = read_map(f)
        header = dict(
            line.split(":", 1) for line in f.read_text().splitlines() if line.startswith("Num")
        )
        assert m.lines.shape == (int(header["NumLines"]), 4)
        lo = [float(v) / 1000 for v in f.read_text().split("LineMinPos:")[1].split()[:2]]
        hi = [float(v) / 1000 for v in f.read_text().split("LineMaxPos:")[1].split()[:2]]
        ends = m.lines.reshape(-1, 2)
        np.testing.assert_allclose(ends.min(axis=0), lo)  # the header's box, in metres
        np.testing.assert_allclose(ends.max(axis=0), hi)
        assert m.home is not None
    tri = read_map(shared_data / "maps" / "triangle.map")
    assert tri.home is not None
    np.testing.assert_allclose(tri.home, (5.09, 3.58, math.radians(54.0)))
