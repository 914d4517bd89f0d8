"""mpcteleop: model-predictive collision avoidance for teleoperated mobile robots.

A faithful simulation of the thesis "Model-predictive Collision Avoidance in Teleoperation of
Mobile Robots" (Salmanipour & Sirouspour, 2013): a human drives a P3-DX through a planar
haptic device under the Malysz-Sirouspour mixed teleoperation framework, and an MPC adds the
smallest corrective command that keeps the robot clear of obstacles seen by its sonars.

The public face, for use from Python (``examples/`` shows each)::

    import mpcteleop
    params = mpcteleop.preset("default")             # or "thesis" (Tables 6.1, 6.2)
    spec = mpcteleop.RunSpec(scenario="corridor", assist="mpc-lines", duration_s=10.0)
    trace = mpcteleop.simulate(spec, params)         # every tick's signals and a manifest
    print(mpcteleop.run_metrics(trace)["collisions"])

- :func:`preset`, :class:`RunSpec`, :func:`simulate`: a run as ``mpcteleop simulate``
  makes it;
- :func:`make_assist`, :func:`register_assist`: the assistance methods by name, and a new
  one plugged in beside them (anything with the :class:`Assistance` protocol);
- :class:`World`, :func:`load_world`: walls, start and goal, built or read from a file;
- :class:`Trace`, :func:`run_metrics`: what a run recorded, and its ``metrics.json``.

The names are imported on first use, so ``import mpcteleop`` stays cheap.
"""

from __future__ import annotations

import importlib
from importlib.metadata import PackageNotFoundError, version
from typing import Any

try:
    __version__ = version("mpcteleop")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

_PUBLIC = {
    "Assistance": "avoidance.base",
    "Observation": "avoidance.base",
    "AssistCommand": "avoidance.base",
    "make_assist": "avoidance.registry",
    "register_assist": "avoidance.registry",
    "preset": "config",
    "RunSpec": "sim.session",
    "simulate": "sim.session",
    "World": "sim.world",
    "load_world": "sim.world",
    "Trace": "sim.trace",
    "run_metrics": "report.metrics",
}

__all__ = ["__version__", *_PUBLIC]


def __getattr__(name: str) -> Any:
    """Import a public name on first use (module notes)."""
    module = _PUBLIC.get(name)
    if module is None:
        raise AttributeError(f"module 'mpcteleop' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
