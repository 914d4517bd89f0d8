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
