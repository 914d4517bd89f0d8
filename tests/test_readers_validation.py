"""Every reader rejects bad input with a project error that names the place and the value.

Each defect is checked twice: through the CLI, in process (exit code 2, the file and
line or key in the message, no traceback) and at the reader. The property tests in
``test_readers_fuzz.py`` feed random and mutated files to the same readers.
"""

from __future__ import annotations

import gzip
import re
from pathlib import Path

import numpy as np
import pytest
from cli_inproc import CliResult
from cli_inproc import run_cli as run_command

from mpcteleop._input import first_implausible
from mpcteleop.config import load_params
from mpcteleop.errors import ConfigError, FormatError
from mpcteleop.io.aria import read_robot_params
from mpcteleop.io.carmen import read_log
from mpcteleop.io.mobilesim import parse_map, read_map
from mpcteleop.sim.operators import read_force_csv
from mpcteleop.sim.world import load_world

MAP = """2D-Map
NumPoints: 2
NumLines: 3
Cairn: RobotHome 500 500 0 "" ICON "Home"
LINES
0 0 4000 0
4000 0 4000 3000
0 3000 4000 3000
DATA
100 200
300 400
"""


def flaser(ranges: list[float] | int, pose: str = "1 2 0.5", t: float = 1.0) -> str:
    """A FLASER line; an int gives that many 2 m ranges."""
    r = [2.0] * ranges if isinstance(ranges, int) else ranges
    return f"FLASER {len(r)} {' '.join(f'{v:g}' for v in r)} {pose} 1 2 0.5 {t} host {t}"


def log_text(*lines: str) -> str:
    return "\n".join(["# CARMEN Logfile", "PARAM robot_front_laser_max 50 0 host 0", *lines]) + "\n"


WORLD = "start: [0.5, 0.6, 0]\nwalls:\n  - [0, 0, 8, 0]\n  - [0, 1.2, 8, 1.2]\n"
CSV = "t,f_x,f_y,tau\n0,0,0,0\n0.5,1,2,0.1\n1.0,0,0,0\n"


def cli(*args: str) -> CliResult:
    return run_command(*args)


def write(tmp_path: Path, name: str, content: str | bytes) -> Path:
    f = tmp_path / name
    if isinstance(content, bytes):
        f.write_bytes(content)
    else:
        f.write_text(content, encoding="utf-8")
    return f


def assert_bad_input(out: CliResult, *fragments: str) -> None:
    """Exit code 2, each fragment in the message, no traceback."""
    assert out.returncode == 2, (out.returncode, out.stderr)
    assert "Traceback" not in out.stderr, out.stderr
    for fragment in fragments:
        assert fragment in out.stderr, (fragment, out.stderr)


def run_cli(tmp_path: Path, how: str, f: Path) -> CliResult:
    """Feed ``f`` to the command that reads it: ``lines``, or ``simulate`` with the file as
    the world, the parameters or the replayed operator."""
    if how == "lines":
        return cli("lines", str(f), "--out", str(tmp_path / "out"), "--no-plot")
    args = {
        "world": ["--world", str(f), "--start", "0.5,0.5,0"],
        "params": ["--scenario", "wall", "--params", str(f)],
        "replay": ["--scenario", "wall", "--operator", f"replay:{f}"],
    }[how]
    return cli("simulate", *args, "--duration", "0.01", "--quiet", "--out", str(tmp_path / "run"))


# --- through the CLI: one case per defect and per file kind ---------------------------------

_RANGES_181 = " ".join(["2.0"] * 181)
_WRONG_FLASER = [f"FLASER 180 {_RANGES_181} 1 2 0 1 2 0 {t} h {t}" for t in (1, 2)]

