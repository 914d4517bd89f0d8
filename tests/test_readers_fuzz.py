"""Property tests: any bytes fed to a reader give a clean project error or a valid result.

Each reader gets random bytes and random mutations of a valid file (a line or a token
deleted, duplicated or replaced, nan / 1e300 / huge counts inserted, a byte changed). It
must raise :class:`~mpcteleop.errors.MpcteleopError` or return a result that keeps the
reader's promises: finite numbers within the plausibility limits, shapes and declared
counts consistent. Any other exception, or an example slower than the deadline, fails.
"""

from __future__ import annotations

import gzip
import json
import math
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mpcteleop._input import (
    MAX_ANGLE_RAD,
    MAX_COORDINATE_M,
    MAX_FORCE_N,
    MAX_RANGE_M,
    MAX_REPLAY_TIME_S,
    MAX_TORQUE_N_M,
)
from mpcteleop.config import load_params, params_to_dict
from mpcteleop.errors import MpcteleopError
from mpcteleop.io.carmen import CarmenLog, read_log
from mpcteleop.io.mobilesim import MobileSimMap, read_map
from mpcteleop.params import SystemParams
from mpcteleop.sim.operators import read_force_csv
from mpcteleop.sim.world import World, load_world

FUZZ = settings(
    max_examples=150,
    deadline=2000,  # ms: a generous bound on a shared machine; a hang fails it
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)

MAP = """2D-Map
MinPos: 100 200
MaxPos: 300 400
NumPoints: 2
LineMinPos: 0 0
LineMaxPos: 4000 3000
NumLines: 3
Cairn: RobotHome 500 500 30 "" ICON "Home"
LINES
0 0 4000 0
4000 0 4000 3000
0 3000 4000 3000
DATA
100 200
300 400
"""

LOG = """PARAM robot_front_laser_max 50 0 host 0
FLASER 3 1 2 60 1 2 0.5 1 2 0.5 13 host 13
FLASER 3 2 0 3 1.5 2 0.6 1.5 2 0.6 14 host 14
ODOM 1 2 0.5 0.3 0.1 0 12.5 host 12.5
ROBOTLASER1 0 -1 2 0.5 30 0.01 0 2 1 3 1 7 1 2 0.5 3 4 0.25 0 0 0 0 0 15 h 15
"""

WORLD_DATA: dict[str, Any] = {
    "name": "corridor",
    "walls": [[0, 0, 8, 0], [0, 1.2, 8, 1.2]],
    "start": [0.5, 0.6, 0],
    "goal": [7.5, 0.6],
    "path": [[0.5, 0.6], [7.5, 0.6]],
}
WORLD_YAML = yaml.safe_dump(WORLD_DATA, default_flow_style=None)
WORLD_JSON = json.dumps(WORLD_DATA, indent=1)

PARAMS_TOML = """[mpc]
radius_m = 0.3
force_weight = [1, 1, 1]
horizon_steps = 5
[teleop]
w_c = 2
[sonar]
units = [[0.069, 0.136, 90.0], [0.114, 0.119, 50.0]]
"""
PARAMS_YAML = "mpc:\n  radius_m: 0.3\n  horizon_steps: 5\nteleop:\n  w_c: 2\n"

CSV = "t,f_x,f_y,tau\n0,0,0,0\n0.5,1,2,0.1\n1.0,0,0,0\n"

# Tokens that break readers: non-finite and huge numbers, counts, section names, syntax.
NASTY = [
    "nan", "-nan", "NaN", "inf", "-inf", ".nan", ".inf", "1e300", "-1e300", "1e400", "1e7",
    "99999999999999999999", "0", "-1", "1", "3", "181", "2.5", "x", "", '"', "'", ";", "#",
    ",", "[", "]", "{", "}", ":", "-", "null", "true", "LINES", "DATA", "NumLines:",
    "NumPoints:", "Cairn:", "FLASER", "ODOM", "ROBOTLASER1", "PARAM", "t", "f_x", "walls",
    "start", "[[0, 0, 1e300, 0]]", "[1, 2, 3, 4, 5, 6]",
]  # fmt: skip
# What a number may turn into: non-finite, beyond every plausibility limit, or just odd.
NUMBERS = [
    "nan", "-nan", ".nan", "inf", "-inf", ".inf", "1e300", "-1e300", "1e400", "1.0e+300",
    "99999999999999999999", "-1", "0", "1e7", "-2e4", "5000",
]  # fmt: skip
_SEP = re.compile(r"(\s+|,|\[|\])")
_NUMBER = re.compile(r"[-+]?\d+(\.\d*)?([eE][-+]?\d+)?")


