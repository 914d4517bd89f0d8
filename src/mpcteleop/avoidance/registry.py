"""Assistance methods by name, so the CLI and the benchmarks build them the same way."""

from __future__ import annotations

from collections.abc import Callable

from ..errors import ConfigError
from ..params import SystemParams
from .base import Assistance, NoAssistance
from .baselines.cbf import CbfFilter
from .baselines.force_field import ForceField
from .baselines.stop_zones import StopZones

__all__ = ["ASSISTS", "make_assist", "register_assist"]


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


def register_assist(
    name: str, factory: Callable[[SystemParams], Assistance], *, replace: bool = False
) -> None:
    """Make ``factory`` the assistance ``name`` for :func:`make_assist`, the sweeps and every
    command run in this process, beside the built-in ones.

    ``factory`` builds the assistance from the run's parameters; the result follows the
    :class:`~.base.Assistance` protocol (``name``, ``obstacles``, ``reset``, ``warmup``,
    ``step``). A sweep's worker processes see it when the module that registers it is
    imported there too (as a spawned worker imports the main module).

    Raises
    ------
    ConfigError
        When ``name`` is taken (unless ``replace``), is not a plain word (letters, digits,
        ``-``, ``_``; ``@`` and ``~`` carry the preset in sweeps), or ``factory`` is not
        callable.
    """
    if not (name and name.replace("-", "").replace("_", "").isalnum()):
        raise ConfigError(f"assistance name {name!r}: letters, digits, '-' and '_' only")
    if not callable(factory):
        raise ConfigError(f"assistance {name!r}: the factory {factory!r} is not callable")
    if name in ASSISTS and not replace:
        raise ConfigError(f"assistance {name!r} exists; pass replace=True to replace it")
    ASSISTS[name] = factory


def make_assist(name: str, params: SystemParams) -> Assistance:
    """Build the assistance ``name``: ``none``, ``mpc-points``, ``mpc-lines`` (chapters 4-5),
    or a baseline ``force-field``, ``stop-zones``, ``cbf``."""
    try:
        factory = ASSISTS[name]
    except KeyError:
        raise ConfigError(f"unknown assistance {name!r}; known: {', '.join(ASSISTS)}") from None
    return factory(params)
