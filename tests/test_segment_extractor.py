"""The explaining segment extractor: known answers, invariants, determinism, bounds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mpcteleop.errors import ConfigError
from mpcteleop.mapping._segment_kernel import RangeNoise, echo_weight
from mpcteleop.mapping.adapters import SegmentsModel
from mpcteleop.mapping.hough import HoughMapper
from mpcteleop.mapping.segments import SegmentExtractor
from mpcteleop.params import MapperParams, SystemParams
from mpcteleop.report.segment_quality import near_duplicate_share

P = MapperParams(extractor="explaining")


def _wall(
    rng: np.random.Generator,
    a: tuple[float, float],
    b: tuple[float, float],
    n: int,
    noise: float = 0.01,
) -> np.ndarray:
    t = rng.uniform(0.0, 1.0, n)[:, None]
    pa, pb = np.asarray(a), np.asarray(b)
    return pa + t * (pb - pa) + rng.normal(0.0, noise, (n, 2))


def _extract(points: np.ndarray, origins: np.ndarray | None = None, **kw: float) -> np.ndarray:
    x = SegmentExtractor(P, **kw)
    x.add_points(points, origins)
    return x.segments()


def _angle_deg(s: np.ndarray) -> np.ndarray:
    return np.degrees(np.arctan2(s[:, 3] - s[:, 1], s[:, 2] - s[:, 0])) % 180.0


def test_single_wall_rho_theta_and_ends(rng: np.random.Generator) -> None:
    theta = math.radians(30.0)
    d = np.array([math.cos(theta), math.sin(theta)])
    n = np.array([-d[1], d[0]])
    t = rng.uniform(0.5, 3.5, 300)
    pts = 1.2 * n + t[:, None] * d + rng.normal(0, 0.01, (300, 1)) * n
    segs = _extract(pts)
    assert segs.shape == (1, 4)
    s = segs[0]
    # rho of the line through the segment, measured along n; theta along d.
    assert abs(s[0:2] @ n - 1.2) < 0.005 and abs(s[2:4] @ n - 1.2) < 0.005
    assert abs(_angle_deg(segs)[0] - 30.0) < 0.5
    # End points: the projections of the extreme points.
    ends = np.sort([s[0:2] @ d, s[2:4] @ d])
    np.testing.assert_allclose(ends, [t.min(), t.max()], atol=0.01)


def test_doorway_gives_two_segments_not_a_chord(rng: np.random.Generator) -> None:
    pts = np.concatenate((_wall(rng, (0, 1), (2, 1), 150), _wall(rng, (2.9, 1), (5, 1), 150)))
    segs = _extract(pts[rng.permutation(pts.shape[0])])
    assert segs.shape[0] == 2
    xs = np.sort(segs[:, [0, 2]], axis=1)
    xs = xs[np.argsort(xs[:, 0])]
    assert xs[0, 1] < 2.05 and xs[1, 0] > 2.85  # nothing across the door (2, 2.9)


def test_l_corner_two_segments_meeting_no_diagonal(rng: np.random.Generator) -> None:
    pts = np.concatenate((_wall(rng, (0, 0), (2, 0), 150), _wall(rng, (0, 0), (0, 2), 150)))
    segs = _extract(pts[rng.permutation(pts.shape[0])])
    assert segs.shape[0] == 2
    ang = _angle_deg(segs)
    assert np.all(np.minimum(np.abs(ang - 90.0), np.minimum(ang, 180.0 - ang)) < 2.0)
    corner_gap = np.hypot(segs[:, [0, 2]], segs[:, [1, 3]]).min(axis=1)
    assert np.all(corner_gap < 0.06)


def test_equivariant_under_rigid_motions(rng: np.random.Generator) -> None:
    pts = np.concatenate(
        (
            _wall(rng, (0, 0), (3, 0), 120),
            _wall(rng, (3, 0), (3, 2), 90),
            _wall(rng, (-1, 1.5), (1.5, 2.5), 100),
        )
    )
    pts = pts[rng.permutation(pts.shape[0])]
    base = _extract(pts)
    for _ in range(3):
        a = rng.uniform(-math.pi, math.pi)
        rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
        shift = rng.uniform(-20, 20, 2)
        moved = _extract(pts @ rot.T + shift)
        assert moved.shape == base.shape
        expect = np.concatenate((base[:, 0:2] @ rot.T + shift, base[:, 2:4] @ rot.T + shift), 1)
        for s in expect:  # each expected segment has a match, in either direction
            e = np.minimum(
                np.abs(moved - s).max(axis=1), np.abs(moved - np.r_[s[2:], s[:2]]).max(axis=1)
            )
            assert e.min() < 0.02


def _room_scans(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Dense laser-like scans of a 6 x 4 m room from 20 poses: points and origins."""
    walls = np.array([[0, 0, 6, 0], [6, 0, 6, 4], [6, 4, 0, 4], [0, 4, 0, 0]], float)
    from mpcteleop.geometry import ray_cast

    pts, org = [], []
    for _ in range(20):
        o = rng.uniform([1, 1], [5, 3])
        ang = np.linspace(-math.pi, math.pi, 360, endpoint=False)
        r, _ = ray_cast(np.tile(o, (360, 1)), ang, walls, 20.0)
        r = r + rng.normal(0, 0.01, r.size)
        pts.append(o + r[:, None] * np.column_stack((np.cos(ang), np.sin(ang))))
        org.append(np.tile(o, (360, 1)))
    return np.concatenate(pts), np.concatenate(org)


