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
Per sweep: ``sonar_t`` (M,), ``sonar_range`` (M, 8) NaN for no echo, ``sonar_points``
(M, 8, 2) world frame. Per solve: ``mpc_t``, ``mpc_status``, ``mpc_solve_ms``,
``mpc_active_constraints``, ``mpc_predicted`` (S, k, 3). World: ``walls`` (W, 4), ``path``
(K, 2) if any, ``segments`` (L, 4) the final segment stack if segments were mapped.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import FormatError
from ..outputs import json_text

__all__ = ["Trace"]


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
        """Read a trace written by :meth:`save` (a directory, or its ``trace.npz``)."""
        path = Path(directory)
        if path.suffix == ".npz":
            path = path.parent
        npz = path / "trace.npz"
        if not npz.is_file():
            raise FormatError(npz, None, "no trace here")
        with np.load(npz) as data:
            arrays = {k: data[k] for k in data.files}
        manifest_path = path / "manifest.json"
        manifest: dict[str, Any] = {}
        if manifest_path.is_file():
            try:
                manifest = json.loads(manifest_path.read_text())
            except json.JSONDecodeError as exc:
                raise FormatError(manifest_path, exc.lineno, exc.msg) from None
        return cls(arrays=arrays, manifest=manifest)
