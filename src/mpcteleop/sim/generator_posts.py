"""The ``posts`` layout of the generator: a room of round posts threaded by a bending path.

See :mod:`.generator_objects` for the kind's promises; the field is checked against them
(:func:`post_gaps`, :func:`neighbours`, :func:`beside_share`, :func:`threaded`) and drawn
again until it keeps them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..errors import ScenarioError
from ..geometry import FloatArray, point_segment_distance
from .generator_objects import (
    _END_M,
    _PASS_M,
    _ROUND,
    _SIDE_M,
    _TRIES,
    POST_GAP_M,
    BoolArray,
    Layout,
    _bent_path,
    _edges,
    _orient,
    _Piece,
    _room,
    _Route,
    round_post,
)

__all__ = ["beside_share", "neighbours", "post_gaps", "posts_layout", "threaded"]


def post_gaps(posts: Sequence[FloatArray]) -> FloatArray:
    """Free gaps (N, N) [m] between polygons, exact (inf on the diagonal)."""
    n = len(posts)
    verts = np.concatenate(posts)
    sizes = [len(p) for p in posts]
    owner = np.repeat(np.arange(n), sizes)
    d = point_segment_distance(verts, _edges(posts))  # vertex of one to side of another
    gaps = np.full((n, n), np.inf)
    np.minimum.at(gaps, (owner[:, None], owner[None, :]), d)
    gaps = np.minimum(gaps, gaps.T)
    np.fill_diagonal(gaps, np.inf)
    return np.asarray(gaps)


def neighbours(gaps: FloatArray) -> BoolArray:
    """The relative neighbourhood graph (N, N) bool of free gaps: i and j are neighbours
    unless a third post is nearer to both than they are to each other."""
    nearer = np.maximum(gaps[:, None, :], gaps[None, :, :]) < gaps[:, :, None]
    out = np.asarray(~nearer.any(axis=2))
    np.fill_diagonal(out, False)
    return out


def _posts_try(rng: np.random.Generator, c: float) -> Layout | None:
    length, height = rng.uniform(7.0, 8.5), rng.uniform(3.5, 5.0)
    route = _bent_path(rng, length, height / 2 - 1.2, math.radians(20.0))
    if route is None:
        return None
    # The clearing of the path: c on its near side, at least 0.7 m across it in all.
    near = float(rng.choice([-1.0, 1.0]))
    side_c = {near: c, -near: max(c, _PASS_M - c) + float(rng.uniform(0.0, 0.25))}
    hard = float(rng.uniform(0.45, 0.6))  # the field's least gap between posts [m]
    ends = route.points[[0, -1]]
    centres: list[FloatArray] = []
    radii: list[float] = []  # circumradii [m]
    polys: list[FloatArray] = []

    def free(p: FloatArray, big: float, gap: float) -> bool:
        if not (0.45 + big <= p[0] <= length - 0.45 - big and abs(p[1]) <= height / 2 - 0.45 - big):
            return False
        if np.hypot(*(ends - p).T).min() < _END_M + big:
            return False
        return not centres or bool(
            (np.hypot(*(np.asarray(centres) - p).T) >= gap + big + np.asarray(radii)).all()
        )

    def add(poly: FloatArray, big: float) -> None:
        polys.append(poly)
        centres.append(poly.mean(axis=0))
        radii.append(big)

    # The post at exactly c, then posts lining both sides of the path.
    r = float(rng.uniform(0.03, 0.15))
    piece = _Piece.of([round_post(0.0, 0.0, r, float(rng.uniform(0, math.pi)))])
    placed = route.place(piece, c, float(rng.uniform(1.5, route.s_cum[-1] - 1.5)), near)
    if placed is None or not free(placed.parts[0].mean(axis=0), r * _ROUND, 0.45):
        return None
    add(placed.parts[0], r * _ROUND)
    for side in (near, -near):
        s = float(rng.uniform(0.3, 0.9))
        while s < route.s_cum[-1] - 0.3:
            r = float(rng.uniform(0.03, 0.15))
            want = side_c[side] + float(rng.uniform(0.0, 0.1))
            piece = _Piece.of([round_post(0.0, 0.0, r, float(rng.uniform(0, math.pi)))])
            placed = route.place(piece, want, s, side)
            if placed is not None and free(placed.parts[0].mean(axis=0), r * _ROUND, 0.45):
                add(placed.parts[0], r * _ROUND)
            s += float(rng.uniform(0.75, 1.25))
    # Fill the room by Poisson-disc sampling (Bridson) from the lining outwards: 15
    # candidates about an active post, the first that fits is kept, else it retires.
    active = list(range(len(centres)))
    while active:
        j = int(rng.integers(len(active)))
        i = active[j]
        rs = rng.uniform(0.03, 0.15, size=15)
        bigs = rs * _ROUND
        rho = (hard + radii[i] + bigs) * rng.uniform(1.0, 1.6, size=15)
        ang = rng.uniform(0.0, 2.0 * math.pi, size=15)
        ps = centres[i] + rho[:, None] * np.column_stack([np.cos(ang), np.sin(ang)])
        ok = (ps[:, 0] >= 0.45 + bigs) & (ps[:, 0] <= length - 0.45 - bigs)
        ok &= np.abs(ps[:, 1]) <= height / 2 - 0.45 - bigs
        to_ends = np.hypot(*(ps[:, None] - ends[None]).transpose(2, 0, 1)).min(axis=1)
        ok &= to_ends >= _END_M + bigs
        dc = np.hypot(*(ps[:, None] - np.asarray(centres)[None]).transpose(2, 0, 1))
        ok &= (dc >= hard + bigs[:, None] + np.asarray(radii)[None]).all(axis=1)
        dist, sides = route.distance_side(ps)
        ok &= dist - bigs >= np.where(sides > 0, side_c[1.0], side_c[-1.0]) + 1e-3
        if not ok.any():
            active.pop(j)
            continue
        k = int(np.argmax(ok))
        x, y = float(ps[k, 0]), float(ps[k, 1])
        add(round_post(x, y, float(rs[k]), float(ang[k])), float(bigs[k]))
        active.append(len(centres) - 1)
    if not _posts_ok(route, polys):
        return None
    return _room(length, height) + _edges(polys).tolist(), route.points.tolist(), c


def _posts_ok(route: _Route, polys: list[FloatArray]) -> bool:
    """The field's promises: gaps in :data:`POST_GAP_M`, posts on both sides along 80 % of
    the path, and the path crossing a pair of neighbours every 1.5 m."""
    gaps = post_gaps(polys)
    nb = neighbours(gaps)
    if gaps.min() < POST_GAP_M[0] or gaps[nb].max() > POST_GAP_M[1]:
        return False
    return beside_share(route.points, polys) >= 0.8 and (
        threaded(route.points, polys, nb) >= route.s_cum[-1] / 1.5
    )


def beside_share(path: FloatArray, polys: Sequence[FloatArray]) -> float:
    """Share of the path's length with a post within 1.5 m (surface) on either side."""
    route = _Route(path)
    p, n = route.frames(np.arange(0.025, route.s_cum[-1], 0.05))
    verts = np.concatenate(polys)
    centre = np.repeat(np.asarray([q.mean(axis=0) for q in polys]), [len(q) for q in polys], 0)
    near = np.hypot(*(verts[None] - p[:, None]).transpose(2, 0, 1)) <= _SIDE_M
    left = np.einsum("kj,kij->ki", n, centre[None] - p[:, None]) > 0.0
    return float(np.mean((near & left).any(axis=1) & (near & ~left).any(axis=1)))


def threaded(path: FloatArray, polys: Sequence[FloatArray], nb: BoolArray) -> int:
    """How many pairs of neighbouring posts the path passes between (crosses their join)."""
    centres = np.asarray([q.mean(axis=0) for q in polys])
    i, j = np.nonzero(np.triu(nb))
    joins = np.hstack([centres[i], centres[j]])
    segs = np.hstack([path[:-1], path[1:]])
    p, q, r, s = segs[:, None, :2], segs[:, None, 2:], joins[None, :, :2], joins[None, :, 2:]
    cross = (_orient(p, q, r) != _orient(p, q, s)) & (_orient(r, s, p) != _orient(r, s, q))
    return int(cross.any(axis=0).sum())


def posts_layout(rng: np.random.Generator, c: float) -> Layout:
    """A field of round posts threaded by a bending path (module notes)."""
    for _ in range(_TRIES):
        out = _posts_try(rng, c)
        if out is not None:
            return out
    raise ScenarioError("no posts layout found")
