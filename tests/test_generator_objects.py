"""The generator's object-filled kinds (posts, furniture, mixed), read back from their walls.

Posts, legs and footprints are recovered from the wall segments alone (what the robot meets),
with distances computed here independently of :mod:`mpcteleop.sim.generator_objects`.
"""

from __future__ import annotations

import hashlib
import itertools
import math

import numpy as np
import pytest

from mpcteleop.cli import bench as cli_bench
from mpcteleop.geometry import point_segment_distance
from mpcteleop.sim.generator import (
    KINDS,
    SPLIT_OFFSETS,
    GeneratedWorld,
    GeneratorParams,
    generate_world,
)

NEW = ("posts", "furniture", "mixed")

# Walls, path and start of seeds 0-4 and 1000000-1000004 of each kind, recorded before the
# new kinds joined: the existing worlds stay bit for bit the same.
OLD_HASHES = {
    "corridor": "28e63c8ef9b7c1159e79c15282f5b329a594a9d813c1b291f20752bf2fd27713",
    "doorway": "273acf8b63a3bb40f5e992dde724f2a0514b6094bfa55cd39af535eed3447973",
    "lturn": "522d2f58535320f78c0de7d726f304f2b5ca0d718f1e825fb7e025655d27711f",
    "clutter": "bc3c5f412b138a6662f1bd3c9691c937e6f73be81864e535ec43a67c4eee4454",
}


def _bytes(a: np.ndarray | None) -> bytes:
    assert a is not None
    return np.ascontiguousarray(a, dtype="<f8").tobytes()


@pytest.mark.parametrize("kind", sorted(OLD_HASHES))
def test_existing_kinds_unchanged(kind: str) -> None:
    h = hashlib.sha256()
    for s in range(5):
        w = generate_world(kind, s).world
        h.update(_bytes(w.walls) + _bytes(w.path) + _bytes(w.start))
    for s in range(1_000_000, 1_000_005):
        w = generate_world(kind, s).world
        h.update(_bytes(w.walls) + _bytes(w.path))
    assert h.hexdigest() == OLD_HASHES[kind]


def _seg_dist(a: np.ndarray, b: np.ndarray) -> float:
    """Exact distance between two segment sets (end points to segments, 0 where they cross)."""
    if _crosses(a, b):
        return 0.0
    ends = point_segment_distance(a.reshape(-1, 2), b).min()
    return float(min(ends, point_segment_distance(b.reshape(-1, 2), a).min()))


def _crosses(a: np.ndarray, b: np.ndarray) -> bool:
    def orient(p: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
        z = (q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1])
        return np.asarray(np.sign(z - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0])))

    p, q, r, s = a[:, None, :2], a[:, None, 2:], b[None, :, :2], b[None, :, 2:]
    return bool(np.any((orient(p, q, r) != orient(p, q, s)) & (orient(r, s, p) != orient(r, s, q))))


def _polygons(walls: np.ndarray, sides: int, max_side_m: float) -> list[np.ndarray]:
    """Closed chains of ``sides`` consecutive walls of equal length below ``max_side_m``."""
    out, i = [], 0
    while i + sides <= walls.shape[0]:
        w = walls[i : i + sides]
        closed = np.allclose(w[:, 2:], np.roll(w[:, :2], -1, axis=0), atol=1e-9)
        length = np.hypot(w[:, 2] - w[:, 0], w[:, 3] - w[:, 1])
        if closed and np.ptp(length) < 1e-9 and length[0] < max_side_m:
            out.append(w[:, :2])
            i += sides
        else:
            i += 1
    return out


def _gaps(polys: list[np.ndarray]) -> np.ndarray:
    n = len(polys)
    g = np.full((n, n), np.inf)
    for i in range(n):
        ei = np.hstack([polys[i], np.roll(polys[i], -1, axis=0)])
        for j in range(i + 1, n):
            ej = np.hstack([polys[j], np.roll(polys[j], -1, axis=0)])
            g[i, j] = g[j, i] = _seg_dist(ei, ej)
    return g


def _path_segs(g: GeneratedWorld) -> np.ndarray:
    p = g.world.path
    assert p is not None
    return np.hstack([p[:-1], p[1:]])


@pytest.mark.parametrize("kind", NEW)
def test_design_clearance_and_clear_ends(kind: str) -> None:
    for seed in range(12):
        g = generate_world(kind, seed)
        w = g.world
        assert w.path is not None
        # The nearest obstacle is at the design clearance, exactly (not sampled).
        assert _seg_dist(_path_segs(g), w.walls) == pytest.approx(g.design_clearance_m, abs=1e-5)
        lo, hi = GeneratorParams().clearance_m
        assert lo <= g.design_clearance_m <= hi
        # The start and the goal lie in free space, 0.6 m or more from every obstacle.
        assert point_segment_distance(w.path[[0, -1]], w.walls).min() >= 0.6 - 1e-9
        assert 4.0 <= g.path_length_m <= 8.5


def test_posts_are_round_and_their_gaps_in_range() -> None:
    for seed in range(8):
        g = generate_world("posts", seed)
        posts = _polygons(g.world.walls, 12, 0.1)
        assert len(posts) >= 15 and len(posts) * 12 + 4 == g.world.walls.shape[0]
        for p in posts:
            d = p - p.mean(axis=0)
            big = np.hypot(*d.T)
            assert np.ptp(big) < 1e-9  # a regular 12-gon
            apothem = big[0] * math.cos(math.pi / 12)
            r = (big[0] + apothem) / 2  # the round post it stands for
            assert 0.03 - 1e-9 <= r <= 0.15 + 1e-9
            assert big[0] / r < 1.02 and apothem / r > 0.98
        gaps = _gaps(posts)
        assert gaps.min() >= 0.45 - 1e-9
        # Neighbours: no third post nearer to both (the relative neighbourhood graph).
        n = len(posts)
        for i in range(n):
            for j in range(i + 1, n):
                third = np.maximum(gaps[i], gaps[j]) < gaps[i, j]
                if not third.any():
                    assert gaps[i, j] <= 1.5 + 1e-9, (seed, i, j, gaps[i, j])


