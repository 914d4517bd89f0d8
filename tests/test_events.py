"""Event detection on synthetic force histories with known answers."""

from __future__ import annotations

import numpy as np

from mpcteleop.report.events import ThesisEvent, detect, match
from mpcteleop.sim.trace import Trace


def _trace(f_m: np.ndarray, f_c: np.ndarray) -> Trace:
    n = f_m.shape[0]
    return Trace(
        arrays={"t": np.arange(n) * 1e-3, "f_m": f_m, "f_c": f_c},
        manifest={"params": {"sim": {"tick_s": 1e-3}}},
    )


def test_push_back_and_negative_torque_are_found_at_their_times() -> None:
    n = 20_000
    f_m = np.tile([4.0, 0.0, 0.0], (n, 1))
    f_c = np.zeros((n, 3))
    f_c[5000:5600, 0] = -2.0  # opposing push from 5.0 s
    f_c[5200:5300, 0] = -3.0
    f_c[9000:9400, 2] = -0.2  # right turn from 9.0 s
    f_c[12000:12500, 0] = 2.0  # aligned with the operator: not a push-back
    episodes = detect(_trace(f_m, f_c))
    kinds = [(e.kind, round(e.start_s, 3)) for e in episodes]
    assert kinds == [("push-back", 5.0), ("negative torque", 9.0)]
    assert episodes[0].peak == 3.0 and episodes[1].peak == -0.2


def test_flicker_within_merge_window_is_one_episode() -> None:
    n = 10_000
    f_m = np.tile([4.0, 0.0, 0.0], (n, 1))
    f_c = np.zeros((n, 3))
    for start in (2000, 2400, 2800):
        f_c[start : start + 200, 0] = -1.0
    episodes = detect(_trace(f_m, f_c))
    assert len(episodes) == 1 and episodes[0].start_s == 2.0
    assert abs(episodes[0].end_s - 2.999) < 1e-9


def test_match_respects_kind_and_tolerance() -> None:
    n = 20_000
    f_m = np.tile([4.0, 0.0, 0.0], (n, 1))
    f_c = np.zeros((n, 3))
    f_c[14000:14300, 0] = -2.0
    episodes = detect(_trace(f_m, f_c))
    pairs = match(
        [
            ThesisEvent("push-back", 13.0, ""),
            ThesisEvent("negative torque", 14.0, ""),
            ThesisEvent("push-back", 19.5, ""),
        ],
        episodes,
    )
    assert pairs[0][1] is not None and pairs[0][1].start_s == 14.0
    assert pairs[1][1] is None and pairs[2][1] is None