CLI_CASES = [
    # (file, content, command, fragments of the message)
    ("cut.map", MAP.replace("NumLines: 3", "NumLines: 101"), "lines",
     ["cut.map:3: NumLines: 101 declared, but the LINES section holds 3 walls"]),
    ("big.map", MAP.replace("4000 0 4000 3000", "0 0 1e300 0"), "world",
     ["big.map:7: a LINES row has the coordinate 1e+300 mm, beyond +-1e+07 mm"]),
    ("nan.map", MAP.replace("4000 0 4000 3000", "0 0 nan 0"), "lines",
     ["nan.map:7: a LINES row has a non-finite value"]),
    ("b.log", log_text(*_WRONG_FLASER), "lines",
     ["b.log:3: FLASER: expected 191 fields", "got 192"]),
    ("inv.log", log_text(*(flaser([0.0, -1.0, 50.0, 81.9]) for _ in range(3))), "lines",
     ["inv.log: no valid range in inv.log", "12 ranges"]),
    ("pose.log", log_text(flaser(3), flaser(3, pose="1e300 2 0")), "lines",
     ["pose.log:4: FLASER: pose coordinate 1e+300 m is beyond +-10000 m"]),
    ("range.log", log_text(flaser([2.0, float("nan"), 2.0])), "lines",
     ["range.log:3: FLASER: field 3 is not finite: 'nan'"]),
    ("w.yaml", WORLD.replace("[0.5, 0.6, 0]", "[0.5, 0.6, 0, 1, 2, 3]"), "world",
     ["w.yaml: start: expected 3 numbers [x, y, theta_deg], got 6"]),
    ("g.json", '{"walls": [[0, 0, 1, 0]], "goal": [1, 2, 3, 4, 5, 6]}', "world",
     ["g.json: goal: expected 2 numbers [x, y], got 6"]),
    ("p.yaml", WORLD + "path: [[0, 0], [1, 1], [2, 2, 2]]\n", "world",
     ["p.yaml: path[2]: expected 2 numbers"]),
    ("nan.csv", CSV.replace("0.5,1,2,0.1", "nan,1,2,0.1"), "replay",
     ["nan.csv:3: t is not a finite number: nan"]),
    ("f.csv", CSV.replace("0.5,1,2,0.1", "0.5,1e4,2,0.1"), "replay",
     ["f.csv:3: f_x = 10000 N is not in [-1000, 1000] N"]),
    ("nan.toml", "[sonar]\nunits = [[0.069, 0.136, nan]]\n", "params",
     ["nan.toml: sonar.units[0][2]: must be a finite number, got nan"]),
    # not UTF-8, or binary, for every kind of file
    ("u.yaml", b"walls: []\nname: caf\xe9\n", "world", ["u.yaml:2: not UTF-8 text (byte 0xe9"]),
    ("u.json", b'{"walls": [],\n "name": "\xff"}', "world", ["u.json:2: not UTF-8 text"]),
    ("u.map", MAP.encode().replace(b'"Home"', b'"B\xfcro"'), "world", ["u.map:4: not UTF-8"]),
    ("u.toml", b"[mpc]\nradius_m = 0.3  # \xe9\n", "params", ["u.toml:2: not UTF-8 text"]),
    ("u.yml", b"mpc:\n  radius_m: 0.3 # \xe9\n", "params", ["u.yml:2: not UTF-8 text"]),
    ("u.csv", CSV.encode().replace(b"0.5,", b"0.\xb5,"), "replay", ["u.csv:3: not UTF-8"]),
    ("u.log", log_text(flaser(3)).encode() + b"ODOM \xff\n", "lines", ["u.log:4: not UTF-8"]),
    ("u.log.gz", gzip.compress(log_text(flaser(3)).encode() + b"FLASER \xfe\n"), "lines",
     ["u.log.gz:4: not UTF-8 text (byte 0xfe"]),
    ("b.toml", b"\x89PNG\r\n\x1a\n\x00\x00", "params", ["b.toml:3: binary data, not text"]),
    ("b.map", b"2D-Map\nLINES\n\x00\n", "lines", ["b.map:3: binary data, not text"]),
    ("b.yaml", b"walls: \x00\x01\x02", "world", ["b.yaml:1: binary data"]),
    ("bin.log", b"\x7fELF\x02\x01\x00\x00", "lines", ["bin.log:1: binary data"]),
    ("t.log.gz", gzip.compress(log_text(flaser(3)).encode())[:-12], "lines",
     ["t.log.gz: cannot read"]),
]  # fmt: skip