def _token_edit(line: str, data: st.DataObject, numbers_only: bool) -> str:
    """Delete, duplicate, replace or follow one token of ``line`` (a number, if asked)."""
    parts = _SEP.split(line)
    words = [i for i in range(0, len(parts), 2) if parts[i]]
    if numbers_only:
        words = [i for i in words if _NUMBER.fullmatch(parts[i])]
    if not words:
        return line
    i = data.draw(st.sampled_from(words))
    if numbers_only:
        parts[i] = data.draw(st.sampled_from(NUMBERS))
        return "".join(parts)
    op = data.draw(st.sampled_from(["delete", "duplicate", "replace", "insert"]))
    new = data.draw(
        st.sampled_from(NASTY)
        | st.text(st.characters(min_codepoint=32, max_codepoint=126), max_size=6)
    )
    sep = parts[i + 1] if i + 1 < len(parts) and parts[i + 1] else " "  # keep list syntax
    if op == "delete":
        parts[i] = ""
    elif op == "duplicate":
        parts[i] = f"{parts[i]}{sep}{parts[i]}"
    elif op == "replace":
        parts[i] = new
    else:
        parts[i] = f"{parts[i]}{sep}{new}"
    return "".join(parts)


_OPS = ["line-", "line+", "line~", "token", "token", "number", "number", "number", "byte"]


def _mutate(text: str, data: st.DataObject) -> bytes:
    """One to three random edits of lines, tokens, numbers or bytes of ``text``."""
    lines = text.split("\n")
    raw: bytes | None = None
    for _ in range(data.draw(st.integers(1, 3))):
        op = data.draw(st.sampled_from(_OPS))
        if raw is not None and op != "byte":
            break  # after a byte edit the text may not decode: stay at the byte level
        k = data.draw(st.integers(0, len(lines) - 1))
        if op == "line-":
            del lines[k]
        elif op == "line+":
            lines.insert(k, lines[k])
        elif op == "line~":
            lines[k] = " ".join(data.draw(st.lists(st.sampled_from(NASTY), max_size=6)))
        elif op in ("token", "number"):
            lines[k] = _token_edit(lines[k], data, numbers_only=op == "number")
        else:
            b = bytearray(raw if raw is not None else "\n".join(lines).encode())
            at = data.draw(st.integers(0, max(len(b) - 1, 0)))
            b[at:at + 1] = bytes([data.draw(st.integers(0, 255))])  # fmt: skip
            raw = bytes(b)
        if not lines:
            lines = [""]
    return raw if raw is not None else "\n".join(lines).encode()


def _feed(tmp_path: Path, name: str, content: bytes, reader: Callable[[Path], Any]) -> Any:
    """The reader's result, or None for a project error; any other exception fails."""
    f = tmp_path / name
    f.write_bytes(content)
    try:
        return reader(f)
    except MpcteleopError:
        return None


def _within(a: Any, limit: float) -> bool:
    return bool(np.all(np.abs(np.asarray(a, dtype=float)) <= limit))


# --- oracles: what a valid result promises ------------------------------------------------


def _declared(text: str) -> dict[str, int]:
    """The NumLines / NumPoints of the header, read the way ARIA lays it out."""
    out: dict[str, int] = {}
    body = [s.split(";", 1)[0].strip() for s in text.splitlines()]
    body = [s for s in body if s]
    for s in body[1:]:
        if len(s.split()) == 1 and s.isalpha() and s.isupper():
            break  # the first section ends the header
        key, _, rest = s.partition(" ")
        if key in ("NumLines:", "NumPoints:"):
            out[key] = int(rest)
    return out


