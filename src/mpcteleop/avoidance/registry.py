"""Assistance methods by name, so the CLI and the benchmarks build them the same way."""

from __future__ import annotations

from collections.abc import Callable

from ..errors import ConfigError
from ..params import SystemParams
from .base import Assistance, NoAssistance
from .baselines.cbf import CbfFilter
from .baselines.force_field import ForceField
from .baselines.stop_zones import StopZones

__all__ = ["ASSISTS", "make_assist"]


def _mpc(obstacles: str) -> Callable[[SystemParams], Assistance]:
    def build(params: SystemParams) -> Assistance:
        from .mpc.assistance import MpcAssistance

        return MpcAssistance(params, obstacles=obstacles)

    return build


ASSISTS: dict[str, Callable[[SystemParams], Assistance]] = {
    "none": lambda params: NoAssistance(),
    "mpc-points": _mpc("points"),
    "mpc-lines": _mpc("segments"),
    "force-field": lambda params: ForceField.from_system(params),
    "stop-zones": lambda params: StopZones.from_system(params),
    "cbf": lambda params: CbfFilter.from_system(params),
}


def make_assist(name: str, params: SystemParams) -> Assistance:
    """Build the assistance ``name``: ``none``, ``mpc-points``, ``mpc-lines`` (chapters 4-5),
    or a baseline ``force-field``, ``stop-zones``, ``cbf``."""
    try:
        factory = ASSISTS[name]
    except KeyError:
        raise ConfigError(f"unknown assistance {name!r}; known: {', '.join(ASSISTS)}") from None
    return factory(params)