@pytest.mark.parametrize(
    ("name", "content", "how", "fragments"), CLI_CASES, ids=[c[0] for c in CLI_CASES]
)
def test_bad_input_exits_2_naming_the_place(
    tmp_path: Path, name: str, content: str | bytes, how: str, fragments: list[str]
) -> None:
    assert_bad_input(run_cli(tmp_path, how, write(tmp_path, name, content)), *fragments)


def test_real_map_cut_short_is_rejected(tmp_path: Path, shared_data: Path) -> None:
    text = (shared_data / "maps" / "office.map").read_text().splitlines()
    cut = "\n".join(text[: text.index("LINES") + 5]) + "\n"
    out = run_cli(tmp_path, "lines", write(tmp_path, "office-cut.map", cut))
    assert_bad_input(out, "office-cut.map:4: NumLines: 101 declared", "holds 4 walls")


def test_real_log_with_a_corrupt_pose(tmp_path: Path, shared_data: Path) -> None:
    with gzip.open(shared_data / "carmen" / "orebro-corrected.log.gz", "rt") as fh:
        lines = [fh.readline() for _ in range(40)]
    k = next(i for i, s in enumerate(lines) if s.startswith("FLASER"))
    tok = lines[k].split()
    tok[2 + int(tok[1])] = "1e300"  # the scan's x
    lines[k] = " ".join(tok) + "\n"
    f = tmp_path / "orebro-bad.log.gz"
    with gzip.open(f, "wt") as fh:
        fh.writelines(lines)
    assert_bad_input(run_cli(tmp_path, "lines", f), f"orebro-bad.log.gz:{k + 1}: FLASER: pose")


# --- MobileSim maps -------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("old", "new", "line", "fragment"),
    [
        ("NumLines: 3", "NumLines: 101", 3, "NumLines: 101 declared, but the LINES section "
         "holds 3 walls: the file is cut short or the count is wrong"),
        ("NumPoints: 2", "NumPoints: 7", 2, "NumPoints: 7 declared, but the DATA section holds "
         "2 points"),
        ("0 3000 4000 3000\n", "", 3, "NumLines: 3 declared, but the LINES section holds 2"),
        ("300 400\n", "300 400\n300 400\n", 2, "NumPoints: 2 declared, but the DATA section "
         "holds 3"),
        ("NumLines: 3", "NumLines: 99999999999999999999", 3, "NumLines: 99999999999999999999 "
         "declared"),
        ("NumLines: 3", "NumLines: three", 3, "NumLines: wants one integer, got 'three'"),
        ("NumLines: 3", "NumLines: -3", 3, "NumLines: must be >= 0"),
        ("NumLines: 3", "NumLines: 3\nNumLines: 3", 4, "NumLines: given twice (first on line 3)"),
    ],
)  # fmt: skip
def test_map_declared_counts_are_checked(old: str, new: str, line: int, fragment: str) -> None:
    with pytest.raises(FormatError, match=re.escape(f"m.map:{line}: {fragment}")):
        parse_map(MAP.replace(old, new), source="m.map")


def test_map_without_count_headers_still_loads() -> None:
    m = parse_map(MAP.replace("NumPoints: 2\n", "").replace("NumLines: 3\n", ""))
    assert m.lines.shape == (3, 4) and m.points.shape == (2, 2)


