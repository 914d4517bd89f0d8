"""Segment quality metrics on hand-computed answers, and the grid join against brute force."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from mpcteleop.geometry import point_segment_distance
from mpcteleop.report.segment_quality import (
    consistency,
    evaluate_against_walls,
    segment_quality,
)

WALLS = np.array([[0.0, 0.0, 4.0, 0.0], [0.0, 0.0, 0.0, 3.0]])
SEGS = np.array(
    [
        [0.51, 0.0, 2.51, 0.0],  # on wall 0: matches
        [0.21, -0.02, 1.01, 0.02],  # 2.86 deg, ends 2 cm off: matches
        [1.0, 0.0, 2.0, math.tan(math.radians(8.0))],  # 8 deg: no
        [1.0, 0.07, 2.0, 0.07],  # 7 cm off: no
        [3.5, 0.0, 4.5, 0.0],  # runs 0.5 m past the wall's end: no
    ]
)
SENSED = np.concatenate(
    [
        np.column_stack((0.005 + 0.01 * np.arange(200), np.zeros(200))),  # bins 0-39 of wall 0
        np.column_stack((np.zeros(100), 0.005 + 0.01 * np.arange(100))),  # bins 0-19 of wall 1
    ]
)


def test_known_answers_against_walls() -> None:
    q = evaluate_against_walls(SEGS, WALLS, SENSED)
    assert q.n_segments == 5 and q.n_walls == 2
    assert q.precision == 2 / 5
    assert q.sensed_length_m is not None and math.isclose(q.sensed_length_m, 60 * 0.05)
    assert q.covered_length_m is not None and math.isclose(q.covered_length_m, 36 * 0.05)
    assert q.recall is not None and math.isclose(q.recall, 36 / 60)  # bins 4-39 of wall 0
    tilt = math.atan2(0.04, 0.8)
    assert q.median_angle_error_rad is not None
    assert math.isclose(q.median_angle_error_rad, tilt / 2)
    assert q.median_offset_error_m is not None and math.isclose(q.median_offset_error_m, 0.01)


def test_tolerances_are_parameters() -> None:
    loose = evaluate_against_walls(SEGS, WALLS, SENSED, angle_tol_deg=10.0, dist_tol_m=0.15)
    assert loose.precision == 4 / 5  # now the 8-degree and the 7-cm segments match too
    none = evaluate_against_walls(np.zeros((0, 4)), WALLS, SENSED)
    assert none.precision is None and none.recall == 0.0
    assert none.median_angle_error_rad is None


def test_consistency_known_answer_and_grid_join(rng: np.random.Generator) -> None:
    on = np.column_stack((rng.uniform(0.51, 2.51, 10), rng.uniform(-0.04, 0.04, 10)))
    off = on + np.array([0.0, 0.1])
    assert consistency(SEGS[:1], np.concatenate((on, off))) == 0.5
    assert consistency(SEGS[:1], np.full((3, 2), np.nan)) is None
    segs = np.concatenate((rng.uniform(-5, 5, (300, 2)), np.zeros((300, 2))), axis=1)
    segs[:, 2:] = segs[:, :2] + rng.normal(scale=1.5, size=(300, 2))
    segs[:5, 2:] = segs[:5, :2]  # degenerate segments are points (E10)
    pts = rng.uniform(-6, 6, (3000, 2))
    brute = (point_segment_distance(pts, segs).min(axis=1) <= 0.05).mean()
    assert consistency(segs, pts) == brute


def test_combined_and_json_ready() -> None:
    later = np.array([[1.0, 0.0], [1.0, 1.0]])
    q = segment_quality(SEGS, walls=WALLS, sensed_points=SENSED, later_points=later)
    d = q.to_dict()
    assert d["precision"] == 2 / 5 and d["consistency"] == 0.5 and d["n_consistency_points"] == 2
    json.dumps(d)
    bare = segment_quality(SEGS).to_dict()
    assert bare["n_segments"] == 5 and bare["precision"] is None


def test_near_duplicate_share_known_answers() -> None:
    from mpcteleop.report.segment_quality import near_duplicate_share

    base = np.array([[0.0, 0.0, 2.0, 0.0]])
    copy = np.array([[0.5, 0.03, 1.5, 0.03]])  # 3 cm off, overlapping
    far = np.array([[0.5, 0.09, 1.5, 0.09]])  # 9 cm off (6 cm from the copy)
    beyond = np.array([[2.1, 0.0, 3.0, 0.0]])  # collinear, not overlapping
    turned = np.array([[0.5, 0.0, 1.5, math.tan(math.radians(5.0))]])  # 5 degrees
    assert near_duplicate_share(np.concatenate((base, copy))) == 1.0
    assert near_duplicate_share(np.concatenate((copy[:, [2, 3, 0, 1]], base))) == 1.0
    for other in (far, beyond, turned):
        assert near_duplicate_share(np.concatenate((base, other))) == 0.0
    assert near_duplicate_share(np.concatenate((base, copy, far, beyond))) == 0.5
    assert near_duplicate_share(np.zeros((0, 4))) is None


def test_length_scores_known_answers() -> None:
    from mpcteleop.report.segment_quality import length_scores

    walls = np.array([[0.0, 0.0, 4.0, 0.0]])
    segs = np.array([[1.0, 0.0, 3.0, 0.0], [1.0, 1.0, 3.0, 1.0]])  # on the wall; 1 m off
    sensed = np.column_stack((np.linspace(0.0, 2.0, 201), np.zeros(201)))  # x in [0, 2]
    corridor = np.array([[0.0, 1.2], [4.0, 1.2]])  # the robot drove along y = 1.2
    ls = length_scores(segs, walls, sensed, corridor=corridor, corridor_radius_m=0.25)
    assert math.isclose(ls.total_length_m, 4.0)
    assert math.isclose(ls.precision or 0, 0.5, abs_tol=1e-9)
    # Sensed: x in [0, 2] grown at x = 2 by the tolerance plus half a bin (6 cm; the wall
    # starts at 0). Covered of it: [1, 2.06] grown at x = 1 by the tolerance (5 cm).
    assert math.isclose(ls.sensed_length_m or 0, 2.06, abs_tol=0.021)
    assert math.isclose(ls.recall or 0, 1.11 / 2.06, abs_tol=0.011)
    assert math.isclose(ls.phantom_share or 0, 0.5, abs_tol=1e-9)
    assert math.isclose(ls.endpoint_error_m or 0, 0.5)  # median of 0, 0, 1, 1


def test_carving_only_removes_length_from_what_the_loop_hands(shared_data: Path) -> None:
    """The ``handed`` row under the default preset (Table 5.3's stack, carved, E25) against
    the same stack uncarved: never more total length, never more phantom length, and on a
    building map the carving does remove some."""
    from dataclasses import replace

    from mpcteleop.params import MapperParams
    from mpcteleop.presets import default_params
    from mpcteleop.report.segment_bench import HANDED, simulate_map_runs

    office = shared_data / "maps" / "office.map"
    mapper = default_params().mapper
    assert mapper.carve

    def handed(m: MapperParams) -> dict[str, float]:
        res = simulate_map_runs([office], [0], "sensor", m, methods=(HANDED,), handed_mapper=m)
        return res[HANDED]

    carved, whole = handed(mapper), handed(replace(mapper, carve=False))
    assert 0.0 < carved["total_length_m"] < whole["total_length_m"]

    def phantom_m(r: dict[str, float]) -> float:
        return r["phantom_share"] * r["total_length_m"]

    assert phantom_m(carved) <= phantom_m(whole) + 1e-9


def _laser_frames(walls: np.ndarray, poses: np.ndarray, beams: int = 181) -> np.ndarray:
    """Noise-free laser frames (K, beams, 2) of ``walls`` from ``poses`` (K, 3), 8 m range."""
    from mpcteleop.geometry import ray_cast

    ang = np.linspace(-np.pi / 2, np.pi / 2, beams)
    out = np.full((poses.shape[0], beams, 2), np.nan)
    for k, (x, y, th) in enumerate(poses):
        r, _ = ray_cast(np.tile([x, y], (beams, 1)), th + ang, walls, 8.0)
        hit = np.isfinite(r)
        d = np.stack([np.cos(th + ang), np.sin(th + ang)], axis=1)
        out[k, hit] = np.array([x, y]) + r[hit, None] * d[hit]
    return out


def test_consistency_ceiling_counts_places_seen_before_and_bounds_the_extractor() -> None:
    """Online, a frame's point counts only if an earlier frame has a point within the radius;
    cross, an odd point only if an even frame has one (known answer). And on a corridor
    driven once, whose walls come into view as the robot goes, the explaining extractor's
    online and cross consistencies stay at or under the ceilings at
    :func:`segment_bench.ceiling_radius`, which are below 1 (new places cannot be explained)
    and above the ceiling of the echoes alone at 5 cm."""
    from mpcteleop.mapping.segments import SegmentExtractor
    from mpcteleop.presets import default_params
    from mpcteleop.report.segment_bench import ceiling_radius, consistency_ceiling

    f = np.full((4, 3, 2), np.nan)
    f[0, :2] = [[0.0, 0.0], [5.0, 5.0]]
    f[1] = [[0.1, 0.0], [9.0, 9.0], [5.25, 5.0]]  # 0.1 m from frame 0's first point; new; new
    f[2, :1] = [[5.0, 5.3]]  # 0.3 m from frame 0's second point: new
    f[3, :2] = [[9.0, 9.05], [0.0, 0.05]]  # both seen before
    online, cross = consistency_ceiling(f, stride=1, odd=f[1::2].reshape(-1, 2), radius_m=0.2)
    assert online == pytest.approx(3 / 6)  # frames 1..3 hold 6 points, 3 seen before
    assert cross == pytest.approx(2 / 5)  # odd points near an even one: (0.1, 0), (0, 0.05)

    walls = np.array([[-1, 1, 30, 1], [-1, -1, 30, -1], [10, -1, 10, -0.3], [20, 0.4, 20, 1]])
    xs = np.linspace(0.0, 25.0, 50)
    poses = np.stack([xs, np.zeros_like(xs), np.zeros_like(xs)], axis=1)
    frames = _laser_frames(walls.astype(float), poses)
    params = default_params().mapper
    x = SegmentExtractor(params)
    hits = total = 0
    for k in range(frames.shape[0]):
        if k > 0:
            pts = frames[k][np.isfinite(frames[k]).all(axis=1)]
            hits += round((consistency(x.segments(), pts) or 0.0) * pts.shape[0])
            total += pts.shape[0]
        x.add_points(frames[k], np.broadcast_to(poses[k, :2], frames[k].shape).copy())
    odd = frames[1::2].reshape(-1, 2)
    even = SegmentExtractor(params)
    for k in range(0, frames.shape[0], 2):
        even.add_points(frames[k], np.broadcast_to(poses[k, :2], frames[k].shape).copy())
    ceil_online, ceil_cross = consistency_ceiling(
        frames, stride=1, odd=odd, radius_m=ceiling_radius(params)
    )
    assert ceiling_radius(params) == pytest.approx(math.hypot(0.175, 0.1))
    assert ceil_online is not None and ceil_cross is not None
    assert hits / total <= ceil_online < 0.98
    # the points alone at 5 cm are no bound: a segment also explains the space between echoes
    points_alone, _ = consistency_ceiling(frames, stride=1, odd=odd, radius_m=0.05)
    assert points_alone is not None and points_alone < hits / total
    assert (consistency(even.segments(), odd) or 0.0) <= ceil_cross
