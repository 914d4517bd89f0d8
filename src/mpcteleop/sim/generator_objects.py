"""Layouts of the generator's object-filled kinds: ``posts``, ``furniture`` and ``mixed``.

Registered in the layouts of :mod:`mpcteleop.sim.generator` (the ``posts`` layout is in
:mod:`.generator_posts`, on the helpers here): each takes the generator and
the drawn design clearance c and returns the walls, the intended path and c; the generator
measures the achieved clearance and applies the random rigid motion. Every object is made of
closed polygons whose sides are walls (the sonar and the exact distance see segments only);
its *footprint* is the convex hull of its polygons, which the path never enters: a robot does
not drive under a table or a chair, and a gap between a chair and its table is no passage.

- ``posts``: a room of 7-8.5 m x 3.5-5 m filled with round posts (:func:`round_post`, radius
  U(0.03, 0.15) m) by Poisson-disc sampling, the free gap (surface to surface) between any two
  posts at least 0.45 m and between neighbouring posts (the relative neighbourhood graph: no
  third post nearer to both) at most 1.5 m; the path of 6-8 m bends by 20 deg or more and
  threads the field with posts on both sides along at least 80 % of its length. The walls of
  a room, not an open field: the field spans it wall to wall (0.45 m or more from the walls),
  so there is no way round the posts, and the far walls stay in the sonar's range as in a
  hall; the start and the goal are inside the field's clearing of 0.6 m.
- ``furniture``: a room of 5-8 m x 3.5-5 m with one or two tables (legs of half-size
  0.03-0.05 m at the corners of a 0.7-0.9 m x 1.1-1.6 m rectangle, with up to two chairs
  beside each), one to three chairs (legs of 0.015-0.025 m at a 0.4-0.45 m square) and one to
  three thin columns (radius 0.08-0.2 m); the path passes between the pieces.
- ``mixed``: a room split by a wall with a door (as ``doorway``: the path crosses the door at
  c from a jamb), with one or two boxes (as ``clutter``), two to four posts and one or two
  pieces of furniture.

Every object but the one the design clearance applies to keeps U(c, c + 0.6) from the path
(posts: c to c + 0.35); the free width across the path is at least 0.7 m (the robot's 0.5 m
and 0.1 m each side), so an assistance can always lead the robot along, however close the
path grazes one side.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import ConvexHull

from ..errors import ScenarioError
from ..geometry import FloatArray, point_segment_distance

BoolArray = NDArray[np.bool_]

__all__ = [
    "POST_GAP_M",
    "POST_SIDES",
    "furniture_layout",
    "mixed_layout",
    "round_post",
    "segments_distance",
]

POST_SIDES = 12
POST_GAP_M = (0.45, 1.5)  # free gap between neighbouring posts (surface to surface) [m]
_ROUND = 2.0 / (1.0 + math.cos(math.pi / POST_SIDES))  # circumradius / nominal radius
_PASS_M = 0.7  # least free width across the path: the robot's 0.5 m and 0.1 m each side
_END_M = 0.6  # the start and the goal are this far from every obstacle [m]
_SIDE_M = 1.5  # a post within this of the path (surface) counts as beside it [m]
_TRIES = 50

Layout = tuple[list[list[float]], list[list[float]], float]  # walls, path, design clearance


def round_post(cx: float, cy: float, radius_m: float, phase_rad: float = 0.0) -> FloatArray:
    """Vertices (12, 2) [m] of the regular 12-gon standing for a round post of ``radius_m``.

    The vertices lie at ``2 r / (1 + cos(pi / 12))``, so that the distance from the centre to
    the outline lies within 1.8 % of r (between the apothem and the circumradius): the sonar
    and the exact distance meet it as a round post within 2 %.
    """
    ang = phase_rad + 2.0 * math.pi * np.arange(POST_SIDES) / POST_SIDES
    big = radius_m * _ROUND
    return np.column_stack([cx + big * np.cos(ang), cy + big * np.sin(ang)])


def _rect(hx: float, hy: float, cx: float = 0.0, cy: float = 0.0) -> FloatArray:
    """Corners (4, 2), counter-clockwise, of an axis-aligned rectangle of half sizes hx, hy."""
    xs, ys = (cx - hx, cx + hx, cx + hx, cx - hx), (cy - hy, cy - hy, cy + hy, cy + hy)
    return np.column_stack([xs, ys]).astype(float)


def _rotated(poly: FloatArray, ang: float) -> FloatArray:
    c, s = math.cos(ang), math.sin(ang)
    return np.asarray(poly @ np.array([[c, s], [-s, c]]))


def _edges(polys: Sequence[FloatArray]) -> FloatArray:
    """The sides (M, 4) of closed polygons."""
    return np.concatenate([np.hstack([p, np.roll(p, -1, axis=0)]) for p in polys])


def _orient(o: FloatArray, u: FloatArray, v: FloatArray) -> FloatArray:
    cross = (u[..., 0] - o[..., 0]) * (v[..., 1] - o[..., 1])
    return np.sign(cross - (u[..., 1] - o[..., 1]) * (v[..., 0] - o[..., 0]))


def segments_distance(a: FloatArray, b: FloatArray) -> float:
    """Exact least distance [m] between two sets of segments (A, 4) and (B, 4); 0 if any cross."""
    p, q, r, s = a[:, None, :2], a[:, None, 2:], b[None, :, :2], b[None, :, 2:]
    if np.any((_orient(p, q, r) != _orient(p, q, s)) & (_orient(r, s, p) != _orient(r, s, q))):
        return 0.0
    ab = point_segment_distance(a.reshape(-1, 2), b).min()
    return float(min(ab, point_segment_distance(b.reshape(-1, 2), a).min()))


def _inside(poly: FloatArray, points: FloatArray) -> bool:
    """Whether any of ``points`` lies in the convex, counter-clockwise polygon ``poly``."""
    nxt = np.roll(poly, -1, axis=0)
    cross = (nxt[None, :, 0] - poly[None, :, 0]) * (points[:, None, 1] - poly[None, :, 1])
    cross -= (nxt[None, :, 1] - poly[None, :, 1]) * (points[:, None, 0] - poly[None, :, 0])
    return bool(np.any(np.all(cross >= 0.0, axis=1)))


@dataclass(frozen=True)
class _Piece:
    """An object: the polygons the sonar sees, their sides, and its footprint (their convex
    hull, counter-clockwise) with its sides."""

    parts: tuple[FloatArray, ...]
    edges: FloatArray
    hull: FloatArray
    hull_edges: FloatArray

    @classmethod
    def of(cls, parts: Sequence[FloatArray], ang: float = 0.0) -> _Piece:
        """The object of ``parts`` (about the origin), turned by ``ang`` [rad]."""
        turned = tuple(_rotated(p, ang) for p in parts)
        edges = _edges(turned)
        if len(turned) == 1:  # a post or a box is its own footprint
            return cls(turned, edges, turned[0], edges)
        pts = np.concatenate(turned)
        hull = pts[ConvexHull(pts).vertices]
        return cls(turned, edges, hull, _edges([hull]))

    def moved(self, dx: float, dy: float) -> _Piece:
        d, d2 = np.array([dx, dy]), np.array([dx, dy, dx, dy])
        parts = tuple(p + d for p in self.parts)
        return _Piece(parts, self.edges + d2, self.hull + d, self.hull_edges + d2)

    @property
    def extent(self) -> float:
        """Largest distance [m] of the footprint from the piece's origin."""
        return float(np.hypot(*self.hull.T).max())


