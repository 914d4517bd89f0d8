"""The scenario generator: determinism, valid intended paths, a realistic share of grazes."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from mpcteleop.bench.cases import draw_case
from mpcteleop.errors import ScenarioError
from mpcteleop.geometry import point_segment_distance
from mpcteleop.params import OperatorParams
from mpcteleop.sim.generator import (
    KINDS,
    SPLIT_OFFSETS,
    GeneratedWorld,
    generate_world,
    path_clearance,
)

FOOTPRINT_M = 0.25  # the P3-DX radius


def _crosses(a: np.ndarray, b: np.ndarray, walls: np.ndarray) -> bool:
    """Whether the segment a-b properly intersects any wall (orientation test)."""

    def orient(p: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
        cross = (q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1])
        cross -= (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0])
        return np.asarray(np.sign(cross))

    w1, w2 = walls[:, :2], walls[:, 2:]
    o1, o2 = orient(a, b, w1), orient(a, b, w2)
    o3, o4 = orient(w1, w2, a), orient(w1, w2, b)
    return bool(np.any((o1 != o2) & (o3 != o4)))


def _check(g: GeneratedWorld) -> None:
    w = g.world
    assert w.start is not None and w.path is not None and w.goal is not None
    np.testing.assert_array_equal(w.goal, w.path[-1])
    np.testing.assert_allclose(w.start[:2], w.path[0])
    d = w.path[1] - w.path[0]
    assert w.start[2] == pytest.approx(math.atan2(d[1], d[0]))
    # A point robot on the intended path never touches a wall.
    assert g.path_clearance_m > 0.03
    assert not any(_crosses(a, b, w.walls) for a, b in zip(w.path[:-1], w.path[1:], strict=True))
    assert g.path_clearance_m == pytest.approx(path_clearance(w.path, w.walls, 0.002), abs=0.006)
    assert g.path_length_m > 2.0


@pytest.mark.parametrize("kind", KINDS)
def test_worlds_are_valid_and_graze_at_a_realistic_rate(kind: str) -> None:
    worlds = [generate_world(kind, seed) for seed in range(40)]
    for g in worlds:
        _check(g)
        assert g.kind == kind and g.world.name == f"{kind}-{g.seed}"
    grazing = np.mean([g.path_clearance_m < FOOTPRINT_M for g in worlds])
    assert 0.2 <= grazing <= 0.85


@pytest.mark.parametrize("kind", KINDS)
def test_same_seed_same_world(kind: str) -> None:
    a, b, c = generate_world(kind, 11), generate_world(kind, 11), generate_world(kind, 12)
    np.testing.assert_array_equal(a.world.walls, b.world.walls)
    np.testing.assert_array_equal(a.world.path, b.world.path)
    np.testing.assert_array_equal(a.world.start, b.world.start)
    assert a.world.walls.shape != c.world.walls.shape or not np.array_equal(
        a.world.walls, c.world.walls
    )


def test_map_worlds(shared_data: Path) -> None:
    maps = sorted((shared_data / "maps").glob("*.map"))
    assert maps
    for m in maps:
        for seed in range(3):
            g = generate_world("map", seed, map_file=str(m))
            _check(g)
            again = generate_world("map", seed, map_file=str(m))
            np.testing.assert_array_equal(g.world.path, again.world.path)
            assert g.world.path is not None
            ends = g.world.path[[0, -1]]
            assert point_segment_distance(ends, g.world.walls).min() >= 0.6 - 1e-9


def test_bad_input() -> None:
    with pytest.raises(ScenarioError, match="unknown world kind"):
        generate_world("maze", 0)
    with pytest.raises(ScenarioError, match=r"needs a \.map"):
        generate_world("map", 0)


def test_cases_are_seeded_and_the_heldout_split_is_disjoint() -> None:
    base = OperatorParams()
    kinds = KINDS
    a, b = draw_case(5, kinds, (), base), draw_case(5, kinds, (), base)
    assert a == b
    train = {draw_case(SPLIT_OFFSETS["train"] + i, kinds, (), base).seed for i in range(50)}
    held = {draw_case(SPLIT_OFFSETS["heldout"] + i, kinds, (), base).seed for i in range(50)}
    assert not train & held
    cases = [draw_case(i, kinds, (), base) for i in range(200)]
    careless = [c for c in cases if c.operator.kind == "careless"]
    assert 0.15 <= len(careless) / len(cases) <= 0.35
    assert {c.kind for c in cases} == set(kinds)
    for c in cases:
        p = c.operator.params
        if c.operator.kind == "path":
            assert 0.6 <= p.lookahead_m / base.lookahead_m <= 1.6
            assert 2 / 3 - 1e-9 <= p.reaction_delay_s / base.reaction_delay_s <= 2.0
            assert 0.7 <= p.force_limit[0] / base.force_limit[0] <= 1.2
        else:
            assert 0.6 <= p.push[0] / base.push[0] <= 1.6
    with pytest.raises(ScenarioError, match=r"needs at least one \.map"):
        draw_case(0, ("map",), (), base)


def test_fault_share_draws_every_fault_kind_deterministically() -> None:
    from mpcteleop.bench.cases import FAULT_KINDS

    base = OperatorParams()
    kinds = ("corridor",)
    plain = [draw_case(i, kinds, (), base) for i in range(300)]
    assert all(c.fault == "none" and not c.faults.active for c in plain)
    cases = [draw_case(i, kinds, (), base, fault_share=0.4) for i in range(300)]
    faulty = [c for c in cases if c.fault != "none"]
    assert 0.3 <= len(faulty) / len(cases) <= 0.5
    assert {c.fault for c in faulty} == set(FAULT_KINDS)
    assert all(c.faults.active for c in faulty)
    # The fault does not disturb the rest of the case: same world kind and operator.
    assert all(
        a.operator == b.operator and a.kind == b.kind for a, b in zip(plain, cases, strict=True)
    )
    assert draw_case(7, kinds, (), base, 0.4) == draw_case(7, kinds, (), base, 0.4)