@pytest.mark.parametrize(
    ("old", "new", "fragment"),
    [
        ("4000 0 4000 3000", "0 0 1e300 0", "m.map:7: a LINES row has the coordinate 1e+300 mm"),
        ("4000 0 4000 3000", "0 0 -2e7 0", "m.map:7: a LINES row has the coordinate -2e+07 mm"),
        ("4000 0 4000 3000", "0 0 inf 0", "m.map:7: a LINES row has a non-finite value"),
        ("300 400", "300 1e12", "m.map:11: a DATA row has the coordinate 1e+12 mm"),
        ("RobotHome 500 500", "RobotHome 1e300 500", "m.map:4: Cairn has the coordinate 1e+300"),
        ('500 500 0 ""', '500 500 1e300 ""', "m.map:4: Cairn heading 1e+300 deg"),
        ('500 500 0 ""', '500 500 -1e300 ""', "m.map:4: Cairn heading -1e+300 deg"),
        ('500 500 0 ""', '500 500 nan ""', "m.map:4: Cairn has a non-finite value"),
    ],
)
def test_map_numbers_finite_and_plausible(old: str, new: str, fragment: str) -> None:
    with pytest.raises(FormatError, match=re.escape(fragment)):
        parse_map(MAP.replace(old, new), source="m.map")


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf"), -20.0])
def test_the_plausibility_check_names_non_finite_values_too(bad: float) -> None:
    """Every reader's last line of defence: a value is plausible only if it is finite and
    within the bound, so NaN (which fails every comparison) is the value named."""
    found = first_implausible([1.0, -10.0, bad, 30.0], 10.0)
    assert found is not None and (found == bad or (np.isnan(found) and np.isnan(bad)))
    assert first_implausible([1.0, -10.0, 10.0], 10.0) is None


def test_map_at_the_coordinate_bound_still_loads() -> None:
    m = parse_map(MAP.replace("4000 0 4000 3000", "4000 0 1e7 -1e7"))  # |c| <= 1e7 mm
    np.testing.assert_allclose(m.lines[1], [4.0, 0.0, 1e4, -1e4])


def test_map_encodings(tmp_path: Path) -> None:
    with pytest.raises(FormatError, match=r"m\.map:3: not UTF-8 text \(byte 0xff at byte offset"):
        read_map(write(tmp_path, "m.map", b"2D-Map\nLINES\n0 0 \xff 0\n"))
    m = read_map(write(tmp_path, "bom.map", b"\xef\xbb\xbf" + MAP.encode()))  # a BOM is fine
    assert m.lines.shape == (3, 4)


# --- CARMEN logs ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("line", "fragment"),
    [
        (" ".join(["FLASER 180", _RANGES_181, "1 2 0 1 2 0 5 h 5"]), "FLASER: expected 191 fields"),
        (flaser(3) + " extra", "FLASER: expected 14 fields"),
        (flaser(3).replace(" host ", " "), "FLASER: expected 14 fields"),
        (flaser(3).replace(" host 1", " host x"), "FLASER: non-numeric value"),
        ("ODOM 1 2 0.5 0 0 0 12.5 host", "ODOM: expected 10 fields"),
        ("ODOM 1 2 0.5 0 0 0 12.5 host 12.5 13", "ODOM: expected 10 fields"),
        ("ODOM 1 2 nan 0 0 0 12.5 host 12.5", "ODOM: field 3 is not finite"),
        ("ODOM 1e300 2 0 0 0 0 12.5 host 12.5", "ODOM: pose coordinate 1e+300 m"),
        ("ROBOTLASER1 0 -1 2 0.5 30 0.01 0 2 1 1 0 1 2 0 1 2 0 0 0 0 0 0 5 h 5 6",
         "ROBOTLASER1: expected 26 fields"),
        ("ROBOTLASER1 0 -1 2 0.5 30 0.01 0 2 1 1 0 1 2 0 1 2 0 0 0 0 0 0 5 h",
         "ROBOTLASER1: expected 26 fields"),
        ("ROBOTLASER1 0 -1 2 0.5 -3 0.01 0 2 1 1 0 1 2 0 1 2 0 0 0 0 0 0 5 h 5",
         "ROBOTLASER1: max_range must be in (0, 10000] m, got -3"),
        ("ROBOTLASER1 0 nan 2 0.5 30 0.01 0 2 1 1 0 1 2 0 1 2 0 0 0 0 0 0 5 h 5",
         "ROBOTLASER1: field 2 is not finite"),
        ("ROBOTLASER1 0 -1 2 0.5 30 0.01 0 2 1 1 0 1e9 2 0 1 2 0 0 0 0 0 0 5 h 5",
         "ROBOTLASER1: laser pose coordinate 1e+09 m"),
    ],
)  # fmt: skip
def test_each_message_has_its_exact_layout(tmp_path: Path, line: str, fragment: str) -> None:
    f = write(tmp_path, "m.log", log_text(flaser(3), line))
    with pytest.raises(FormatError, match=re.escape(f"m.log:4: {fragment}")):
        read_log(f)


