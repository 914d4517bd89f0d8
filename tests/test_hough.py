"""The incremental Hough segment extractor of Table 5.3 with the end points of Table 5.2.

The main check runs a literal, dictionary-based transcription of Table 5.3 (line 31 takes
the maximum over every cell, as printed) and requires the compiled extractor to give the
same stack. The others are properties: a known wall comes back, LThr keeps an office door
open, rotations by multiples of Res_theta about the origin are exact symmetries of the grid,
line 1 discards, and the accumulator stays bounded.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from mpcteleop.errors import ConfigError
from mpcteleop.geometry import point_segment_distance
from mpcteleop.mapping.hough import HoughMapper, table52_end_points
from mpcteleop.mapping.split_merge import split_and_merge
from mpcteleop.params import MapperParams
from mpcteleop.report.segment_quality import evaluate_against_walls


def reference_table53(points: np.ndarray, p: MapperParams, clear_explained: bool) -> np.ndarray:
    """Table 5.3 line by line (E11, E12), with the extractor's documented tie-breaks."""
    n_theta = round(180.0 / p.res_theta_deg)
    cos_t = np.cos(np.arange(n_theta) * (math.pi / n_theta))
    sin_t = np.sin(np.arange(n_theta) * (math.pi / n_theta))
    inv = 1.0 / p.res_rho_m
    cells: dict[int, dict[str, Any]] = {}
    stack: list[list[float]] = []

    def dist(q: np.ndarray, seg: list[float]) -> float:
        return float(point_segment_distance(q[None, :], np.array([seg]))[0, 0])

    def keys_of(q: np.ndarray) -> list[int]:
        rho = q[0] * cos_t + q[1] * sin_t
        return [math.floor(rho[t] * inv + 0.5) * n_theta + t for t in range(n_theta)]

    for q in points:
        if not np.all(np.isfinite(q)):
            continue
        if any(dist(q, s) <= p.membership_tol_m for s in stack):  # line 1
            continue
        for key in keys_of(q):  # lines 3-5
            c = cells.setdefault(key, {"acc": 0})
            if c["acc"] == 0:  # lines 6-9
                c.update(acc=1, LE=q, P1=q, RE=q)
            elif c["acc"] == 1:  # lines 10-17
                if np.linalg.norm(q - c["LE"]) < p.l_thr_m:
                    d = q - c["P1"]
                    c.update(acc=2, RE=q, P2=q, Rd=float(d @ d), Ld=0.0)
            elif dist(q, [*c["LE"], *c["RE"]]) < p.l_thr_m:  # lines 18-20
                c["acc"] += 1
                prod = float((q - c["P1"]) @ (c["P2"] - c["P1"]))  # line 21
                if prod > c["Rd"]:
                    c.update(Rd=prod, RE=q)
                elif prod < c["Ld"]:
                    c.update(Ld=prod, LE=q)
        n_max = max(c["acc"] for c in cells.values())  # line 31
        if n_max < p.n_thr:
            continue

        def rank(key: int) -> tuple[float, float, int]:
            c = cells[key]
            d = c["RE"] - c["LE"]
            th = math.pi * (key % n_theta) / n_theta
            return (-float(d @ d), abs(d[0] * math.cos(th) + d[1] * math.sin(th)), key)

        best = min((k for k, c in cells.items() if c["acc"] == n_max), key=rank)
        seg = [*cells[best]["LE"], *cells[best]["RE"]]
        stack.append(seg)  # line 34
        cells[best]["acc"] = 0  # line 35
        if clear_explained:
            b = cells[best]
            for src in (b["P1"], b["P2"], b["LE"], b["RE"]):
                for key in keys_of(src):
                    other = cells.get(key)
                    if other is None or other["acc"] == 0:
                        continue
                    ok = dist(other["LE"], seg) <= p.membership_tol_m
                    if ok and (other["acc"] < 2 or dist(other["RE"], seg) <= p.membership_tol_m):
                        other["acc"] = 0
    out: np.ndarray = np.array(stack, dtype=float).reshape(-1, 4)
    return out


def wall_points(a: np.ndarray, b: np.ndarray, spacing: float, rng: np.random.Generator,
                noise: float = 0.0) -> np.ndarray:  # fmt: skip
    n = max(2, round(float(np.linalg.norm(b - a)) / spacing) + 1)
    t = np.linspace(0.0, 1.0, n)[:, None]
    out: np.ndarray = a + t * (b - a) + noise * rng.standard_normal((n, 2))
    return out


def scene(rng: np.random.Generator, noise: float = 0.005) -> tuple[np.ndarray, np.ndarray]:
    """Three random walls seen in an interleaved order, with some clutter: (points, walls)."""
    walls = []
    chunks = []
    for _ in range(3):
        a = rng.uniform(-4, 4, 2)
        ang = rng.uniform(0, math.pi)
        b = a + rng.uniform(1.0, 2.5) * np.array([math.cos(ang), math.sin(ang)])
        walls.append([*a, *b])
        chunks.append(wall_points(a, b, 0.04, rng, noise))
    order = np.concatenate([np.column_stack((np.full(len(c), i), np.arange(len(c))))
                            for i, c in enumerate(chunks)])  # fmt: skip
    order = order[np.argsort(order[:, 1] + rng.uniform(0, 3, len(order)), kind="stable")]
    pts = np.array([chunks[i][j] for i, j in order])
    clutter = rng.uniform(-4, 4, (20, 2))
    pts = np.insert(pts, rng.integers(0, len(pts), 20), clutter, axis=0)
    return pts, np.array(walls)


