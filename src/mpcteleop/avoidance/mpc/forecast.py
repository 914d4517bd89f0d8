"""Operator force forecast over the MPC horizon, (4.7) [thesis]; see E15.

The thesis extrapolates the hand force "linearly based on previous measurements". Here a
least-squares line is fitted, per axis, to the samples within ``window_s`` of the newest
one and evaluated at ``t + i T_s``, i = 1..k; ``hold`` keeps the last sample (so does a
window with a single sample). The forecast is then clipped elementwise to ``[-bound, bound]``.

E15, as the MPC uses it: the prediction and the cost use the forecast bounded by
:func:`forecast_bound` (the larger of the force threshold and the largest force seen in the
window: a line extrapolated 1 s ahead cannot run away), while the force constraint (4.13)
uses it clipped to the threshold, so that the zero command always meets (4.13) and a
forecast beyond the device's range cannot make the problem infeasible by itself.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

from ..._jit import jit
from ...geometry import FloatArray

__all__ = ["forecast_and_bound", "forecast_bound", "forecast_force", "history_needed_s"]


def history_needed_s(window_s: float) -> float:
    """Span of force history the loop must keep for the forecast [s] (the fit window)."""
    return window_s


@jit
def _forecast_kernel(
    t_s: float, times: FloatArray, f: FloatArray, step_s: float, window_s: float, hold: bool,
    threshold: FloatArray, out: FloatArray, bound: FloatArray,
) -> None:  # fmt: skip
    """Least-squares line per axis through the recent finite samples, at t + i T_s (4.7).

    out (k, 3) receives the forecast clipped to ``[-bound, bound]``; bound (3,)
    ``max(threshold, max |f|)`` (E15).
    """
    k = out.shape[0]
    last = -np.inf
    for j in range(times.shape[0]):
        if math.isfinite(times[j]) and math.isfinite(f[j, 0] + f[j, 1] + f[j, 2]):
            last = max(last, times[j])
    n, st, sf, stt = 0, 0.0, np.zeros(3), 0.0
    sft, fl = np.zeros(3), np.zeros(3)
    for a in range(3):
        bound[a] = threshold[a]
    # Times are taken relative to the newest sample: sums of raw t and t^2 would cancel
    # about 13 digits an hour into a run (a 0.2 s window at t = 3600 s).
    for j in range(times.shape[0]):
        tj = times[j]
        if not (math.isfinite(tj) and math.isfinite(f[j, 0] + f[j, 1] + f[j, 2])):
            continue
        if tj < last - window_s:
            continue
        rel = tj - last
        n += 1
        st += rel
        stt += rel * rel
        for a in range(3):
            sf[a] += f[j, a]
            sft[a] += f[j, a] * rel
            bound[a] = max(bound[a], abs(f[j, a]))
            if tj == last:
                fl[a] = f[j, a]
    for i in range(k):
        for a in range(3):
            out[i, a] = 0.0 if n == 0 else fl[a]
    tm = st / max(n, 1)
    spread = stt - n * tm * tm
    if n >= 2 and not hold and spread > 1e-12:
        for a in range(3):
            slope = (sft[a] - tm * sf[a]) / spread  # [N/s]
            for i in range(k):
                out[i, a] = sf[a] / n + (t_s - last + step_s * (i + 1) - tm) * slope
    for i in range(k):
        for a in range(3):
            out[i, a] = min(max(out[i, a], -bound[a]), bound[a])


def forecast_and_bound(
    t_s: float, force_t_s: FloatArray, force: FloatArray, *, horizon_steps: int,
    step_s: float, window_s: float, mode: Literal["linear", "hold"], threshold: FloatArray,
) -> tuple[FloatArray, FloatArray]:  # fmt: skip
    """The forecast (4.7) clipped to :func:`forecast_bound`, and that bound; E15.

    Returns
    -------
    f_hat : (k, 3) [N, N, N m]
    bound : (3,)
    """
    times = np.ascontiguousarray(force_t_s, dtype=float).reshape(-1)
    f = np.ascontiguousarray(force, dtype=float).reshape(-1, 3)
    out, bound = np.empty((horizon_steps, 3)), np.empty(3)
    th = np.ascontiguousarray(threshold, dtype=float)
    _forecast_kernel(t_s, times, f, step_s, window_s, mode == "hold", th, out, bound)
    return out, bound


def forecast_bound(
    force_t_s: FloatArray, force: FloatArray, window_s: float, threshold: FloatArray
) -> FloatArray:
    """Elementwise bound of the forecast: ``max(threshold, max |f| in the window)`` (3,); E15."""
    return forecast_and_bound(
        0.0, force_t_s, force, horizon_steps=1, step_s=0.0, window_s=window_s, mode="hold",
        threshold=threshold,
    )[1]  # fmt: skip


def forecast_force(
    t_s: float,
    force_t_s: FloatArray,
    force: FloatArray,
    *,
    horizon_steps: int,
    step_s: float,
    window_s: float,
    mode: Literal["linear", "hold"] = "linear",
    bound: FloatArray | None = None,
) -> FloatArray:
    """Forecast f_m at ``t + i T_s``, i = 1..k: (4.7) [thesis]; see E15.

    Parameters
    ----------
    t_s : the time of the solve [s]
    force_t_s : (K,) sample times [s], increasing
    force : (K, 3) hand forces [N, N, N m]
    horizon_steps : k
    step_s : T_s [s]
    window_s : samples within ``window_s`` of the newest one enter the fit [s]
    mode : 'linear' (least-squares line) or 'hold' (last sample)
    bound : (3,) clip the forecast to ``[-bound, bound]`` (None: no clipping)

    Returns
    -------
    (k, 3) forecast forces; zeros when there is no sample. Non-finite samples are ignored.
    """
    inf = np.full(3, np.inf)
    out, _ = forecast_and_bound(
        t_s, force_t_s, force, horizon_steps=horizon_steps, step_s=step_s, window_s=window_s,
        mode=mode, threshold=inf,
    )  # fmt: skip
    if bound is not None:
        b = np.asarray(bound, dtype=float)
        out = np.clip(out, -b, b)
    return out