def check_map(m: MobileSimMap, data: bytes) -> None:
    assert m.lines.ndim == 2 and m.lines.shape[1] == 4
    assert m.points.ndim == 2 and m.points.shape[1] == 2
    assert _within(m.lines, MAX_COORDINATE_M) and _within(m.points, MAX_COORDINATE_M)
    for _, x, y, theta, _ in m.cairns:
        assert _within([x, y], MAX_COORDINATE_M) and abs(theta) <= MAX_ANGLE_RAD
    declared = _declared(data.decode("utf-8-sig"))
    if "NumLines:" in declared:
        assert declared["NumLines:"] == m.lines.shape[0]
    if "NumPoints:" in declared:
        assert declared["NumPoints:"] == m.points.shape[0]


def check_log(log: CarmenLog, data: bytes) -> None:
    s = log.scans
    k = len(s)
    assert s.poses.shape == (k, 3) and s.odom_poses.shape == (k, 3) and s.times_s.shape == (k,)
    assert s.ranges_m.shape == (k, s.angles_rad.shape[0])
    assert np.all(np.isfinite(s.times_s)) and _within(s.angles_rad, MAX_ANGLE_RAD)
    for poses in (s.poses, s.odom_poses, log.odometry.poses):
        assert _within(poses[:, :2], MAX_COORDINATE_M) and _within(poses[:, 2], MAX_ANGLE_RAD)
    r = s.ranges_m[np.isfinite(s.ranges_m)]
    assert np.all((r > 0) & (r < s.max_range_m)) and s.max_range_m <= MAX_RANGE_M
    assert k == 0 or r.size > 0  # scans come with at least one valid range
    text = gzip.decompress(data) if data[:2] == b"\x1f\x8b" else data
    for raw in text.split(b"\n"):
        head = raw.split(None, 1)[:1]
        if head in ([b"FLASER"], [b"ODOM"], [b"ROBOTLASER1"]):
            assert len(tok := raw.decode().split()) == _layout(tok)  # exactly its fields


def _layout(tok: list[str]) -> int:
    """The field count of a CARMEN line by its counts (see the CARMEN formats)."""
    if tok[0] == "FLASER":
        return int(tok[1]) + 11
    if tok[0] == "ROBOTLASER1":
        n = int(tok[8])
        return n + int(tok[9 + n]) + 24
    return 10


def check_world(w: World, data: bytes, parse: Callable[[str], Any]) -> None:
    assert w.walls.ndim == 2 and w.walls.shape[1] == 4 and _within(w.walls, MAX_COORDINATE_M)
    raw = parse(data.decode("utf-8-sig"))
    for key, n in (("start", 3), ("goal", 2)):
        value = getattr(w, key)
        if value is not None:
            assert value.shape == (n,) and np.all(np.isfinite(value))
            assert len(raw[key]) == n  # exactly n numbers in the file, none dropped
    assert all(len(row) == 4 for row in raw["walls"])
    if w.path is not None:
        assert w.path.shape[0] >= 2 and w.path.shape[1] == 2
        assert _within(w.path, MAX_COORDINATE_M)


def check_params(p: SystemParams) -> None:
    def numbers(v: Any) -> list[float]:
        if isinstance(v, dict):
            return [x for item in v.values() for x in numbers(item)]
        if isinstance(v, list):
            return [x for item in v for x in numbers(item)]
        return [float(v)] if isinstance(v, int | float) and not isinstance(v, bool) else []

    assert isinstance(p, SystemParams)
    assert all(math.isfinite(x) for x in numbers(params_to_dict(p)))


def check_csv(result: tuple[Any, Any]) -> None:
    t, force = result
    assert t.ndim == 1 and force.shape == (t.shape[0], 3) and t.shape[0] >= 1
    assert np.all(np.diff(t) > 0) and np.all((t >= 0) & (t <= MAX_REPLAY_TIME_S))
    assert _within(force[:, :2], MAX_FORCE_N) and _within(force[:, 2], MAX_TORQUE_N_M)