def test_exact_layouts_read_their_fields(tmp_path: Path) -> None:
    rl = "ROBOTLASER1 0 -1 2 0.5 30 0.01 0 2 1 3 1 7 1 2 0.5 3 4 0.25 0 0 0 0 0 5 h 5"
    log = read_log(write(tmp_path, "r.log", log_text(rl, "ODOM 1 2 0.5 0.3 0 0 4 h 4")))
    s = log.scans
    np.testing.assert_allclose(s.ranges_m, [[1.0, 3.0]])  # the remission 7 is not a range
    np.testing.assert_allclose(s.poses, [[1.0, 2.0, 0.5]])
    np.testing.assert_allclose(s.odom_poses, [[3.0, 4.0, 0.25]])
    assert s.times_s[0] == 5.0 and log.odometry.times_s[0] == 4.0


@pytest.mark.parametrize(
    ("line", "fragment"),
    [
        (flaser(3, pose="1e300 2 0"), "FLASER: pose coordinate 1e+300 m is beyond +-10000 m"),
        (flaser(3, pose="1 nan 0"), "FLASER: field 6 is not finite: 'nan'"),
        (flaser(3, pose="1 2 1e300"), "FLASER: pose heading 1e+300 rad"),
        (flaser(3, pose="1 2 -1e300"), "FLASER: pose heading -1e+300 rad"),
        (flaser([2.0, 1e300, 2.0]), "FLASER: range 1e+300 m is beyond +-10000 m"),
        (flaser([2.0, float("inf"), 2.0]), "FLASER: field 3 is not finite: 'inf'"),
        (flaser(3).replace("1 2 0.5 1.0", "1 2 0.5 inf"), "FLASER: field 11 is not finite"),
    ],
)
def test_scan_poses_and_ranges_finite_and_plausible(
    tmp_path: Path, line: str, fragment: str
) -> None:
    f = write(tmp_path, "pose.log", log_text(flaser(3), line, flaser(3)))
    with pytest.raises(FormatError, match=re.escape(f"pose.log:4: {fragment}")):
        read_log(f)


def test_log_of_invalid_ranges_is_rejected(tmp_path: Path) -> None:
    f = write(tmp_path, "inv.log", log_text(*(flaser([0.0, -1.0, 50.0, 81.9]) for _ in range(3))))
    with pytest.raises(FormatError, match=r"inv\.log: no valid range in inv\.log: all 12"):
        read_log(f)
    # One valid echo is enough: the reader rejects empty data, not sparse data.
    ok = write(tmp_path, "ok.log", log_text(flaser([0.0, 3.0, 50.0, 81.9])))
    assert np.isfinite(read_log(ok).scans.ranges_m).sum() == 1


@pytest.mark.parametrize("value", ["nan", "0", "-5"])
def test_bad_max_range_param_is_named(tmp_path: Path, value: str) -> None:
    """A maximum range must be a positive range: 0 or below would make every echo 'no
    echo' (and NaN every comparison false)."""
    text = log_text(flaser(3)).replace("robot_front_laser_max 50", f"robot_front_laser_max {value}")
    with pytest.raises(FormatError, match=r"p\.log:2: PARAM robot_front_laser_max must be"):
        read_log(write(tmp_path, "p.log", text))


