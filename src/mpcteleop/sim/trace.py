"""The trace of a run: columnar arrays of every signal plus a manifest.

Saved as ``trace.npz`` (arrays) and ``manifest.json`` (resolved parameters, seed, version,
scenario). Per-tick arrays have length N (one row per 1 ms tick); sonar arrays have one row
per sweep (M); MPC arrays one row per solve (S).

Per tick: ``t`` (N,) [s]; ``x_s``, ``xd_s`` (N, 3) slave pose and velocity; ``x_m`` (N, 3)
master pose as the controller uses it (handle + indexing offset); ``x_h`` (N, 3) handle pose;
``f_m`` (N, 3) hand force; ``f_c`` (N, 3) felt force (3.24); ``c_d`` (N, 3) autonomous
command applied; ``qd_s_des`` (N, 2) commanded (v, omega); ``collision`` (N,) contact;
``clutch`` (N,) indexing held; ``hold`` (N,) why the robot was held; ``monitor`` (N,) the
share of the commanded forward speed the collision monitor let through (1: not limited;
:mod:`mpcteleop.avoidance.monitor`); ``clearance`` (N,) footprint-to-nearest-wall distance [m].
Per sweep: ``sonar_t`` (M,), ``sonar_range`` (M, 8) +inf for no echo and NaN for no reading
(REP 117), ``sonar_points`` (M, 8, 2) world frame. Per solve: ``mpc_t``, ``mpc_status``,
``mpc_solve_ms``, ``mpc_active_constraints``, ``mpc_predicted`` (S, k, 3). World: ``walls``
(W, 4), ``path`` (K, 2) if any, ``segments`` (L, 4) the final segment stack if segments were
mapped.

:meth:`Trace.load` checks what it reads, so that a consumer (``export``, ``lines``) never
meets garbage: the archive must be a numpy ``.npz`` of numbers holding every signal above
with its shape (per-tick arrays of one length, ``t`` finite and non-decreasing, sweep and
solve times finite and within the run), and ``manifest.json``, if present, a JSON object;
anything else is a :class:`~mpcteleop.errors.FormatError` naming the file and the signal.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._input import read_json, read_npz
from ..errors import FormatError
from ..outputs import json_text

__all__ = ["Trace"]

# The shape of every signal a saved trace must hold: "N" ticks, "M" sweeps, "S" solves,
# "U" transducers, "k" horizon steps, "W" walls; a number is a fixed size.
_SHAPES: dict[str, tuple[str | int, ...]] = {
    "t": ("N",),
    **{name: ("N", 3) for name in ("x_s", "xd_s", "x_m", "x_h", "f_m", "f_c")},
    "qd_s_des": ("N", 2),
    "collision": ("N",),
    "clutch": ("N",),
    "clearance": ("N",),
    "sonar_t": ("M",),
    "sonar_range": ("M", "U"),
    "sonar_points": ("M", "U", 2),
    "mpc_t": ("S",),
    "mpc_status": ("S",),
    "mpc_solve_ms": ("S",),
    "mpc_active_constraints": ("S",),
    "mpc_predicted": ("S", "k", 3),
    "walls": ("W", 4),
}
# Signals later versions added or that only some runs have: checked when present.
_OPTIONAL: dict[str, tuple[str | int, ...]] = {
    "c_d": ("N", 3),
    "hold": ("N",),
    "path": ("K", 2),
    "segments": ("L", 4),
}


@dataclass
class Trace:
    """Arrays keyed by signal name, and the manifest describing how they were made."""

    arrays: dict[str, np.ndarray]
    manifest: dict[str, Any] = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.arrays[name]
        except KeyError:
            raise KeyError(f"trace has no signal {name!r}; it has {sorted(self.arrays)}") from None

    def __contains__(self, name: object) -> bool:
        return name in self.arrays

    @property
    def dt_s(self) -> float:
        """The simulation tick [s] (``sim.tick_s`` of the manifest's parameters)."""
        return float(self.manifest["params"]["sim"]["tick_s"])

    def save(self, directory: str | Path) -> Path:
        """Write ``trace.npz`` and ``manifest.json`` into ``directory`` (created if needed)."""
        out = Path(directory)
        out.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(out / "trace.npz", allow_pickle=False, **self.arrays)
        (out / "manifest.json").write_text(json_text(self.manifest), encoding="utf-8")
        return out

    @classmethod
    def load(cls, directory: str | Path) -> Trace:
        """Read a trace written by :meth:`save` (a directory, or its ``trace.npz``).

        Raises
        ------
        FormatError
            Naming ``trace.npz`` or ``manifest.json`` and what is wrong (module notes).
        """
        path = Path(directory)
        if path.suffix == ".npz":
            path = path.parent
        npz = path / "trace.npz"
        if not npz.is_file():
            raise FormatError(npz, None, "no trace here")
        arrays = read_npz(npz)
        _check_signals(arrays, npz)
        manifest_path = path / "manifest.json"
        manifest: dict[str, Any] = {}
        if manifest_path.is_file():
            data = read_json(manifest_path)
            if not isinstance(data, dict):
                raise FormatError(manifest_path, None, "not a run manifest (not a JSON object)")
            manifest = data
        return cls(arrays=arrays, manifest=manifest)


def _check_signals(arrays: dict[str, np.ndarray], source: Path) -> None:
    """Every signal of :data:`_SHAPES` present with its shape, sizes agreeing across them."""
    missing = sorted(set(_SHAPES) - set(arrays))
    if missing:
        raise FormatError(source, None, f"not a run's trace: no signal(s) {missing}")
    sizes: dict[str, tuple[int, str]] = {}  # size letter -> (size, first signal with it)
    for name, shape in (*_SHAPES.items(), *_OPTIONAL.items()):
        if name not in arrays:
            continue
        got = arrays[name].shape
        if arrays[name].dtype.kind not in "biuf":
            raise FormatError(
                source, None, f"signal {name!r} holds {arrays[name].dtype}, not numbers"
            )
        if len(got) != len(shape):
            raise FormatError(source, None, f"signal {name!r} has shape {got}, expected {shape}")
        for dim, want in zip(got, shape, strict=True):
            if isinstance(want, int):
                if dim != want:
                    raise FormatError(
                        source, None, f"signal {name!r} has shape {got}, expected {shape}"
                    )
                continue
            size, first = sizes.setdefault(want, (dim, name))
            if dim != size:
                raise FormatError(
                    source,
                    None,
                    f"signal {name!r} has shape {got}, expected {shape} with {want} = {size} "
                    f"(as {first!r} has)",
                )
    t = arrays["t"]
    if not (np.isfinite(t).all() and (np.diff(t) >= 0).all()):
        raise FormatError(source, None, "signal 't' is not finite and non-decreasing")
    for name in ("sonar_t", "mpc_t"):
        times = arrays[name]
        inside = times.size == 0 or (t.size > 0 and t[0] <= times.min() and times.max() <= t[-1])
        if not (np.isfinite(times).all() and inside):
            raise FormatError(source, None, f"signal {name!r} holds times outside the run's 't'")
