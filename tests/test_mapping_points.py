"""Point memory (4.17): the last n_sample sweeps, oldest first, no-echo rows dropped."""

from __future__ import annotations

import numpy as np
import pytest

from mpcteleop.errors import ConfigError
from mpcteleop.mapping.points import PointMemory
from mpcteleop.params import MapperParams


def _sweep(k: int, n_beams: int = 8) -> np.ndarray:
    """Sweep k: beam j at (k, j); beam k mod n_beams has no echo."""
    s = np.column_stack((np.full(n_beams, float(k)), np.arange(n_beams, dtype=float)))
    s[k % n_beams] = np.nan
    return s


def test_keeps_last_n_sample_sweeps_in_order() -> None:
    mem = PointMemory(MapperParams(n_sample=4))
    for k in range(11):
        mem.push(_sweep(k))
        kept = list(range(max(0, k - 3), k + 1))
        expected = np.concatenate([_sweep(j) for j in kept])
        expected = expected[np.isfinite(expected[:, 0])]
        np.testing.assert_array_equal(mem.points(), expected)
        assert len(mem) == len(kept)
        assert mem.sweeps().shape == (len(kept), 8, 2)


def test_bounded_and_partial_nan_rows_are_no_echo() -> None:
    mem = PointMemory(3, n_beams=2)
    for _ in range(100):
        mem.push(np.array([[1.0, np.nan], [2.0, 3.0]]))
    assert mem.points().shape == (3, 2)  # the half-NaN row is dropped, 3 sweeps kept
    assert mem.state.buffer is not None and mem.state.buffer.shape == (3, 2, 2)
    mem.clear()
    assert len(mem) == 0 and mem.points().shape == (0, 2)


def test_beam_count_from_first_sweep_and_shape_checked() -> None:
    mem = PointMemory(MapperParams())
    mem.push(np.zeros((5, 2)))
    assert mem.n_beams == 5
    with pytest.raises(ValueError, match=r"\(5, 2\)"):
        mem.push(np.zeros((8, 2)))
    with pytest.raises(ConfigError):
        PointMemory(0)


# -- pose gate (E27) ----------------------------------------------------------------------

_GATED = MapperParams(n_sample=4, memory_gate_m=0.05, memory_gate_deg=5.0)


def _jamb_then_blind(k: int) -> np.ndarray:
    """Sweep k of a robot standing beside a jamb: beam 0 hears it only in the first sweep,
    beam 1 hears a wall ahead at a range that drifts with the noise."""
    s = np.full((2, 2), np.nan)
    if k == 0:
        s[0] = (0.3, -0.2)
    s[1] = (1.0 + 0.001 * k, 0.0)
    return s


def test_time_memory_forgets_what_a_still_robot_saw_once_and_the_gated_one_keeps_it() -> None:
    still = np.array([0.0, 0.0, 0.0])
    plain, gated = PointMemory(MapperParams(n_sample=4)), PointMemory(_GATED)
    for k in range(20):
        plain.push(_jamb_then_blind(k), still)
        gated.push(_jamb_then_blind(k), still)
    assert not np.any(np.all(plain.points() == (0.3, -0.2), axis=1))  # (4.17): forgotten
    # Gated: one stored sweep, the jamb kept, the wall ahead refreshed to the latest echo.
    assert len(gated) == 1
    np.testing.assert_allclose(gated.points(), [[0.3, -0.2], [1.019, 0.0]])


@pytest.mark.parametrize(
    "step",
    [(0.06, 0.0, 0.0), (0.0, 0.0, np.radians(6.0)), (0.04, 0.0, np.radians(-5.5))],
    ids=["moved 6 cm", "turned 6 deg", "turned 5.5 deg the other way"],
)
def test_a_sweep_beyond_either_gate_is_stored_as_in_4_17(step: tuple[float, ...]) -> None:
    plain, gated = PointMemory(MapperParams(n_sample=4)), PointMemory(_GATED)
    pose = np.zeros(3)
    for k in range(11):
        plain.push(_sweep(k), pose)
        gated.push(_sweep(k), pose)
        pose = pose + np.asarray(step)
    np.testing.assert_array_equal(gated.points(), plain.points())
    assert len(gated) == 4


def test_creeping_within_the_gate_is_measured_from_where_the_newest_sweep_was_taken() -> None:
    mem = PointMemory(_GATED)
    for k in range(12):  # 1 cm a sweep: a new slot each time 5 cm have added up
        mem.push(_sweep(k), np.array([0.01 * k, 0.0, 0.0]))
    assert len(mem) == 3  # taken at x = 0, 0.05, 0.10