def test_no_near_duplicates_on_a_dense_room(rng: np.random.Generator) -> None:
    pts, org = _room_scans(rng)
    x = SegmentExtractor(P)
    for k in range(20):
        x.add_points(pts[360 * k : 360 * (k + 1)], org[360 * k : 360 * (k + 1)])
    segs = x.segments()
    assert near_duplicate_share(segs) == 0.0
    assert segs.shape[0] == 4
    length = np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1]).sum()
    assert 19.7 < length < 20.1  # the room's perimeter, 20 m
    thesis = HoughMapper(MapperParams())
    thesis.add_points(pts)
    assert near_duplicate_share(thesis.segments()) > 0.3  # E24, for contrast


def test_a_line_that_drifts_onto_a_collinear_neighbour_merges_with_it(
    rng: np.random.Generator,
) -> None:
    """Interior support can turn or shift a line without moving an end; a segment so
    drifted within the merge tolerances of a neighbour must merge with it, not leave a
    near-copy (the near-copies of a long log). A: the wall y = 0 over 0-3 m. B: born 6 cm
    off it (beyond fit_tol, so apart), then echoes at 3.5 cm inside B's extent, nearer
    B's line than A's, pull B's line to about 4 cm: within merge_dist of A, no end moved."""
    x = SegmentExtractor(P)
    x.add_points(np.column_stack((np.linspace(0.0, 3.0, 301), np.zeros(301))))
    x.add_points(np.column_stack((np.linspace(1.0, 2.0, 21), np.full(21, 0.06))))
    assert x.n_segments == 2  # 6 cm apart: not mergeable (merge_dist 5 cm)
    inner = np.column_stack((rng.uniform(1.1, 1.9, 200), np.full(200, 0.035)))
    x.add_points(inner)
    segs = x.segments()
    assert near_duplicate_share(segs) == 0.0
    assert segs.shape[0] == 1 and x.support()[0] == 301 + 21 + 200
    np.testing.assert_allclose(np.sort(segs[0, [0, 2]]), [0.0, 3.0], atol=1e-3)  # A's ends


def test_deterministic_and_independent_of_chunking(rng: np.random.Generator) -> None:
    pts, org = _room_scans(rng)
    a, b, c = SegmentExtractor(P), SegmentExtractor(P), SegmentExtractor(P)
    a.add_points(pts, org)
    b.add_points(pts, org)
    for lo in range(0, pts.shape[0], 97):
        c.add_points(pts[lo : lo + 97], org[lo : lo + 97])
    np.testing.assert_array_equal(a.segments(), b.segments())
    np.testing.assert_array_equal(a.segments(), c.segments())
    np.testing.assert_array_equal(a.confidence(), c.confidence())


def test_confidence_grows_with_support(rng: np.random.Generator) -> None:
    conf = []
    for n in (15, 40, 120):
        x = SegmentExtractor(P)
        x.add_points(_wall(rng, (0, 1), (2, 1), n))
        assert x.n_segments == 1
        conf.append(float(x.confidence()[0]))
        assert x.support()[0] == n
        assert 0.005 < x.residual_rms()[0] < 0.02
    assert conf[0] < conf[1] < conf[2]


def test_echo_weight_falls_with_range_and_incidence() -> None:
    noise = RangeNoise(0.01, 0.01, math.radians(2.0))
    w = [echo_weight(r, 1.0, noise) for r in (0.5, 1.0, 1.5, 3.0)]
    assert w[0] == w[1] == 1.0 and w[1] > w[2] > w[3]
    wi = [echo_weight(1.5, math.cos(math.radians(a)), noise) for a in (0.0, 20.0, 40.0)]
    assert wi[0] > wi[1] > wi[2]


def test_sonar_arc_model_puts_oblique_echoes_on_the_wall(rng: np.random.Generator) -> None:
    """Echoes of a wall met 35 degrees off-axis, placed on the beam axis at the range of the
    cone's edge ray (the simulated sonar), lie in front of the wall; with their origins and
    the 30 degree cone the extractor puts the segment on the wall itself (Tardós 2002)."""
    half = math.radians(15.0)
    off = math.radians(35.0)
    ox = np.linspace(0.0, 4.0, 60)  # the robot drives along y = 0; the wall is y = 1.2
    pts, org = [], []
    for x0 in ox:
        edge = math.pi / 2 - off + half  # the cone edge nearest the wall normal
        r = 1.2 / math.sin(edge) + rng.normal(0, 0.005)
        axis = math.pi / 2 - off
        pts.append([x0 + r * math.cos(axis), r * math.sin(axis)])
        org.append([x0, 0.0])
    pts_a, org_a = np.asarray(pts), np.asarray(org)
    with_origin = _extract(pts_a, org_a, beam_width_deg=30.0, max_incidence_deg=60.0)
    assert with_origin.shape[0] == 1
    assert np.all(np.abs(with_origin[0, [1, 3]] - 1.2) < 0.02)
    bare = _extract(pts_a)
    assert bare.shape[0] == 1 and np.all(np.abs(bare[0, [1, 3]] - 1.2) > 0.05)


