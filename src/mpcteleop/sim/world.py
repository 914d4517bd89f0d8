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
file and, where the parser knows it, the line.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..errors import FormatError
from ..geometry import FloatArray

__all__ = ["World", "load_world", "world_from_mapping", "world_to_mapping"]

_KEYS = {"name", "walls", "start", "goal", "path", "description"}


@dataclass(frozen=True)
class World:
    """A static world. ``start`` is (x [m], y [m], theta [rad]) or None if the file has none."""

    name: str
    walls: FloatArray  # (M, 4) [m]
    start: FloatArray | None = None  # (3,)
    goal: FloatArray | None = None  # (2,)
    path: FloatArray | None = None  # (K, 2)
    description: str = ""
    points: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))  # map DATA, if any

    def with_start(self, start: FloatArray) -> World:
        return World(
            name=self.name,
            walls=self.walls,
            start=np.asarray(start, dtype=float),
            goal=self.goal,
            path=self.path,
            description=self.description,
            points=self.points,
        )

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


def _array(value: Any, cols: int, key: str, path: object) -> FloatArray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise FormatError(path, None, f"{key}: expected numbers, got {value!r}") from None
    if cols == 0:
        return arr
    arr = arr.reshape(-1, cols) if arr.size % cols == 0 and arr.ndim <= 2 else arr
    if arr.ndim != 2 or arr.shape[1] != cols:
        raise FormatError(path, None, f"{key}: expected rows of {cols} numbers, got {value!r}")
    if not np.all(np.isfinite(arr)):
        raise FormatError(path, None, f"{key}: values must be finite, got {value!r}")
    return arr


def world_from_mapping(data: Mapping[str, Any], name: str, path: object = "<world>") -> World:
    """Build a world from the YAML/JSON structure documented in this module."""
    unknown = set(data) - _KEYS
    if unknown:
        raise FormatError(path, None, f"unknown key(s) {sorted(unknown)}; known: {sorted(_KEYS)}")
    if "walls" not in data:
        raise FormatError(path, None, "missing key 'walls'")
    walls = _array(data["walls"], 4, "walls", path)
    start = None
    if data.get("start") is not None:
        s = _array(data["start"], 3, "start", path)[0]
        start = np.array([s[0], s[1], math.radians(s[2])])
    goal = None if data.get("goal") is None else _array(data["goal"], 2, "goal", path)[0]
    route = None if data.get("path") is None else _array(data["path"], 2, "path", path)
    if route is not None and route.shape[0] < 2:
        raise FormatError(path, None, "path: needs at least two waypoints")
    return World(
        name=str(data.get("name", name)),
        walls=walls,
        start=start,
        goal=goal,
        path=route,
        description=str(data.get("description", "")),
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
    """Read a world file: ``.yaml``/``.yml``/``.json`` (this module's format) or ``.map``."""
    path = Path(path)
    if path.suffix == ".map":
        from ..io.mobilesim import read_map

        m = read_map(path)
        start = None if m.home is None else np.asarray(m.home, dtype=float)
        return World(
            name=path.stem,
            walls=np.asarray(m.lines, dtype=float).reshape(-1, 4),
            start=start,
            points=np.asarray(m.points, dtype=float).reshape(-1, 2),
            description=f"MobileSim map {path.name}",
        )
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise FormatError(path, None, f"cannot read: {exc.strerror}") from None
    try:
        if path.suffix == ".json":
            data = json.loads(text)
        elif path.suffix in (".yaml", ".yml"):
            data = yaml.safe_load(text)
        else:
            raise FormatError(path, None, "unknown world format (use .yaml, .yml, .json or .map)")
    except json.JSONDecodeError as exc:
        raise FormatError(path, exc.lineno, exc.msg) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = None if mark is None else mark.line + 1
        raise FormatError(path, line, str(getattr(exc, "problem", exc))) from None
    if not isinstance(data, Mapping):
        raise FormatError(path, None, "expected a mapping with at least 'walls'")
    return world_from_mapping(data, path.stem, path)