@pytest.mark.parametrize("clear_explained", [False, True])
def test_same_stack_as_literal_table53(clear_explained: bool) -> None:
    rng = np.random.default_rng(7)
    pts, _ = scene(rng)
    p = MapperParams()
    mapper = HoughMapper(p, clear_explained=clear_explained)
    half = len(pts) // 2
    mapper.add_points(pts[:half])  # the result must not depend on how the stream is cut
    for q in pts[half:]:
        mapper.add_point(q)
    ref = reference_table53(pts, p, clear_explained)
    assert ref.shape[0] > 5
    np.testing.assert_allclose(mapper.segments(), ref, atol=0, rtol=0)


def test_known_wall_gives_rho_theta_and_end_points() -> None:
    p = MapperParams()
    theta0, rho0 = math.radians(50.0), 33 * p.res_rho_m  # a sample angle, a bin centre
    n = np.array([math.cos(theta0), math.sin(theta0)])
    foot, along = rho0 * n, np.array([-n[1], n[0]])
    s = np.linspace(-0.2, 0.25, p.n_thr)  # NThr points over 0.45 m < LThr
    rng = np.random.default_rng(3)
    pts = (foot + s[:, None] * along)[rng.permutation(p.n_thr)]
    mapper = HoughMapper(p)
    pushed = [mapper.add_point(q) for q in pts]
    assert pushed == [False] * (p.n_thr - 1) + [True]
    theta, rho = mapper.segment_lines()[0]
    assert abs(theta - theta0) <= math.radians(p.res_theta_deg) / 2
    assert abs(rho - rho0) <= p.res_rho_m / 2
    le, re = table52_end_points(pts)
    np.testing.assert_array_equal(mapper.segments()[0], np.concatenate((le, re)))
    ends = {tuple(foot + s[0] * along), tuple(foot + s[-1] * along)}  # the extreme points
    assert {tuple(le), tuple(re)} == ends


def test_noisy_wall_cells_within_a_bin() -> None:
    p = MapperParams()
    rng = np.random.default_rng(4)
    a, b = np.array([1.0, -1.0]), np.array([2.2, 1.8])
    pts = wall_points(a, b, 0.1, rng, noise=0.005)  # sonar-like spacing
    mapper = HoughMapper(p)
    mapper.add_points(pts)
    d = b - a
    theta0 = math.atan2(d[1], d[0]) + math.pi / 2
    rho0 = a @ np.array([math.cos(theta0), math.sin(theta0)])
    assert mapper.n_segments >= 2
    for theta, rho in mapper.segment_lines():
        assert abs(theta - theta0) <= math.radians(p.res_theta_deg) + 1e-12
        assert abs(rho - rho0) <= 1.5 * p.res_rho_m


@pytest.mark.parametrize("order", ["sequential", "interleaved"])
def test_office_door_wider_than_lthr_stays_open(order: str) -> None:
    p = MapperParams()
    rng = np.random.default_rng(5)

    def run(gap: float) -> np.ndarray:
        w1 = wall_points(np.array([0.0, 1.0]), np.array([2.0, 1.0]), 0.05, rng, 0.003)
        w2 = wall_points(np.array([2.0 + gap, 1.0]), np.array([4.0 + gap, 1.0]), 0.05, rng, 0.003)
        if order == "sequential":
            pts = np.concatenate((w1, w2))
        else:
            pts = np.empty((len(w1) + len(w2), 2))
            pts[0::2], pts[1::2] = w1, w2
        mapper = HoughMapper(p)
        mapper.add_points(pts)
        s = mapper.segments()
        xs = np.sort(s[:, [0, 2]], axis=1)
        return (xs[:, 0] < 2.0 + 0.05) & (xs[:, 1] > 2.0 + gap - 0.05)  # spans the door

    assert not run(1.0).any()  # door 1.0 m > LThr = 0.6 m: two walls
    if order == "sequential":
        assert run(0.3).any()  # door 0.3 m < LThr: the extractor does bridge it


def test_rotation_by_grid_angle_is_exact_symmetry() -> None:
    rng = np.random.default_rng(11)
    pts, _ = scene(rng)
    p = MapperParams()
    a = 3 * math.radians(p.res_theta_deg)  # the theta grid maps onto itself
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    base, turned = HoughMapper(p), HoughMapper(p)
    base.add_points(pts)
    turned.add_points(pts @ rot.T)
    s0 = base.segments()
    expected = np.column_stack((s0[:, :2] @ rot.T, s0[:, 2:] @ rot.T))
    np.testing.assert_allclose(turned.segments(), expected, atol=1e-9)