def _neighbour_joins(posts: list[np.ndarray]) -> np.ndarray:
    gaps = _gaps(posts)
    c = np.array([p.mean(axis=0) for p in posts])
    joins = []
    for i in range(len(posts)):
        for j in range(i + 1, len(posts)):
            if not (np.maximum(gaps[i], gaps[j]) < gaps[i, j]).any():
                joins.append([*c[i], *c[j]])
    return np.array(joins)


def test_posts_stand_on_both_sides_and_the_path_threads_them() -> None:
    for seed in range(8):
        g = generate_world("posts", seed)
        path = g.world.path
        assert path is not None
        posts = _polygons(g.world.walls, 12, 0.1)
        centres = np.array([p.mean(axis=0) for p in posts])
        both = []
        for a, b in itertools.pairwise(path):
            t = (b - a) / np.hypot(*(b - a))
            for u in np.arange(0.0, np.hypot(*(b - a)), 0.05):
                x = a + u * t
                near = np.array([np.hypot(*(p - x).T).min() <= 1.5 for p in posts])
                left = (t[0] * (centres[:, 1] - x[1]) - t[1] * (centres[:, 0] - x[0])) > 0
                both.append((near & left).any() and (near & ~left).any())
        assert np.mean(both) >= 0.8
        # It passes between neighbouring posts (crosses their join) once per 1.5 m or more.
        joins = _neighbour_joins(posts)
        crossed = sum(_crosses(_path_segs(g), j[None]) for j in joins)
        assert crossed >= g.path_length_m / 1.5
        # The path bends by 20 deg or more somewhere (in the moved world too).
        h = np.arctan2(*np.diff(path, axis=0).T[::-1])
        assert np.abs(np.angle(np.exp(1j * np.diff(h)))).max() >= math.radians(20) - 1e-9


def _footprints(walls: np.ndarray) -> list[tuple[str, np.ndarray]]:
    """Tables and chairs: consecutive groups of four square legs; their footprints."""
    legs = _polygons(walls, 4, 0.101)
    out = []
    for k in range(0, len(legs) - 3, 4):
        group = legs[k : k + 4]
        c = np.array([g.mean(axis=0) for g in group])
        sides = np.hypot(*np.diff(np.vstack([c, c[:1]]), axis=0).T)
        short, long = sorted(sides[:2])
        assert np.allclose(sides[:2], sides[2:], atol=1e-9)  # a rectangle of legs
        half = np.hypot(*(group[0][1] - group[0][0])) / 2
        if 0.7 - 1e-9 <= short <= 0.9 + 1e-9 and 1.1 - 1e-9 <= long <= 1.6 + 1e-9:
            assert 0.03 - 1e-9 <= half <= 0.05 + 1e-9
            out.append(("table", np.vstack(group)))
        else:
            assert 0.4 - 1e-9 <= short <= long <= 0.45 + 1e-9
            assert 0.015 - 1e-9 <= half <= 0.025 + 1e-9
            out.append(("chair", np.vstack(group)))
    return out


def _hull(points: np.ndarray) -> np.ndarray:
    from scipy.spatial import ConvexHull

    return points[ConvexHull(points).vertices]


@pytest.mark.parametrize("kind", ["furniture", "mixed"])
def test_path_never_passes_under_a_table_or_a_chair(kind: str) -> None:
    seen = {"table": 0, "chair": 0}
    for seed in range(15):
        g = generate_world(kind, seed)
        path = g.world.path
        assert path is not None
        for what, legs in _footprints(g.world.walls):
            seen[what] += 1
            hull = _hull(legs)
            edges = np.hstack([hull, np.roll(hull, -1, axis=0)])
            # Outside the footprint and at least the design clearance from it.
            assert _seg_dist(_path_segs(g), edges) >= g.design_clearance_m - 1e-6
            nxt = np.roll(hull, -1, axis=0)
            for x in path:
                z = (nxt[:, 0] - hull[:, 0]) * (x[1] - hull[:, 1])
                z -= (nxt[:, 1] - hull[:, 1]) * (x[0] - hull[:, 0])
                assert not (z >= 0).all()
    assert seen["table"] >= 5 and seen["chair"] >= 5


@pytest.mark.parametrize("split", sorted(SPLIT_OFFSETS))
@pytest.mark.parametrize("kind", NEW)
def test_generates_for_40_seeds_of_each_split(kind: str, split: str) -> None:
    """Every seed gives a world (none runs out of tries), its route clear of every wall.
    40 seeds a split keep this quick (a posts world takes about 65 ms to draw)."""
    for seed in range(SPLIT_OFFSETS[split], SPLIT_OFFSETS[split] + 40):
        g = generate_world(kind, seed)
        assert g.path_clearance_m > 0.03


def test_the_sweep_draws_the_new_kinds_by_default() -> None:
    assert set(NEW) <= set(KINDS)
    import argparse

    sub = argparse.ArgumentParser().add_subparsers()
    parser = cli_bench.add_bench_closed_loop_parser(sub)
    assert parser.parse_args(["--runs", "1"]).kinds == (*KINDS, "map")