def test_memory_is_bounded(rng: np.random.Generator) -> None:
    p = MapperParams(extractor="explaining", buffer_echoes=64, max_segments=32)
    x = SegmentExtractor(p)
    for _ in range(40):  # many short walls all over the place, and clutter
        a = rng.uniform(-50, 50, 2)
        x.add_points(_wall(rng, tuple(a), tuple(a + rng.uniform(-1, 1, 2)), 12, 0.002))
        x.add_points(rng.uniform(-50, 50, (20, 2)))
    assert x.be.shape[0] == 64
    assert x.n_segments <= 32
    assert x.sf.shape[0] <= 32 + 64 // p.n_thr + 1


def test_a_full_map_drops_its_least_confident_segments(rng: np.random.Generator) -> None:
    """With every row live, room is made by dropping the weakest segment: a long, dense wall
    outlives twenty short, sparse ones that overflow the rows after it."""
    p = MapperParams(extractor="explaining", buffer_echoes=20, max_segments=16)
    x = SegmentExtractor(p)
    x.add_points(_wall(rng, (0.0, 1.0), (3.0, 1.0), 200, 0.002))
    strong = x.confidence().max()
    for i in range(20):  # short walls 5 m apart: no merges, one segment each
        x0 = 10.0 + 5.0 * i
        x.add_points(_wall(rng, (x0, 10.0), (x0 + 0.6, 10.0), 12, 0.002))
    assert x.n_segments <= 16
    segs, conf = x.segments(), x.confidence()
    keeps = np.flatnonzero((np.abs(segs[:, [1, 3]] - 1.0) < 0.02).all(axis=1))
    assert keeps.size == 1 and conf[keeps[0]] == pytest.approx(strong)
    assert conf[keeps[0]] > 5.0 * np.delete(conf, keeps[0]).max()


def test_adapter_builds_the_chosen_extractor_and_filters_by_confidence(
    rng: np.random.Generator,
) -> None:
    base = SystemParams()
    assert isinstance(SegmentsModel(base).mapper, HoughMapper)
    from dataclasses import replace

    strong = _wall(rng, (0, 1), (3, 1), 80)
    weak = _wall(rng, (0, 3), (1, 3), 12)
    for threshold, expect in ((0.0, 2), (30.0, 1)):
        mp = replace(base.mapper, extractor="explaining", min_confidence=threshold)
        model = SegmentsModel(replace(base, mapper=mp))
        assert isinstance(model.mapper, SegmentExtractor)
        for chunk in np.array_split(np.concatenate((strong, weak)), 12):
            model.push(chunk)
        assert model.segments().shape == (expect, 4)
        assert np.all(model.confidence() >= threshold)


def test_adapter_uses_the_pose_for_echo_origins() -> None:
    """Under the sensor placement the adapter starts each beam at its transducer."""
    from dataclasses import replace

    base = SystemParams()
    sp = replace(base.sonar, mode="sensor")
    model = SegmentsModel(
        replace(base, sonar=sp, mapper=replace(base.mapper, extractor="explaining"))
    )
    pts = np.full((len(sp.units), 2), np.nan)
    pts[0] = [0.0, 2.0]
    model.push(pts, np.array([0.0, 0.0, 0.0]))
    mapper = model.mapper
    assert isinstance(mapper, SegmentExtractor)
    np.testing.assert_allclose(mapper.be[0, 2:4], sp.units[0][:2])


@pytest.mark.parametrize(
    "field, value",
    [
        ("extractor", "best"),
        ("extractor", "default"),
        ("max_gap_m", 0.0),
        ("merge_angle_deg", 90.0),
        ("min_confidence", -1.0),
        ("buffer_echoes", 5),
        ("max_segments", 2.5),
    ],
)
def test_bad_parameters_are_config_errors(field: str, value: object) -> None:
    with pytest.raises(ConfigError, match=field):
        MapperParams(**{field: value})  # type: ignore[arg-type]


def test_the_old_extractor_name_is_refused_with_the_new_one() -> None:
    with pytest.raises(ConfigError, match="extractor 'default' was renamed 'explaining'"):
        MapperParams(extractor="default")  # type: ignore[arg-type]


def test_bad_sensor_arguments_are_config_errors() -> None:
    with pytest.raises(ConfigError):
        SegmentExtractor(P, beam_width_deg=-1.0)
    with pytest.raises(ConfigError):
        SegmentExtractor(P, max_incidence_deg=120.0)