@dataclass(frozen=True)
class _Route:
    """The intended path, a polyline (K, 2)."""

    points: FloatArray

    @property
    def segs(self) -> FloatArray:
        return np.hstack([self.points[:-1], self.points[1:]])

    @property
    def s_cum(self) -> FloatArray:
        return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(self.points, axis=0).T))])

    def frame(self, s: float) -> tuple[FloatArray, FloatArray]:
        """Point and left normal of the path at arc length ``s`` [m]."""
        base, normal = self.frames(np.array([s]))
        return base[0], normal[0]

    def frames(self, s: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Points (N, 2) and left normals (N, 2) of the path at arc lengths ``s`` (N,) [m]."""
        s_cum = self.s_cum
        i = np.minimum(np.searchsorted(s_cum, s, side="right") - 1, len(s_cum) - 2)
        t = (self.points[i + 1] - self.points[i]) / (s_cum[i + 1] - s_cum[i])[:, None]
        return self.points[i] + t * (s - s_cum[i])[:, None], np.column_stack([-t[:, 1], t[:, 0]])

    def distance_side(self, points: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Distance [m] of points (N, 2) from the path, and +1 for those left of it (by the
        nearest segment), -1 right."""
        segs = self.segs
        d = point_segment_distance(points, segs)
        i = d.argmin(axis=1)
        side = np.where(_orient(segs[i, :2], segs[i, 2:], points) >= 0.0, 1.0, -1.0)
        return d[np.arange(len(i)), i], side

    def clearance(self, edges: FloatArray) -> float:
        return segments_distance(self.segs, edges)

    def place(self, piece: _Piece, want: float, s: float, side: float) -> _Piece | None:
        """``piece`` beside the path at arc length ``s`` [m] on ``side`` (+1 left), moved along
        the normal until its clearance is ``want`` [m]; None when it cannot be (the path bends
        round it, or its footprint would come nearer than its parts)."""
        base, normal = self.frame(s)
        normal = normal * side
        shift, err, out = want + piece.extent, math.inf, piece
        for _ in range(10):  # the clearance grows about one for one with the shift
            out = piece.moved(*(base + normal * shift))
            err = want - self.clearance(out.edges)
            if abs(err) < 1e-9:
                break
            shift += err
        if abs(err) > 1e-6 or _inside(out.hull, self.points):
            return None
        if len(out.parts) > 1 and self.clearance(out.hull_edges) < want - 1e-6:
            return None
        return out


def _room(length: float, height: float) -> list[list[float]]:
    room: list[list[float]] = _edges([_rect(length / 2, height / 2, length / 2, 0.0)]).tolist()
    return room


def _bent_path(
    rng: np.random.Generator, length: float, ym: float, min_turn_rad: float
) -> _Route | None:
    """From x = 0.6 to length - 0.6 through one or two waypoints, |y| <= ym; None unless some
    vertex turns by ``min_turn_rad`` and every leg is 1 m or longer."""
    xs = np.sort(rng.uniform(2.0, length - 2.0, size=int(rng.integers(1, 3))))
    pts = [[0.6, rng.uniform(-ym, ym)], *[[x, rng.uniform(-ym, ym)] for x in xs]]
    path = np.array([*pts, [length - 0.6, rng.uniform(-ym, ym)]])
    d = np.diff(path, axis=0)
    turn = np.abs(np.angle(np.exp(1j * np.diff(np.arctan2(d[:, 1], d[:, 0])))))
    if np.hypot(*d.T).min() < 1.0 or turn.max() < min_turn_rad:
        return None
    return _Route(path)


# --- furniture ---------------------------------------------------------------------------


def _legs(rng: np.random.Generator, hx: float, hy: float, lo: float, hi: float) -> list[FloatArray]:
    h = float(rng.uniform(lo, hi))
    return [_rect(h, h, sx * hx, sy * hy) for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))]