def test_log_encodings(tmp_path: Path) -> None:
    # Comments and messages the reader does not interpret are not decoded at all.
    data = b"# recorded in the B\xfcro\nXMSG \xff\n" + log_text(flaser(3)).encode()
    assert len(read_log(write(tmp_path, "c.log", data)).scans) == 1
    with pytest.raises(FormatError, match=r"r\.log\.gz: cannot read"):
        read_log(write(tmp_path, "r.log.gz", b"\x1f\x8b" + bytes(range(200))))
    with pytest.raises(FormatError, match=r"n\.log:3: binary data, not text \(a NUL byte at"):
        read_log(write(tmp_path, "n.log", b"# a\nXMSG 1\nFLASER \x00\n"))


# --- world files ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        (WORLD.replace("[0.5, 0.6, 0]", "[0.5, 0.6, 0, 1, 2, 3]"),
         "start: expected 3 numbers [x, y, theta_deg], got 6"),
        (WORLD.replace("[0.5, 0.6, 0]", "[0.5, 0.6]"), "start: expected 3 numbers"),
        (WORLD + "goal: [7, 0.6, 1, 2, 3, 4]\n", "goal: expected 2 numbers [x, y], got 6"),
        (WORLD + "goal: 7\n", "goal: expected [x, y]"),
        (WORLD.replace("[0.5, 0.6, 0]", "[.nan, 0.6, 0]"), "start[0]: must be finite"),
        (WORLD.replace("[0.5, 0.6, 0]", "[0.5, 1.0e+300, 0]"), "start: coordinate 1e+300 m"),
        (WORLD.replace("[0.5, 0.6, 0]", "[0.5, 0.6, true]"), "start[2]: expected a number"),
        (WORLD.replace("[0.5, 0.6, 0]", "[0.5, 0.6, 1.0e+300]"), "start: heading 1e+300 deg"),
        (WORLD + "  - [0, 0, 1, 1]\n  - [0, 0, 1, 1, 5]\n", "walls[3]: expected 4 numbers"),
        (WORLD + "  - [0, 0, 1, .inf]\n", "walls[2][3]: must be finite"),
        (WORLD + "  - [0, 0, 1, 2e30]\n", "walls[2]: coordinate 2e+30 m is beyond +-10000 m"),
        ("start: [0.5, 0.6, 0]\nwalls: 3\n", "walls: expected a list"),
        ("walls: [0, 0, 1, 0]\n", "walls[0]: expected [x1, y1, x2, y2], got 0"),
        (WORLD + "path: [[0, 0], [1, 1], [2, 2, 2]]\n", "path[2]: expected 2 numbers"),
        (WORLD + "path: [[0, 0], [1, 1], [2, 1.0e+12]]\n", "path[2]: coordinate 1e+12 m"),
        (WORLD + "name: [a, b]\n", "name: expected a string"),
        (WORLD + "1: 2\n", "unknown key(s) ['1']"),
        (WORLD + "description: 2001-02-30\n", "invalid value: day is out of range"),
    ],
)  # fmt: skip
def test_world_lists_exact_finite_and_named(tmp_path: Path, text: str, fragment: str) -> None:
    f = write(tmp_path, "w.yaml", text)
    with pytest.raises(FormatError, match=re.escape(f"w.yaml: {fragment}")):
        load_world(f)


def test_world_numeric_strings_and_numbers_load(tmp_path: Path) -> None:
    # YAML 1.1 reads 1e3 (no dot) as a string: it still means a number.
    world = load_world(write(tmp_path, "w.yaml", "walls: [[0, 0, 1e3, 0]]\ngoal: [1, 2]\n"))
    np.testing.assert_allclose(world.walls, [[0.0, 0.0, 1000.0, 0.0]])
    assert world.goal is not None and world.goal.tolist() == [1.0, 2.0]


def test_json_world_with_nan_huge_and_deep(tmp_path: Path) -> None:
    f = write(tmp_path, "w.json", '{"walls": [[0, 0, 1, 0]], "start": [0, NaN, 0]}')
    with pytest.raises(FormatError, match=r"w\.json: start\[1\]: must be finite"):
        load_world(f)
    f.write_text('{"walls": [[0, 0, 1, 1' + "0" * 400 + "]]}")
    with pytest.raises(FormatError, match=r"walls\[0\]\[3\]: expected a number"):
        load_world(f)
    f.write_text('{"walls": ' + "[" * 100_000 + "]" * 100_000 + "}")
    with pytest.raises(FormatError, match="nested too deeply"):
        load_world(f)


