"""Echo support (E34): a handed segment is cut where no echo fell on it over a stretch
wider than the robot, and kept whole where its echoes are."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from mpcteleop.mapping.adapters import SegmentsModel
from mpcteleop.mapping.support import EchoCells, split_unsupported
from mpcteleop.presets import default_params

CELL_M = 0.05
GAP_M = 0.5


def _cells(points: np.ndarray) -> EchoCells:
    cells = EchoCells(CELL_M)
    cells.add(points)
    return cells


def _line(x0: float, x1: float, y: float = 0.0, step: float = 0.02) -> np.ndarray:
    xs = np.arange(x0, x1 + 1e-9, step)
    return np.column_stack([xs, np.full(xs.size, y)])


def test_a_segment_between_two_echo_clusters_is_cut_at_the_gap_between_them() -> None:
    """Echoes on [0, 0.3] and [1.3, 1.6]: the 1 m between them is no wall; each piece keeps
    its own echoes' extent (to within a cell and a half)."""
    cells = _cells(np.vstack([_line(0.0, 0.3), _line(1.3, 1.6)]))
    got = split_unsupported(np.array([[0.0, 0.0, 1.6, 0.0]]), cells, GAP_M)
    assert got.shape == (2, 4)
    left, right = sorted(got.tolist(), key=lambda s: s[0])
    assert left[0] == 0.0 and abs(left[2] - 0.3) <= 2.5 * CELL_M
    assert right[2] == 1.6 and abs(right[0] - 1.3) <= 2.5 * CELL_M
    # The echoes themselves stay covered: every one lies on a kept piece.
    for p in np.vstack([_line(0.0, 0.3), _line(1.3, 1.6)]):
        assert any(s[0] - 1e-9 <= p[0] <= s[2] + 1e-9 for s in (left, right))


def test_a_wall_its_echoes_cover_and_a_gap_narrower_than_the_robot_are_kept_whole() -> None:
    seg = np.array([[0.0, 0.0, 2.0, 0.0]])
    whole = split_unsupported(seg, _cells(_line(0.0, 2.0, step=0.2)), GAP_M)
    np.testing.assert_array_equal(whole, seg)  # echoes every 0.2 m: a wall
    narrow = _cells(np.vstack([_line(0.0, 0.8), _line(1.2, 2.0)]))  # a 0.4 m gap
    np.testing.assert_array_equal(split_unsupported(seg, narrow, GAP_M), seg)
    # Echoes beside the line, within the noise (4 cm), support it; 20 cm away do not.
    near = _cells(_line(0.0, 2.0, y=0.04))
    np.testing.assert_array_equal(split_unsupported(seg, near, GAP_M), seg)
    assert split_unsupported(seg, _cells(_line(0.0, 2.0, y=0.2)), GAP_M).shape[0] == 0


def test_an_unsupported_end_longer_than_the_robot_is_trimmed_and_points_pass() -> None:
    cells = _cells(_line(0.0, 0.5))
    got = split_unsupported(np.array([[0.0, 0.0, 1.5, 0.0], [3.0, 3.0, 3.0, 3.0]]), cells, GAP_M)
    assert got.shape == (2, 4)
    assert got[0, 0] == 0.0 and abs(got[0, 2] - 0.5) <= 2.5 * CELL_M
    np.testing.assert_array_equal(got[1], [3.0, 3.0, 3.0, 3.0])  # an echo point, as it was


def test_the_loop_model_cuts_what_no_echo_supports_when_asked() -> None:
    """The faces of two posts 1.1 m apart in line, with Table 5.3 told to join votes up to
    1.5 m apart (LThr): its stack holds one wall across the gap; with support_gap_m
    (E34) what SegmentsModel hands out spans the gap nowhere; without it, one does."""
    params = default_params()
    assert params.mapper.support_gap_m is None  # not a lever (presets.py notes)
    on_params = replace(
        params, mapper=replace(params.mapper, support_gap_m=GAP_M, support_sweeps=30)
    )
    rng = np.random.default_rng(0)
    lined_up = np.vstack([_line(1.0, 1.3, y=2.0), _line(2.4, 2.7, y=2.0)])
    models = []
    for p in (on_params, params):
        model = SegmentsModel(replace(p, mapper=replace(p.mapper, l_thr_m=1.5)))
        for _ in range(40):
            sweep = lined_up[rng.choice(lined_up.shape[0], 8)] + rng.normal(0, 0.005, (8, 2))
            model.push(sweep)
        models.append(model)
    on, off = models

    def spans(s: np.ndarray) -> bool:
        lo, hi = sorted((s[0], s[2]))
        return bool(lo < 1.4 and hi > 2.3)

    assert any(spans(s) for s in off.segments())  # the phantom, without the lever
    assert on.segments().shape[0] > 0 and not any(spans(s) for s in on.segments())


def test_support_is_the_echoes_of_the_last_sweeps_only() -> None:
    """With a window of 2 sweeps, an echo ages out after two more sweeps (an empty sweep
    counts), and with it the support it gave; without a window it stays."""
    windowed, forever = EchoCells(CELL_M, sweeps=2), EchoCells(CELL_M)
    here = np.array([[1.0, 1.0]])
    for cells in (windowed, forever):
        cells.add(here)
        assert cells.supported(here)[0]
        cells.add(np.array([[5.0, 5.0]]))
        assert cells.supported(here)[0]
        cells.add(np.full((1, 2), np.nan))  # a sweep without echoes
    assert not windowed.supported(here)[0] and forever.supported(here)[0]
