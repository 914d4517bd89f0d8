"""The obstacle model at given instants, rebuilt by feeding recorded sweeps to the mapper.

The loop keeps only the final segment stack in the trace; what the assistance saw at each
solve is recovered by running the same mapper block over the same sweeps at the same poses
(the mapper is deterministic), which is also what a replay of a robot bag does. Within an
instant the order is the loop's: the sweeps stamped at or before it are pushed first
(sense before avoid).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import numpy as np

from ..geometry import FloatArray
from ..mapping.adapters import make_obstacle_model
from ..params import SystemParams

__all__ = ["model_timeline"]


def model_timeline(
    kind: str,
    params: SystemParams,
    sweep_ns: np.ndarray,
    sweeps_world: Sequence[FloatArray],
    sweep_poses: FloatArray,
    query_ns: np.ndarray,
) -> Iterator[tuple[FloatArray, FloatArray]]:
    """Yield ``(points (P, 2), segments (S, 4))`` [m, world] at each of ``query_ns``; the
    same array objects while no sweep arrives.

    Parameters
    ----------
    kind : the assistance's obstacle model, 'points', 'segments' or 'none' (nothing mapped)
    sweep_ns : (M,) sweep stamps [ns], non-decreasing
    sweeps_world : M arrays (U, 2) of echoes in the world frame [m], NaN for no echo
    sweep_poses : (M, 3) robot pose at each sweep (where the beams started)
    query_ns : (Q,) instants [ns], non-decreasing
    """
    mapper = make_obstacle_model(kind, params)
    if mapper is not None:
        mapper.warmup()
    model: tuple[FloatArray, FloatArray] = (np.zeros((0, 2)), np.zeros((0, 4)))
    j = 0
    for q in query_ns:
        pushed = False
        while j < len(sweep_ns) and sweep_ns[j] <= q:
            if mapper is not None:
                mapper.push(sweeps_world[j], sweep_poses[j])
                pushed = True
            j += 1
        if pushed and mapper is not None:
            # Only a sweep changes the model: between sweeps the same arrays are yielded
            # again (solves outpace sweeps ten to one), which consumers may cache on.
            model = (mapper.points(), mapper.segments())
        yield model