# --- the properties ---------------------------------------------------------------------------

_yaml_or_json: dict[str, Callable[[str], Any]] = {".yaml": yaml.safe_load, ".json": json.loads}


def _check_any(name: str, content: bytes, tmp_path: Path) -> None:
    """Read ``content`` as file ``name`` and check a valid result with its oracle."""
    if name.endswith(".map"):
        m = _feed(tmp_path, name, content, read_map)
        if m is not None:
            check_map(m, content)
    elif ".log" in name:
        # auto picks ROBOTLASER1 when there is one: ask for FLASER too, to see those scans
        for laser in ("auto", "FLASER"):
            log = _feed(tmp_path, name, content, lambda f, k=laser: read_log(f, laser=k))
            if log is not None:
                check_log(log, content)
    elif name.startswith("world"):
        w = _feed(tmp_path, name, content, load_world)
        if w is not None:
            check_world(w, content, _yaml_or_json[Path(name).suffix])
    elif name.startswith("params"):
        p = _feed(tmp_path, name, content, load_params)
        if p is not None:
            check_params(p)
    else:
        result = _feed(tmp_path, name, content, read_force_csv)
        if result is not None:
            check_csv(result)


VALID = {
    "m.map": MAP,
    "l.log": LOG,
    "world.yaml": WORLD_YAML,
    "world.json": WORLD_JSON,
    "params.toml": PARAMS_TOML,
    "params.yaml": PARAMS_YAML,
    "f.csv": CSV,
}


def test_valid_fixtures_pass_their_oracles(tmp_path: Path) -> None:
    for name, text in VALID.items():
        f = tmp_path / name
        f.write_text(text)
    check_map(read_map(tmp_path / "m.map"), MAP.encode())
    check_log(read_log(tmp_path / "l.log"), LOG.encode())
    check_world(load_world(tmp_path / "world.yaml"), WORLD_YAML.encode(), yaml.safe_load)
    check_world(load_world(tmp_path / "world.json"), WORLD_JSON.encode(), json.loads)
    check_params(load_params(tmp_path / "params.toml"))
    check_params(load_params(tmp_path / "params.yaml"))
    check_csv(read_force_csv(tmp_path / "f.csv"))


# A log line holds many fields, each with its own check: the log gets more examples.
_EXAMPLES = {"l.log": 400}


@pytest.mark.parametrize("name", sorted(VALID))
def test_mutated_files_give_a_project_error_or_a_valid_result(tmp_path: Path, name: str) -> None:
    @settings(FUZZ, max_examples=_EXAMPLES.get(name, 150))
    @given(data=st.data())
    def mutated(data: st.DataObject) -> None:
        _check_any(name, _mutate(VALID[name], data), tmp_path)

    mutated()


@pytest.mark.parametrize("name", sorted(VALID))
@settings(FUZZ, max_examples=60)
@given(noise=st.binary(max_size=400))
def test_random_bytes_give_a_project_error_or_a_valid_result(
    tmp_path: Path, name: str, noise: bytes
) -> None:
    _check_any(name, noise, tmp_path)


@settings(FUZZ, max_examples=120)
@given(data=st.data())
def test_mutated_corrupt_and_truncated_gzip_logs(tmp_path: Path, data: st.DataObject) -> None:
    gz = bytearray(gzip.compress(_mutate(LOG, data)))
    if data.draw(st.booleans()):  # corrupt the deflate stream after the 10-byte header
        at = data.draw(st.integers(10, len(gz) - 1))
        gz[at] = data.draw(st.integers(0, 255))
    cut = data.draw(st.integers(0, len(gz)))
    _check_any("z.log.gz", bytes(gz[:cut]), tmp_path)
    _check_any("r.log.gz", b"\x1f\x8b" + data.draw(st.binary(max_size=200)), tmp_path)
