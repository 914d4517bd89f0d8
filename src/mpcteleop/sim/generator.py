"""Seeded random worlds and operators for closed-loop benchmarks (issue 6).

Every world is a :class:`~mpcteleop.sim.world.World` with walls, a start pose, an intended
path and a goal (the path's last point), made from one explicit integer seed: the same seed
gives the same world on any machine. A held-out split is simply another seed range
(:data:`SPLIT_OFFSETS`).

Kinds
-----
- ``corridor``: a straight corridor with a box protruding from the wall the path hugs (and
  sometimes a second one across).
- ``doorway``: a room split by a wall with a door; the path crosses off the door's centre.
- ``lturn``: an L-shaped hallway turning left or right; the path cuts the inner corner.
- ``clutter``: a room with boxes beside a gently bending path.
- ``posts``: a room filled wall to wall with round posts (12-gons), free gaps of 0.45-1.5 m
  between neighbours, threaded by a bending path (the gaps an assistance may join into
  phantom walls).
- ``furniture``: a room with tables, chairs (their legs) and thin columns; the path passes
  between the pieces, never under a table or a chair.
- ``mixed``: a room split by a wall with a door, with boxes, posts and furniture; the path
  crosses the door.
- ``map``: a MobileSim ``.map`` (its walls); a random start and goal in free space and the
  shortest grid path between them (see :func:`map_world`).

In each synthetic kind the generator draws a design clearance c, the least distance the
intended path should keep from the walls, uniformly in ``clearance_m`` (a point robot on the
path never touches a wall), and places the walls so; c below the footprint radius (0.25 m)
makes the path graze or hit a wall without assistance, as the operators do not look at the
walls. The achieved clearance is measured exactly and stored (``path_clearance_m``). Every
synthetic world is then moved by a random rigid motion, so that nothing depends on the axes.
The layouts of ``posts``, ``furniture`` and ``mixed`` are in :mod:`.generator_objects` and
:mod:`.generator_posts`.
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from ..errors import ScenarioError
from ..geometry import FloatArray, point_segment_distance
from .generator_objects import furniture_layout, mixed_layout
from .generator_posts import posts_layout
from .world import World, load_world

__all__ = [
    "KINDS",
    "SPLIT_OFFSETS",
    "GeneratedWorld",
    "GeneratorParams",
    "generate_world",
    "map_world",
    "path_clearance",
]

KINDS: tuple[str, ...] = ("corridor", "doorway", "lturn", "clutter", "posts", "furniture", "mixed")
SPLIT_OFFSETS: dict[str, int] = {"train": 0, "heldout": 1_000_000}
_MIN_OK_M = 0.03  # a path closer than this to a wall is rejected (it could cross it)
_TRIES = 50


@dataclass(frozen=True, slots=True, kw_only=True)
class GeneratorParams:
    """Ranges of the random worlds (uniform draws).

    Attributes
    ----------
    clearance_m : range of the intended path's design clearance from the walls [m]
    map_cell_m : cell of the planning grid on ``.map`` worlds [m]
    map_path_length_m : range of the grid path length between start and goal on maps [m]
    map_endpoint_clearance_m : least clearance of the start and the goal on maps [m]
    """

    clearance_m: tuple[float, float] = (0.05, 0.45)
    map_cell_m: float = 0.1
    map_path_length_m: tuple[float, float] = (4.0, 7.0)
    map_endpoint_clearance_m: float = 0.6

    def __post_init__(self) -> None:
        lo, hi = self.clearance_m
        if not (_MIN_OK_M <= lo <= hi):
            raise ScenarioError(f"clearance_m must be {_MIN_OK_M} <= lo <= hi, got {lo, hi}")
        lo, hi = self.map_path_length_m
        if not (0.0 < lo <= hi):
            raise ScenarioError(f"map_path_length_m must be 0 < lo <= hi, got {lo, hi}")
        if not (0.01 <= self.map_cell_m <= 0.5):
            raise ScenarioError(f"map_cell_m must be in [0.01, 0.5] m, got {self.map_cell_m}")
        if self.map_endpoint_clearance_m <= 0:
            raise ScenarioError("map_endpoint_clearance_m must be positive")


@dataclass(frozen=True)
class GeneratedWorld:
    """A generated world and how it was made.

    Attributes
    ----------
    world : walls, start, goal and intended path
    kind : one of :data:`KINDS` or ``map``
    seed : the seed it was made from
    design_clearance_m : the clearance the generator aimed for [m]
    path_clearance_m : the least distance of the intended path from the walls [m]
    path_length_m : length of the intended path [m]
    """

    world: World
    kind: str
    seed: int
    design_clearance_m: float
    path_clearance_m: float
    path_length_m: float


def path_clearance(path: FloatArray, walls: FloatArray, step_m: float = 0.01) -> float:
    """Least distance [m] of the polyline ``path`` (K, 2) from ``walls`` (M, 4).

    The path is sampled every ``step_m`` (its exact value is within step_m / 2 below).
    """
    pts = _densify(np.asarray(path, dtype=float).reshape(-1, 2), step_m)
    if walls.shape[0] == 0:
        return math.inf
    return float(point_segment_distance(pts, walls).min())


def _densify(path: FloatArray, step_m: float) -> FloatArray:
    out = [path[:1]]
    for a, b in itertools.pairwise(path):
        n = max(1, math.ceil(float(np.hypot(*(b - a))) / step_m))
        out.append(a + (b - a) * (np.arange(1, n + 1) / n)[:, None])
    return np.concatenate(out)


def _length(path: FloatArray) -> float:
    return float(np.hypot(*np.diff(path, axis=0).T).sum())


def _box(cx: float, cy: float, hx: float, hy: float, angle: float = 0.0) -> list[list[float]]:
    """The four sides of a rectangle of half sizes hx, hy [m] centred at (cx, cy)."""
    c, s = math.cos(angle), math.sin(angle)
    # robot_to_world of geometry, inlined: the position is added before the -s term
    corners = [(cx + c * x - s * y, cy + s * x + c * y) for x, y in _corners(hx, hy)]
    return [[*corners[i], *corners[(i + 1) % 4]] for i in range(4)]


def _corners(hx: float, hy: float) -> list[tuple[float, float]]:
    return [(-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy)]


Layout = tuple[list[list[float]], list[list[float]], float]  # walls, path, design clearance


def _corridor(rng: np.random.Generator, c: float) -> Layout:
    length, width = rng.uniform(6.0, 7.5), rng.uniform(1.1, 1.8)
    half = width / 2
    c = min(c, half - 0.12)
    side = float(rng.choice([-1.0, 1.0]))
    y1 = side * rng.uniform(0.0, half - c - 0.1)  # the path hugs the box's side
    x1 = rng.uniform(1.5, 2.5)
    walls = [[0.0, -half, length, -half], [0.0, half, length, half]]
    walls += [[0.0, -half, 0.0, half], [length, -half, length, half]]
    xb, bw = rng.uniform(x1 + 1.0, length - 2.0), rng.uniform(0.15, 0.4)
    face = y1 + side * c
    walls += _box(xb, (face + side * half) / 2, bw, abs(side * half - face) / 2)
    if rng.random() < 0.5:  # a second box across, farther from the path
        c2 = rng.uniform(c, c + 0.3)
        face2 = y1 - side * c2
        if abs(face2) < half - 0.05:
            xb2 = rng.uniform(xb + 0.8, length - 0.6)
            walls += _box(xb2, (face2 - side * half) / 2, 0.2, abs(side * half + face2) / 2)
    path = [[0.6, rng.uniform(-0.15, 0.15)], [x1, y1], [length - 0.6, y1]]
    return walls, path, c


def _doorway(rng: np.random.Generator, c: float) -> Layout:
    length, height = rng.uniform(6.0, 7.0), rng.uniform(3.0, 4.0)
    xd, door = rng.uniform(2.5, length - 2.5), rng.uniform(0.75, 1.2)
    yd = rng.uniform(-height / 2 + door / 2 + 0.4, height / 2 - door / 2 - 0.4)
    c = min(c, door / 2)
    offset = float(rng.choice([-1.0, 1.0])) * (door / 2 - c)
    walls = _box(length / 2, 0.0, length / 2, height / 2)
    walls += [[xd, -height / 2, xd, yd - door / 2], [xd, yd + door / 2, xd, height / 2]]
    ys = (-height / 2 + 0.7, height / 2 - 0.7)
    path = [
        [0.6, rng.uniform(*ys)],
        [xd - rng.uniform(0.7, 1.2), yd + offset],
        [xd + rng.uniform(0.7, 1.2), yd + offset],
        [length - 0.6, rng.uniform(*ys)],
    ]
    return walls, path, c


def _lturn(rng: np.random.Generator, c: float) -> Layout:
    w1, w2 = rng.uniform(1.1, 1.7), rng.uniform(1.1, 1.7)
    x_in, y_end = rng.uniform(2.8, 4.0), w1 / 2 + rng.uniform(2.5, 3.2)
    h = w1 / 2
    walls = [
        [0.0, -h, x_in + w2, -h],
        [x_in + w2, -h, x_in + w2, y_end],
        [0.0, h, x_in, h],
        [x_in, h, x_in, y_end],
        [0.0, -h, 0.0, h],
        [x_in, y_end, x_in + w2, y_end],
    ]
    cut = [x_in + c / math.sqrt(2.0), h - c / math.sqrt(2.0)]
    path = [[0.6, rng.uniform(-0.2, 0.2)], cut, [x_in + w2 / 2, y_end - 0.6]]
    if rng.random() < 0.5:  # a right turn: mirror in y
        walls = [[x1, -y1, x2, -y2] for x1, y1, x2, y2 in walls]
        path = [[x, -y] for x, y in path]
    return walls, path, c


def _clutter(rng: np.random.Generator, c: float) -> Layout:
    length, height = rng.uniform(6.0, 7.5), rng.uniform(3.0, 4.5)
    walls = _box(length / 2, 0.0, length / 2, height / 2)
    ym = height / 2 - 0.8
    xs = np.sort(rng.uniform(1.8, length - 1.8, size=int(rng.integers(1, 3))))
    points = [[0.6, rng.uniform(-ym, ym)]]
    points += [[x, rng.uniform(-ym, ym)] for x in xs]
    points.append([length - 0.6, rng.uniform(-ym, ym)])
    path = np.array(points)
    s_cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path, axis=0).T))])
    for k in range(int(rng.integers(3, 7))):
        want = c if k == 0 else rng.uniform(c, c + 0.6)
        s = rng.uniform(1.2, s_cum[-1] - 1.2)
        i = int(np.searchsorted(s_cum, s, side="right") - 1)
        tangent = (path[i + 1] - path[i]) / (s_cum[i + 1] - s_cum[i])
        normal = float(rng.choice([-1.0, 1.0])) * np.array([-tangent[1], tangent[0]])
        base = path[i] + tangent * (s - s_cum[i])
        hx, hy, ang = rng.uniform(0.1, 0.35), rng.uniform(0.1, 0.35), rng.uniform(0, math.pi)
        shift = want + max(hx, hy)
        box: list[list[float]] = []
        for _ in range(4):  # move the box along the normal until its clearance is `want`
            cx, cy = base + normal * shift
            box = _box(float(cx), float(cy), hx, hy, ang)
            shift += want - path_clearance(path, np.asarray(box), 0.02)
        inside = all(abs(v[0] - length / 2) < length / 2 - 0.05 for v in box) and all(
            abs(v[1]) < height / 2 - 0.05 for v in box
        )
        ends = point_segment_distance(path[[0, -1]], np.asarray(box)).min()
        if inside and ends > 0.6 and path_clearance(path, np.asarray(box), 0.02) > _MIN_OK_M:
            walls += box
    return walls, path.tolist(), c


_LAYOUTS: dict[str, Callable[[np.random.Generator, float], Layout]] = {
    "corridor": _corridor,
    "doorway": _doorway,
    "lturn": _lturn,
    "clutter": _clutter,
    "posts": posts_layout,
    "furniture": furniture_layout,
    "mixed": mixed_layout,
}


def _moved(
    walls: FloatArray, path: FloatArray, rng: np.random.Generator
) -> tuple[FloatArray, FloatArray, float]:
    """A random rigid motion of walls and path; returns them and the rotation [rad]."""
    phi = rng.uniform(-math.pi, math.pi)
    rot = np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])
    shift = rng.uniform(-5.0, 5.0, size=2)
    w = np.hstack([walls[:, :2] @ rot.T + shift, walls[:, 2:] @ rot.T + shift])
    return w, path @ rot.T + shift, phi


def _finish(
    name: str, kind: str, seed: int, walls: FloatArray, path: FloatArray, design: float
) -> GeneratedWorld:
    heading = math.atan2(path[1, 1] - path[0, 1], path[1, 0] - path[0, 0])
    world = World(
        name=name,
        walls=walls,
        start=np.array([path[0, 0], path[0, 1], heading]),
        goal=path[-1].copy(),
        path=path,
        description=f"generated {kind}, seed {seed}, design clearance {design:.3f} m",
    )
    return GeneratedWorld(
        world=world,
        kind=kind,
        seed=seed,
        design_clearance_m=design,
        path_clearance_m=path_clearance(path, walls),
        path_length_m=_length(path),
    )


def generate_world(
    kind: str, seed: int, params: GeneratorParams | None = None, map_file: str | None = None
) -> GeneratedWorld:
    """The world of ``kind`` made from ``seed``; ``map`` needs ``map_file``.

    Raises
    ------
    ScenarioError
        For an unknown kind, or when no valid layout is found (which the ranges prevent).
    """
    params = params or GeneratorParams()
    if kind == "map":
        if map_file is None:
            raise ScenarioError("kind 'map' needs a .map file")
        return map_world(map_file, seed, params)
    if kind not in _LAYOUTS:
        raise ScenarioError(f"unknown world kind {kind!r}; known: {', '.join(KINDS)}, map")
    rng = np.random.default_rng(seed)
    for _ in range(_TRIES):
        design = float(rng.uniform(*params.clearance_m))
        walls_l, path_l, design = _LAYOUTS[kind](rng, design)
        walls, path = np.asarray(walls_l, dtype=float), np.asarray(path_l, dtype=float)
        if path_clearance(path, walls) > _MIN_OK_M:
            walls, path, _ = _moved(walls, path, rng)
            return _finish(f"{kind}-{seed}", kind, seed, walls, path, design)
    raise ScenarioError(f"no valid {kind} layout for seed {seed}")


@dataclass(frozen=True)
class _Grid:
    """Planning grid of a map: cell centres and their exact clearance from the walls."""

    walls: FloatArray
    origin: FloatArray  # (2,) centre of cell (0, 0) [m]
    shape: tuple[int, int]  # (nx, ny)
    centres: FloatArray  # (nx * ny, 2), index = ix * ny + iy
    clearance: FloatArray  # (nx * ny,) [m]


@functools.lru_cache(maxsize=8)
def _grid(map_file: str, cell: float) -> _Grid:
    walls = load_world(map_file).walls
    if walls.shape[0] == 0:
        raise ScenarioError(f"{map_file}: the map has no LINES")
    lo = np.minimum(walls[:, :2], walls[:, 2:]).min(axis=0)
    hi = np.maximum(walls[:, :2], walls[:, 2:]).max(axis=0)
    nx, ny = (int(v) for v in np.floor((hi - lo) / cell))
    gx, gy = np.meshgrid(lo[0] + cell * (np.arange(nx) + 0.5), lo[1] + cell * (np.arange(ny) + 0.5))
    centres = np.column_stack([gx.T.ravel(), gy.T.ravel()])
    clearance = np.concatenate(
        [point_segment_distance(c, walls).min(axis=1) for c in np.array_split(centres, 64)]
    )
    return _Grid(walls, lo + cell / 2, (nx, ny), centres, clearance)


def _graph(grid: _Grid, free: np.ndarray, cell: float) -> csr_matrix:
    """8-connected graph of the free cells, edge weights their lengths [m]."""
    nx, ny = grid.shape
    idx = np.arange(nx * ny).reshape(nx, ny)
    rows, cols, vals = [], [], []
    for dx, dy in ((1, 0), (0, 1), (1, 1), (1, -1)):
        a = idx[: nx - dx, max(0, -dy) : ny - max(0, dy)]  # cell (i, j)
        b = idx[dx:, max(0, dy) : ny - max(0, -dy)]  # cell (i + dx, j + dy)
        ok = free[a] & free[b]
        rows.append(a[ok])
        cols.append(b[ok])
        vals.append(np.full(int(ok.sum()), cell * math.hypot(dx, dy)))
    r, c, v = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
    n = nx * ny
    return csr_matrix(
        (np.concatenate([v, v]), (np.concatenate([r, c]), np.concatenate([c, r]))), (n, n)
    )


def _simplify(nodes: FloatArray, walls: FloatArray, least: float) -> FloatArray:
    """Greedy line-of-sight shortcuts of a grid path keeping ``least`` clearance [m]."""
    out, i = [nodes[0]], 0
    while i < nodes.shape[0] - 1:
        j = i + 1
        while j + 1 < nodes.shape[0] and path_clearance(nodes[[i, j + 1]], walls, 0.05) >= least:
            j += 1
        out.append(nodes[j])
        i = j
    return np.asarray(out)


def map_world(
    map_file: str | Path, seed: int, params: GeneratorParams | None = None
) -> GeneratedWorld:
    """A random start, goal and intended path in the free space of a MobileSim map.

    The walls are the map's ``LINES``. On a grid of ``map_cell_m`` cells, the cells farther
    than a drawn planning clearance c from every wall are free (c is at least 0.8 cell, so
    no 8-connected step can cross a wall); the start is a random cell with at least
    ``map_endpoint_clearance_m``, and a uniform-cost (Dijkstra) search from it, bounded by
    the longest allowed length, gives the shortest grid path to a random goal cell whose path
    length lies in ``map_path_length_m``. Shortest paths hug the walls at about c, so c plays
    the design clearance of the synthetic kinds. The grid path is shortened by greedy
    line-of-sight shortcuts that keep the clearance. Goals whose grid path is at least 15 %
    longer than the straight line (something stands between) are preferred when there are any.
    """
    params = params or GeneratorParams()
    cell = params.map_cell_m
    grid = _grid(str(map_file), cell)
    rng = np.random.default_rng(seed)
    ends = np.flatnonzero(grid.clearance >= params.map_endpoint_clearance_m)
    if ends.size == 0:
        raise ScenarioError(f"{map_file}: no free space for a start")
    lo_len, hi_len = params.map_path_length_m
    for _ in range(_TRIES):
        design = max(float(rng.uniform(*params.clearance_m)), 0.8 * cell)
        free = grid.clearance >= design
        start = int(rng.choice(ends))
        dist, pred = dijkstra(
            _graph(grid, free, cell), indices=start, return_predecessors=True, limit=hi_len
        )
        goals = ends[(dist[ends] >= lo_len) & (dist[ends] <= hi_len)]
        if goals.size == 0:
            continue
        # Prefer goals hidden behind something: a grid path 15 % longer than the beeline.
        beeline = np.hypot(*(grid.centres[goals] - grid.centres[start]).T)
        detour = goals[dist[goals] > 1.15 * beeline]
        goals = detour if detour.size else goals
        node = int(rng.choice(goals))
        chain = [node]
        while chain[-1] != start:
            chain.append(int(pred[chain[-1]]))
        nodes = grid.centres[np.asarray(chain[::-1])]
        path = _simplify(nodes, grid.walls, design - 0.5 * cell)
        if path_clearance(path, grid.walls) > _MIN_OK_M:
            name = f"{Path(map_file).stem}-{seed}"
            return _finish(name, "map", seed, grid.walls, path, design)
    raise ScenarioError(f"{map_file}: no start and goal found for seed {seed}")