def _table(rng: np.random.Generator) -> list[FloatArray]:
    """A table with up to two chairs beside its long sides (one footprint)."""
    w, long = float(rng.uniform(0.7, 0.9)), float(rng.uniform(1.1, 1.6))
    parts = _legs(rng, long / 2, w / 2, 0.03, 0.05)
    for side in (-1.0, 1.0)[: int(rng.integers(0, 3))]:
        chair = _chair(rng)
        dy = side * (w / 2 + float(rng.uniform(0.25, 0.4)))
        turn = float(rng.uniform(-0.3, 0.3))
        dx = float(rng.uniform(-long / 4, long / 4))
        parts += [_rotated(p, turn) + np.array([dx, dy]) for p in chair]
    return parts


def _chair(rng: np.random.Generator) -> list[FloatArray]:
    a = float(rng.uniform(0.4, 0.45)) / 2
    return _legs(rng, a, a, 0.015, 0.025)


def _column(rng: np.random.Generator) -> list[FloatArray]:
    return [round_post(0.0, 0.0, float(rng.uniform(0.08, 0.2)))]


def _post(rng: np.random.Generator) -> list[FloatArray]:
    return [round_post(0.0, 0.0, float(rng.uniform(0.03, 0.15)))]


def _box(rng: np.random.Generator) -> list[FloatArray]:
    return [_rect(float(rng.uniform(0.1, 0.35)), float(rng.uniform(0.1, 0.35)))]


Maker = Callable[[np.random.Generator], list[FloatArray]]


