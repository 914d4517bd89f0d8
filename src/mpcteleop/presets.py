"""The ``default`` preset: the configuration the project recommends, and why.

``thesis`` (``SystemParams()``) is Tables 6.1 and 6.2 exactly and is what ``reproduce``
runs. ``default`` starts from it and departs where held-out sweeps showed the thesis design
colliding or stalling (THESIS_NOTES E21-E24); each departure is named below with its reason,
and nothing else differs.
"""

from __future__ import annotations

from dataclasses import replace

from .params import SystemParams

__all__ = ["DEFAULT_MARGIN_M", "default_params"]

DEFAULT_MARGIN_M = 0.05  # clearance kept beyond the footprint: sonar noise and a 0.2 s ZOH


def default_params() -> SystemParams:
    """The recommended preset: the thesis with the departures listed in the code.

    Departures
    ----------
    sonar.mode = 'sensor' (E13, E22)
        Echoes are placed from the transducer poses, so obstacle points lie on the walls and
        a radius can be stated against the real footprint; the thesis's centre placement
        leaves holes at convex corners and wall ends.
    mpc.radius_m = robot.radius_m + DEFAULT_MARGIN_M (E22, thesis section 7)
        The collision radius follows the footprint (0.25 m) with a margin, instead of
        0.15 m relative to centre-placed echoes.
    """
    base = SystemParams()
    radius = base.robot.radius_m + DEFAULT_MARGIN_M
    return replace(
        base,
        sonar=replace(base.sonar, mode="sensor"),
        mpc=replace(base.mpc, radius_m=radius),
    )
