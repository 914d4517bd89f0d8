"""Record MPC problems (observations and parameters) to ``.npz`` and read them back.

A recording is what :class:`.mpc.MpcAssistance` saw at a sequence of solves of one run, in
order (an *episode*: consecutive problems, so that benchmarks warm-start as the loop does),
with the :class:`~mpcteleop.params.SystemParams` and the obstacle model. Ragged fields
(force history, points, segments) are stored concatenated with offsets; parameters as the
JSON of :func:`mpcteleop.config.params_to_dict`. Files are plain numpy archives without
pickles (``allow_pickle=False``).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from .._input import read_npz
from ..avoidance.base import Observation
from ..config import params_from_mapping, params_to_dict
from ..errors import FormatError
from ..geometry import FloatArray
from ..params import SystemParams

__all__ = ["Recording", "load_problems", "save_problems"]

FORMAT_VERSION = 1


@dataclass(frozen=True, slots=True)
class Recording:
    """Recorded problems: observations in solve order, the parameters and obstacle model."""

    observations: list[Observation]
    params: SystemParams
    obstacles: Literal["points", "segments"]


def _ragged(arrays: Sequence[FloatArray], cols: int) -> tuple[FloatArray, np.ndarray]:
    parts = [np.asarray(a, dtype=float).reshape(-1, cols) for a in arrays]
    offsets = np.cumsum([0] + [p.shape[0] for p in parts]).astype(np.int64)
    data = np.vstack(parts) if parts else np.zeros((0, cols))
    return data, offsets


def save_problems(
    path: str | Path,
    observations: Sequence[Observation],
    params: SystemParams,
    obstacles: Literal["points", "segments"],
) -> Path:
    """Write the observations (in solve order) with their parameters to ``path`` (.npz)."""
    obs = list(observations)
    ft, ft_off = _ragged([o.force_t_s for o in obs], 1)
    f, f_off = _ragged([o.force for o in obs], 3)
    pts, pts_off = _ragged([o.points for o in obs], 2)
    segs, segs_off = _ragged([o.segments for o in obs], 4)
    meta = {
        "version": FORMAT_VERSION,
        "obstacles": obstacles,
        "params": params_to_dict(params),
    }
    out = Path(path)
    with out.open("wb") as fh:
        np.savez_compressed(
            fh,
            meta=np.array(json.dumps(meta)),
            t_s=np.array([o.t_s for o in obs], dtype=float),
            x_s=np.array([np.asarray(o.x_s, float) for o in obs]).reshape(-1, 3),
            xd_s=np.array([np.asarray(o.xd_s, float) for o in obs]).reshape(-1, 3),
            force_t_s=ft[:, 0],
            force_t_off=ft_off,
            force=f,
            force_off=f_off,
            points=pts,
            points_off=pts_off,
            segments=segs,
            segments_off=segs_off,
        )
    return out


def load_problems(path: str | Path) -> Recording:
    """Read a recording written by :func:`save_problems`.

    Raises
    ------
    FormatError
        If the file is not such a recording (naming the file and what is wrong).
    """
    p = Path(path)
    data = read_npz(p)  # FormatError for any archive numpy, zipfile or zlib cannot read
    try:
        meta = json.loads(str(data["meta"]))
        if meta.get("version") != FORMAT_VERSION:
            raise FormatError(p, None, f"unsupported version {meta.get('version')!r}")
        kind = meta["obstacles"]
        if kind not in ("points", "segments"):
            raise FormatError(p, None, f"bad obstacle model {kind!r}")
        params = params_from_mapping(meta["params"])
        n = data["t_s"].shape[0]

        def part(name: str, i: int) -> FloatArray:
            off = data[f"{name}_off" if name != "force_t_s" else "force_t_off"]
            return np.array(data[name][off[i] : off[i + 1]], dtype=float)

        observations = [
            Observation(
                t_s=float(data["t_s"][i]),
                x_s=np.array(data["x_s"][i], dtype=float),
                xd_s=np.array(data["xd_s"][i], dtype=float),
                force_t_s=part("force_t_s", i),
                force=part("force", i),
                points=part("points", i),
                segments=part("segments", i),
            )
            for i in range(n)
        ]
    except KeyError as exc:
        raise FormatError(p, None, f"missing field {exc.args[0]!r}") from None
    return Recording(observations=observations, params=params, obstacles=kind)