def _furnish(
    rng: np.random.Generator,
    route: _Route,
    makers: list[Maker],
    wants: list[float],
    fits: Callable[[_Piece], bool],
    exact: int | None,
) -> list[_Piece] | None:
    """Pieces made by ``makers`` (the largest first: they are the hardest to fit) placed
    beside the path (1 m or more from either end) at clearances ``wants``, each where
    ``fits`` says it may stand and 0.7 m or more from the others; None when the piece
    ``exact`` (the one at the design clearance) finds no place."""
    placed: list[_Piece] = []
    span = float(route.s_cum[-1])
    for k, (make, want) in enumerate(zip(makers, wants, strict=True)):
        for _ in range(30 if k == exact else 10):
            piece = _Piece.of(make(rng), float(rng.uniform(0, math.pi)))
            s, side = float(rng.uniform(1.0, span - 1.0)), float(rng.choice([-1.0, 1.0]))
            out = route.place(piece, want, s, side)
            if out is not None and fits(out) and all(_apart(out, q) for q in placed):
                placed.append(out)
                break
        else:
            if k == exact:
                return None
    return placed


def _apart(a: _Piece, b: _Piece, gap: float = _PASS_M) -> bool:
    return (
        segments_distance(a.hull_edges, b.hull_edges) >= gap
        and not _inside(a.hull, b.hull)
        and not _inside(b.hull, a.hull)
    )


def _in_room(p: _Piece, length: float, height: float, margin: float, ends: FloatArray) -> bool:
    h = p.hull
    inside = (h[:, 0] >= margin).all() and (h[:, 0] <= length - margin).all()
    inside = inside and (np.abs(h[:, 1]) <= height / 2 - margin).all()
    clear = point_segment_distance(ends, p.hull_edges).min() >= _END_M and not _inside(h, ends)
    return bool(inside and clear)


def furniture_layout(rng: np.random.Generator, c: float) -> Layout:
    """A room with tables, chairs and thin columns, the path passing between them."""
    for _ in range(_TRIES):
        length, height = rng.uniform(5.0, 8.0), rng.uniform(3.5, 5.0)
        route = _bent_path(rng, length, height / 2 - 0.8, 0.0)
        if route is None:
            continue
        makers: list[Maker] = [_table] * int(rng.integers(1, 3))
        makers += [_chair] * int(rng.integers(1, 4)) + [_column] * int(rng.integers(1, 4))
        exact = int(rng.integers(len(makers)))  # the piece at the design clearance
        wants = [float(rng.uniform(c, c + 0.6)) for _ in makers]
        wants[exact] = c
        fits = functools.partial(
            _in_room, length=length, height=height, margin=0.1, ends=route.points[[0, -1]]
        )
        placed = _furnish(rng, route, makers, wants, fits, exact)
        if placed is not None:
            walls = _room(length, height) + _edges([q for p in placed for q in p.parts]).tolist()
            return walls, route.points.tolist(), c
    raise ScenarioError("no furniture layout found")


def mixed_layout(rng: np.random.Generator, c: float) -> Layout:
    """A room split by a wall with a door, with boxes, posts and furniture beside the path."""
    length, height = rng.uniform(6.0, 8.0), rng.uniform(3.5, 5.0)
    xd, door = rng.uniform(2.8, length - 2.8), rng.uniform(0.8, 1.2)
    yd = rng.uniform(-height / 2 + door / 2 + 0.4, height / 2 - door / 2 - 0.4)
    c = min(c, door / 2)  # the jamb is the nearest obstacle, at c
    offset = float(rng.choice([-1.0, 1.0])) * (door / 2 - c)
    wall = [[xd, -height / 2, xd, yd - door / 2], [xd, yd + door / 2, xd, height / 2]]
    ys = (-height / 2 + 0.8, height / 2 - 0.8)
    route = _Route(
        np.array(
            [
                [0.6, rng.uniform(*ys)],
                [xd - rng.uniform(0.7, 1.2), yd + offset],
                [xd + rng.uniform(0.7, 1.2), yd + offset],
                [length - 0.6, rng.uniform(*ys)],
            ]
        )
    )
    ends, split = route.points[[0, -1]], np.asarray(wall)

    def fits(p: _Piece) -> bool:
        return _in_room(p, length, height, 0.1, ends) and (
            segments_distance(p.hull_edges, split) >= _PASS_M
        )

    makers: list[Maker] = [_table if rng.random() < 0.5 else _chair for _ in range(2)]
    makers = makers[: int(rng.integers(1, 3))] + [_box] * int(rng.integers(1, 3))
    makers += [_post] * int(rng.integers(2, 5))
    wants = [float(rng.uniform(c, c + 0.6)) for _ in makers]
    # The door's jamb holds the design clearance, so no piece is required.
    placed = _furnish(rng, route, makers, wants, fits, None) or []
    walls = _room(length, height) + wall + _edges([q for p in placed for q in p.parts]).tolist()
    return walls, route.points.tolist(), c