def test_world_yaml_control_character_names_the_line(tmp_path: Path) -> None:
    with pytest.raises(FormatError, match=r"c\.yaml:2:"):
        load_world(write(tmp_path, "c.yaml", "walls: []\nname: a\x07b\n"))


def test_world_encodings(tmp_path: Path) -> None:
    with pytest.raises(FormatError, match=r"w\.yaml:2: not UTF-8 text \(byte 0xe9 at byte offset"):
        load_world(write(tmp_path, "w.yaml", b"walls: []\nname: caf\xe9\n"))
    bom = write(tmp_path, "bom.yaml", b"\xef\xbb\xbf" + WORLD.encode())
    assert load_world(bom).start is not None


# --- replay CSV -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        (CSV.replace("0.5,1,2,0.1", "nan,1,2,0.1"), "f.csv:3: t is not a finite number: nan"),
        (CSV.replace("0.5,1,2,0.1", "0.5,inf,2,0.1"), "f.csv:3: f_x is not a finite number"),
        (CSV.replace("t,f_x,f_y,tau\n", ""), "f.csv:1: expected the header t,f_x,f_y,tau"),
        (CSV.replace("t,f_x,f_y,tau", "time,fx,fy,tau"), "f.csv:1: expected the header"),
        (CSV.replace("0.5,1,2,0.1", "0.5,1,2"), "f.csv:3: expected 4 columns"),
        (CSV.replace("0.5,1,2,0.1", "0.5,1,2,0.1,9"), "f.csv:3: expected 4 columns"),
        (CSV.replace("0.5,1,2,0.1", "0.5,1,x,0.1"), "f.csv:3: not a number"),
        (CSV.replace("1.0,0,0,0", "0.5,0,0,0"), "f.csv:4: time 0.5 s does not increase"),
        (CSV.replace("0.5,1,2,0.1", "0.5,1e4,2,0.1"), "f.csv:3: f_x = 10000 N is not in"),
        (CSV.replace("0.5,1,2,0.1", "0.5,1,-2e3,0.1"), "f.csv:3: f_y = -2000 N is not in"),
        (CSV.replace("0.5,1,2,0.1", "0.5,1,2,500"), "f.csv:3: tau = 500 N m is not in"),
        (CSV.replace("0,0,0,0\n", "-1,0,0,0\n", 1), "f.csv:2: t = -1 s is not in [0, 86400]"),
        (CSV.replace("1.0,0,0,0", "1.7e9,0,0,0"), "f.csv:4: t = 1.7e+09 s is not in"),
        ("t,f_x,f_y,tau\n", "f.csv: no force samples"),
        ("t,f_x,f_y,tau\n0," + "1" * 200_000 + ",0,0\n", "f.csv:2: malformed CSV"),
        (b"t,f_x,f_y,tau\n\x00", "f.csv:2: binary data"),
        (CSV.encode().replace(b"0.5,", b"0.\xb5,"), "f.csv:3: not UTF-8 text (byte 0xb5"),
    ],
)
def test_replay_csv_is_checked(tmp_path: Path, text: str | bytes, fragment: str) -> None:
    with pytest.raises(FormatError, match=re.escape(fragment)):
        read_force_csv(write(tmp_path, "f.csv", text))


def test_replay_csv_comments_and_blank_lines(tmp_path: Path) -> None:
    t, force = read_force_csv(write(tmp_path, "f.csv", "# recorded\n\n" + CSV + "\n,,,\n"))
    np.testing.assert_allclose(t, [0.0, 0.5, 1.0])
    np.testing.assert_allclose(force[1], [1.0, 2.0, 0.1])


