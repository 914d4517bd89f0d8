"""Worlds: walls as segments, a start pose, an optional goal and intended path.

Two file formats are read:

- the project's YAML/JSON world (``.yaml``, ``.yml``, ``.json``)::

      name: corridor            # optional, defaults to the file name
      walls:                    # one wall a row: x1, y1, x2, y2 [m]
        - [0.0, 0.0, 8.0, 0.0]
        - [0.0, 1.2, 8.0, 1.2]
      start: [0.5, 0.6, 0.0]    # x [m], y [m], theta [deg]
      goal: [7.5, 0.6]          # optional, [m]
      path:                     # optional intended path, waypoints [m]
        - [0.5, 0.6]
        - [7.5, 0.6]

- MobileSim/ARIA ``.map`` files: ``LINES`` become walls, ``Cairn: RobotHome`` the start.

Unknown keys and malformed values raise :class:`~mpcteleop.errors.FormatError` naming the
file and the key (``start``, ``walls[3]``, ``path[2]``...), or the line of a syntax error:
``start`` must be exactly 3 numbers, ``goal`` and each waypoint 2, each wall 4, all finite,
coordinates within :data:`~mpcteleop._input.MAX_COORDINATE_M` (10 km). A key given twice is
an error naming it (and, in YAML, its line). A file that is not UTF-8 text is named with the
line and byte offset of the first bad byte.

A world read from a file remembers it (:class:`WorldFile`: the path and the SHA-256 of the
bytes parsed, for the run's manifest) and, for a ``.map``, the line of each wall, so that
:func:`check_start` can say which wall a start pose overlaps and where it is written.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .._input import (
    MAX_ANGLE_RAD,
    MAX_COORDINATE_M,
    decode_text,
    first_implausible,
    implausible_pose,
    load_yaml,
    read_bytes,
    sha256_hex,
)
from ..errors import FormatError, ScenarioError
from ..geometry import FloatArray, point_segment_distance

__all__ = [
    "World",
    "WorldFile",
    "check_start",
    "load_world",
    "world_from_mapping",
    "world_to_mapping",
]

_KEYS = {"name", "walls", "start", "goal", "path", "description"}


@dataclass(frozen=True, slots=True)
class WorldFile:
    """The file a world was read from: its path (absolute) and the SHA-256 of its bytes."""

    path: str
    sha256: str


@dataclass(frozen=True)
class World:
    """A static world. ``start`` is (x [m], y [m], theta [rad]) or None if the file has none.

    ``file`` is the file it was read from (None for a world built in code); ``wall_lines``
    the 1-based line of each wall in that file, where the format has one wall a line (a
    ``.map``), else empty; ``start_origin`` says where the start pose came from
    (``Cairn: RobotHome``, ``start`` for the key of a world file, ``--start``; empty: the
    world's own), for messages and the manifest.
    """

    name: str
    walls: FloatArray  # (M, 4) [m]
    start: FloatArray | None = None  # (3,)
    goal: FloatArray | None = None  # (2,)
    path: FloatArray | None = None  # (K, 2)
    description: str = ""
    points: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))  # map DATA, if any
    file: WorldFile | None = None
    wall_lines: tuple[int, ...] = ()
    start_origin: str = ""

    def with_start(self, start: FloatArray, origin: str = "") -> World:
        """This world with its start pose replaced by ``start`` (3,) [m, m, rad], given by
        ``origin`` (``--start``...)."""
        return dataclasses.replace(self, start=np.asarray(start, dtype=float), start_origin=origin)

    def wall_origin(self, i: int) -> str:
        """Where wall ``i`` comes from: ``office.map:57``, ``world.yaml walls[3]``..."""
        if self.file is not None and len(self.wall_lines) == self.walls.shape[0]:
            return f"{self.file.path}:{self.wall_lines[i]}"
        if self.file is not None:
            return f"{self.file.path} walls[{i}]"
        return f"wall {i} of the world {self.name!r}"

    def bounds(self, margin: float = 0.5) -> tuple[float, float, float, float]:
        """(xmin, xmax, ymin, ymax) of the walls, start and path, with a margin [m]."""
        xs = [self.walls[:, 0], self.walls[:, 2]]
        ys = [self.walls[:, 1], self.walls[:, 3]]
        for arr in (self.start, self.path, self.goal):
            if arr is not None:
                a = np.asarray(arr).reshape(-1, np.asarray(arr).shape[-1])
                xs.append(a[:, 0])
                ys.append(a[:, 1])
        x = np.concatenate(xs)
        y = np.concatenate(ys)
        return (x.min() - margin, x.max() + margin, y.min() - margin, y.max() + margin)


def check_start(world: World, radius_m: float) -> None:
    """Refuse a start pose that is implausible or puts the robot's footprint into a wall.

    The footprint is the disc of ``radius_m`` (``robot.radius_m``) about the pose; a start
    whose centre lies closer than that to a wall would begin the run in contact, and every
    clearance and collision figure of the run would measure the start, not the driving.

    Raises
    ------
    ScenarioError
        Naming the pose and where it came from (``world.start_origin``) and, for an
        overlap, the nearest wall's end points [m] and where it is written
        (:meth:`World.wall_origin`).
    """
    if world.start is None:
        return
    x, y, theta = (float(v) for v in world.start)
    what = _start_label(world)
    problem = implausible_pose(x, y, theta)
    if problem is not None:
        raise ScenarioError(f"{what} ({x:g}, {y:g}, {theta:g} rad): {problem}")
    if world.walls.shape[0] == 0:
        return
    d = point_segment_distance(np.array([[x, y]]), world.walls)[0]
    i = int(np.argmin(d))
    if d[i] < radius_m:
        x1, y1, x2, y2 = (float(v) for v in world.walls[i])
        raise ScenarioError(
            f"{what} ({x:g} m, {y:g} m, {math.degrees(theta):g} deg): the robot's footprint "
            f"(robot.radius_m = {radius_m:g} m) overlaps the wall ({x1:g}, {y1:g})-({x2:g}, "
            f"{y2:g}) m of {world.wall_origin(i)}: its centre is {d[i]:.3f} m from it; start "
            f"at least {radius_m:g} m from every wall"
        )


def _start_label(world: World) -> str:
    """``--start``, or ``the start pose of FILE (Cairn: RobotHome)``..., for messages."""
    origin = world.start_origin
    if origin.startswith("--"):
        return origin
    where = world.file.path if world.file is not None else repr(world.name)
    return f"the start pose of {where}" + (f" ({origin})" if origin else "")


def _number(value: Any, key: str, path: object) -> float:
    """One finite number; YAML 1.1 reads ``1e3`` as a string, so numeric strings count."""
    if isinstance(value, bool) or not isinstance(value, int | float | str):
        raise FormatError(path, None, f"{key}: expected a number, got {_short(value)}")
    try:
        x = float(value)
    except (ValueError, OverflowError):
        raise FormatError(path, None, f"{key}: expected a number, got {_short(value)}") from None
    if not math.isfinite(x):
        raise FormatError(path, None, f"{key}: must be finite, got {value!r}")
    return x


def _vector(value: Any, names: tuple[str, ...], key: str, path: object) -> list[float]:
    """Exactly ``len(names)`` finite numbers, a list named ``key`` in errors."""
    if isinstance(value, str | bytes) or not isinstance(value, Sequence):
        raise FormatError(path, None, f"{key}: expected [{', '.join(names)}], got {_short(value)}")
    if len(value) != len(names):
        raise FormatError(
            path,
            None,
            f"{key}: expected {len(names)} numbers [{', '.join(names)}], got {len(value)}: "
            f"{_short(value)}",
        )
    return [_number(v, f"{key}[{i}]", path) for i, v in enumerate(value)]


def _point(value: Any, names: tuple[str, ...], key: str, path: object) -> list[float]:
    """A vector whose first entries are coordinates [m] within the plausible world."""
    v = _vector(value, names, key, path)
    coords = [x for x, name in zip(v, names, strict=True) if not name.startswith("theta")]
    bad = first_implausible(coords, MAX_COORDINATE_M)
    if bad is not None:
        raise FormatError(
            path, None, f"{key}: coordinate {bad:g} m is beyond +-{MAX_COORDINATE_M:g} m"
        )
    return v


def _rows(value: Any, names: tuple[str, ...], key: str, path: object) -> FloatArray:
    """A list of points, each named ``key[i]`` in errors; (K, len(names))."""
    if isinstance(value, str | bytes) or not isinstance(value, Sequence):
        raise FormatError(path, None, f"{key}: expected a list of [{', '.join(names)}] rows")
    rows = [_point(row, names, f"{key}[{i}]", path) for i, row in enumerate(value)]
    return np.array(rows, dtype=float).reshape(-1, len(names))


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _text(data: Mapping[str, Any], key: str, default: str, path: object) -> str:
    value = data.get(key, default)
    if isinstance(value, bool) or not isinstance(value, str | int | float):
        raise FormatError(path, None, f"{key}: expected a string, got {_short(value)}")
    return str(value)


def world_from_mapping(data: Mapping[str, Any], name: str, path: object = "<world>") -> World:
    """Build a world from the YAML/JSON structure documented in this module.

    Raises
    ------
    FormatError
        Naming ``path`` and the key (``start``, ``goal``, ``walls[3]``, ``path[2][1]``...)
        of an unknown key, a list of the wrong length, a value that is not a finite number
        or a coordinate beyond :data:`~mpcteleop._input.MAX_COORDINATE_M` (10 km).
    """
    unknown = sorted(map(str, set(data) - _KEYS))
    if unknown:
        raise FormatError(path, None, f"unknown key(s) {unknown}; known: {sorted(_KEYS)}")
    if "walls" not in data:
        raise FormatError(path, None, "missing key 'walls'")
    walls = _rows(data["walls"], ("x1", "y1", "x2", "y2"), "walls", path)
    start = None
    if data.get("start") is not None:
        x, y, theta_deg = _point(data["start"], ("x", "y", "theta_deg"), "start", path)
        if abs(math.radians(theta_deg)) > MAX_ANGLE_RAD:
            raise FormatError(path, None, f"start: heading {theta_deg:g} deg is not plausible")
        start = np.array([x, y, math.radians(theta_deg)])
    goal = None
    if data.get("goal") is not None:
        goal = np.array(_point(data["goal"], ("x", "y"), "goal", path))
    route = None if data.get("path") is None else _rows(data["path"], ("x", "y"), "path", path)
    if route is not None and route.shape[0] < 2:
        raise FormatError(path, None, "path: needs at least two waypoints")
    return World(
        name=_text(data, "name", name, path),
        walls=walls,
        start=start,
        goal=goal,
        path=route,
        description=_text(data, "description", "", path),
    )


def world_to_mapping(world: World) -> dict[str, Any]:
    """The YAML/JSON structure of a world (theta in degrees), for writing it back."""
    out: dict[str, Any] = {"name": world.name, "walls": world.walls.tolist()}
    if world.description:
        out["description"] = world.description
    if world.start is not None:
        s = world.start
        out["start"] = [float(s[0]), float(s[1]), math.degrees(float(s[2]))]
    if world.goal is not None:
        out["goal"] = world.goal.tolist()
    if world.path is not None:
        out["path"] = world.path.tolist()
    return out


def load_world(path: str | Path) -> World:
    """Read a world file: ``.yaml``/``.yml``/``.json`` (this module's format) or ``.map``.

    Warns
    -----
    InputWarning
        For a ``.map`` that has no walls or may be cut short (see :mod:`mpcteleop.io.mobilesim`).
    """
    path = Path(path)
    if path.suffix not in (".json", ".yaml", ".yml", ".map"):
        raise FormatError(path, None, "unknown world format (use .yaml, .yml, .json or .map)")
    data = read_bytes(path)
    text = decode_text(data, path)
    file = WorldFile(path=str(path.resolve()), sha256=sha256_hex(data))
    if path.suffix == ".map":
        from ..io.mobilesim import parse_map

        m = parse_map(text, source=path)
        start = None if m.home is None else np.asarray(m.home, dtype=float)
        return World(
            name=path.stem,
            walls=np.asarray(m.lines, dtype=float).reshape(-1, 4),
            start=start,
            points=np.asarray(m.points, dtype=float).reshape(-1, 2),
            description=f"MobileSim map {path.name}",
            file=file,
            wall_lines=m.line_numbers,
            start_origin="Cairn: RobotHome",
        )
    world = world_from_mapping(_parse(path, text), path.stem, path)
    return dataclasses.replace(world, file=file, start_origin="start")


def _unique_pairs(path: Path) -> Any:
    """A JSON ``object_pairs_hook`` that refuses a key given twice in one object."""

    def hook(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for key, value in pairs:
            if key in out:
                raise FormatError(path, None, f"key {key!r} given twice in one object")
            out[key] = value
        return out

    return hook


def _parse(path: Path, text: str) -> Mapping[str, Any]:
    """The mapping of a JSON or YAML world file, or a FormatError naming the line."""
    try:
        if path.suffix == ".json":
            data = json.loads(text, object_pairs_hook=_unique_pairs(path))
        else:
            data = load_yaml(text)
    except json.JSONDecodeError as exc:
        raise FormatError(path, exc.lineno, exc.msg) from None
    except yaml.YAMLError as exc:
        problem = getattr(exc, "problem", None) or str(exc)
        raise FormatError(path, _yaml_line(exc, text), problem) from None
    except FormatError:
        raise
    except ValueError as exc:  # YAML builds dates itself: 2001-02-30 fails in datetime
        raise FormatError(path, None, f"invalid value: {exc}") from None
    except RecursionError:  # the parsers recurse once per nesting level
        raise FormatError(path, None, "nested too deeply to be a world file") from None
    if not isinstance(data, Mapping):
        raise FormatError(path, None, "expected a mapping with at least 'walls'")
    return data


def _yaml_line(exc: yaml.YAMLError, text: str) -> int | None:
    """The 1-based line of a YAML error: its mark, or the reader's character position."""
    mark = getattr(exc, "problem_mark", None)
    if mark is not None:
        return int(mark.line) + 1
    position = getattr(exc, "position", None)  # a ReaderError (a control character)
    return None if position is None else text.count("\n", 0, int(position)) + 1
