"""Operator force forecast (4.7) and its bounds (E15)."""

from __future__ import annotations

import numpy as np

from mpcteleop.avoidance.mpc.forecast import forecast_and_bound, forecast_bound, forecast_force

STEPS = np.arange(1, 6) * 0.2


def test_exact_on_linear_data() -> None:
    t = np.linspace(-0.3, 0.0, 31)
    f = np.stack([2 + 3 * t, -1 + 0.5 * t, 0.1 * t], axis=1)
    out = forecast_force(0.0, t, f, horizon_steps=5, step_s=0.2, window_s=0.2)
    expected = np.stack([2 + 3 * STEPS, -1 + 0.5 * STEPS, 0.1 * STEPS], axis=1)
    assert np.allclose(out, expected, atol=1e-12)


def test_only_the_window_is_fitted() -> None:
    """A kink older than the window does not bend the line."""
    t = np.linspace(-1.0, 0.0, 101)
    f = np.zeros((t.size, 3))
    f[:, 0] = np.where(t < -0.5, 10.0, 1.0 + 2.0 * t)
    out = forecast_force(0.0, t, f, horizon_steps=5, step_s=0.2, window_s=0.3)
    assert np.allclose(out[:, 0], 1.0 + 2.0 * STEPS)


def test_hold_and_degenerate_histories() -> None:
    t = np.linspace(-0.2, 0.0, 5)
    f = np.outer(t, [1.0, 2.0, 3.0]) + 1.0
    held = forecast_force(0.0, t, f, horizon_steps=3, step_s=0.2, window_s=0.2, mode="hold")
    assert np.allclose(held, f[-1])
    one = forecast_force(0.0, t[-1:], f[-1:], horizon_steps=3, step_s=0.2, window_s=0.2)
    assert np.allclose(one, f[-1])
    none = forecast_force(0.0, np.zeros(0), np.zeros((0, 3)), horizon_steps=3, step_s=0.2,
                          window_s=0.2)  # fmt: skip
    assert np.array_equal(none, np.zeros((3, 3)))
    bad = f.copy()
    bad[2] = np.nan
    kept = forecast_force(0.0, t, bad, horizon_steps=3, step_s=0.2, window_s=0.2)
    assert np.all(np.isfinite(kept))
    assert np.allclose(kept, 1.0 + np.outer(STEPS[:3], [1.0, 2.0, 3.0]))


def test_extrapolation_is_bounded_by_the_threshold_or_the_history() -> None:
    """E15: a steep ramp extrapolated 1 s ahead stays within max(threshold, |f| seen)."""
    t = np.linspace(-0.2, 0.0, 21)
    f = np.stack([30.0 * (t + 0.2), np.zeros_like(t), np.zeros_like(t)], axis=1)  # to 6 N
    thr = np.array([5.0, 5.0, 2.0])
    out, bound = forecast_and_bound(0.0, t, f, horizon_steps=5, step_s=0.2, window_s=0.2,
                                    mode="linear", threshold=thr)  # fmt: skip
    assert np.allclose(bound, [6.0, 5.0, 2.0])
    assert np.allclose(bound, forecast_bound(t, f, 0.2, thr))
    assert np.all(np.abs(out) <= bound + 1e-12)
    assert out[-1, 0] == 6.0  # the line would reach 36 N