# --- parameter files ------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("name", "text", "fragment"),
    [
        ("p.toml", "[sonar]\nunits = [[0.069, 0.136, nan]]\n", "sonar.units[0][2]: must be"),
        ("p.toml", "[teleop]\nk_f = inf\n", "teleop.k_f: must be a finite number"),
        ("p.yaml", "teleop:\n  k_f: .nan\n", "teleop.k_f: must be a finite number"),
        ("p.yaml", "teleop:\n  k_f: 1" + "0" * 400 + "\n", "teleop.k_f: 1000"),
        ("p.yaml", "0\n", "expected a table of parameter groups"),
        ("p.yaml", "[]\n", "expected a table of parameter groups"),
        ("p.yaml", "mpc: 2001-02-30\n", "day is out of range"),
        ("p.json", "{}", "unknown parameter file type"),
    ],
)
def test_params_numbers_finite(tmp_path: Path, name: str, text: str, fragment: str) -> None:
    with pytest.raises(ConfigError, match=re.escape(fragment)):
        load_params(write(tmp_path, name, text))


def test_params_encodings_and_empty_yaml(tmp_path: Path) -> None:
    from mpcteleop.params import SystemParams

    with pytest.raises(FormatError, match=r"p\.toml:2: not UTF-8 text \(byte 0xe9"):
        load_params(write(tmp_path, "p.toml", b"[mpc]\nradius_m = 0.3  # \xe9\n"))
    with pytest.raises(FormatError, match="cannot read"):
        load_params(tmp_path / "missing.toml")
    assert load_params(write(tmp_path, "e.yaml", "# nothing\n")) == SystemParams()


# --- ARIA robot files (no CLI command reads them) -------------------------------------------

ROBOT = """Section General settings
RobotRadius 250
RobotWidth 425
RobotLength 511
MaxVelocity 2200
MaxRVelocity 500
Section Sonar parameters
SonarNum 2
SonarUnit 0 69 136 90
SonarUnit 1 114 119 50
"""


@pytest.mark.parametrize(
    ("old", "new", "fragment"),
    [
        ("69 136 90", "69 136 nan", "r.p:9: SonarUnit: 'nan' is not finite"),
        ("114 119 50", "114 119 -inf", "r.p:10: SonarUnit: '-inf' is not finite"),
        ("114 119 50", "114 119 1e300", "r.p:10: SonarUnit 1 heading 1e+300 is beyond"),
        ("114 119 50", "114 119 400", "r.p:10: SonarUnit 1 heading 400 is beyond"),
        ("114 119 50", "114 119 -400", "r.p:10: SonarUnit 1 heading -400 is beyond"),
        ("69 136 90", "-2e4 136 90", "r.p:9: SonarUnit 0 x -20000 is beyond"),
        ("RobotRadius 250", "RobotRadius 0", "r.p:2: RobotRadius must be > 0, got 0"),
        ("MaxVelocity 2200", "MaxVelocity 0", "r.p:5: MaxVelocity must be > 0, got 0"),
        ("69 136 90", "69 1e300 90", "r.p:9: SonarUnit 0 y 1e+300 is beyond"),
        ("RobotRadius 250", "RobotRadius 1e300", "r.p:2: RobotRadius 1e+300 is beyond"),
        ("MaxVelocity 2200", "MaxVelocity nan", "r.p:5: MaxVelocity: 'nan' is not finite"),
    ],
)
def test_aria_values_finite_and_plausible(
    tmp_path: Path, old: str, new: str, fragment: str
) -> None:
    with pytest.raises(FormatError, match=re.escape(fragment)):
        read_robot_params(write(tmp_path, "r.p", ROBOT.replace(old, new)))


def test_aria_binary_and_missing_files(tmp_path: Path) -> None:
    with pytest.raises(FormatError, match=r"r\.p:1: binary data"):
        read_robot_params(write(tmp_path, "r.p", b"\x00\x01"))
    with pytest.raises(FormatError, match="cannot read"):
        read_robot_params(tmp_path / "none.p")
    # Latin-1 comments, as ARIA's Windows tools write them, still read.
    robot = read_robot_params(write(tmp_path, "l.p", ROBOT.encode() + b"; B\xfcro\n"))
    assert robot.sonar_units[0] == (0.069, 0.136, 90.0)