def test_rigid_motion_equivariant_up_to_grid() -> None:
    """Any rotation and translation: the same walls are found and covered alike.

    The grid does not move with the points, so cells collect other subsets and segment
    ends shift along the walls by up to NThr point spacings; what must not change is that
    every segment lies on a wall (precision) and how much of the walls is covered (recall,
    within 0.1).
    """
    rng = np.random.default_rng(12)
    pts, walls = scene(rng, noise=0.0)
    a, shift = 0.7, np.array([1.3, -2.1])
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    moved_walls = np.column_stack((walls[:, :2] @ rot.T + shift, walls[:, 2:] @ rot.T + shift))
    q = []
    for pp, ww in ((pts, walls), (pts @ rot.T + shift, moved_walls)):
        mapper = HoughMapper(MapperParams(), clear_explained=True)
        mapper.add_points(pp)
        on_walls = pp[point_segment_distance(pp, ww).min(axis=1) < 0.01]
        q.append(evaluate_against_walls(mapper.segments(), ww, on_walls))
    assert q[0].precision is not None and q[1].precision is not None
    assert q[0].recall is not None and q[1].recall is not None
    assert q[0].precision > 0.9 and q[1].precision > 0.9
    assert abs(q[0].recall - q[1].recall) <= 0.1


def test_points_on_a_stored_segment_are_discarded() -> None:
    p = MapperParams()
    rng = np.random.default_rng(6)
    mapper = HoughMapper(p)
    mapper.add_points(wall_points(np.array([0.0, 0.0]), np.array([0.4, 0.0]), 0.04, rng))
    assert mapper.n_segments == 1
    seg = mapper.segments()[0]
    voted, cells, gone = mapper.n_voted, mapper.n_cells, mapper.n_discarded
    on = np.column_stack((rng.uniform(seg[0], seg[2], 50), rng.uniform(-0.9, 0.9, 50) * 0.04))
    assert mapper.add_points(on) == 0
    assert (mapper.n_voted, mapper.n_cells, mapper.n_discarded) == (voted, cells, gone + 50)
    mapper.add_point(np.array([0.2, 1.5 * p.membership_tol_m]))
    assert mapper.n_voted == voted + 1  # off the segment: it votes
    mapper.add_point(np.array([np.nan, 0.0]))  # no echo: ignored
    assert mapper.n_voted == voted + 1 and mapper.n_discarded == gone + 50


def test_table52_is_its_loop() -> None:
    rng = np.random.default_rng(8)
    for _ in range(20):
        pts = rng.normal(size=(int(rng.integers(2, 30)), 2))
        le, re = pts[0], pts[1]
        rd, ld = float((pts[1] - pts[0]) @ (pts[1] - pts[0])), 0.0
        for q in pts[2:]:
            prod = float((q - pts[0]) @ (pts[1] - pts[0]))
            if prod > rd:
                rd, re = prod, q
            elif prod < ld:
                ld, le = prod, q
        got = table52_end_points(pts)
        np.testing.assert_array_equal(got[0], le)
        np.testing.assert_array_equal(got[1], re)


def test_accumulator_memory_is_bounded() -> None:
    p = MapperParams()
    rng = np.random.default_rng(9)
    mapper = HoughMapper(p, max_cells=16 * 90)
    table_bytes = mapper.state.cf.nbytes + mapper.state.cint.nbytes
    for _ in range(40):
        mapper.add_points(rng.uniform(-20, 20, (500, 2)))
        assert mapper.n_cells <= mapper.max_cells
    assert mapper.state.cf.nbytes + mapper.state.cint.nbytes == table_bytes
    n = mapper.n_segments
    mapper.add_points(wall_points(np.array([30.0, 0.0]), np.array([30.0, 0.45]), 0.05, rng))
    assert mapper.n_segments == n + 1  # still finds a wall after thousands of evictions


def test_rejects_bad_configuration() -> None:
    with pytest.raises(ConfigError, match="res_theta_deg"):
        HoughMapper(MapperParams(res_theta_deg=7.0))
    with pytest.raises(ConfigError, match="max_cells"):
        HoughMapper(MapperParams(), max_cells=100)


def test_split_and_merge_recovers_a_polyline() -> None:
    rng = np.random.default_rng(10)
    corner = [np.array([0.0, 0.0]), np.array([2.0, 0.0]), np.array([2.0, 1.5])]
    pts = np.concatenate([wall_points(corner[0], corner[1], 0.02, rng, 0.002),
                          wall_points(corner[1], corner[2], 0.02, rng, 0.002)[1:]])  # fmt: skip
    segs = split_and_merge(pts, threshold_m=0.02, min_points=5, max_gap_m=0.3)
    assert segs.shape == (2, 4)
    np.testing.assert_allclose(segs[0], [0, 0, 2, 0], atol=0.02)
    np.testing.assert_allclose(segs[1], [2, 0, 2, 1.5], atol=0.02)
    gap = np.concatenate((pts[:40], pts[60:100]))  # a hole wider than max_gap_m splits
    assert split_and_merge(gap, threshold_m=0.02, min_points=5, max_gap_m=0.3).shape[0] == 2
