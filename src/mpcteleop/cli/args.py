"""Options and argument types every command shares, so a bad value reads the same anywhere.

The types raise :class:`argparse.ArgumentTypeError`: argparse then exits with code 2 and a
message naming the option and the value (``argument --seed: must be a non-negative
integer, got '-1'``). Checks that need the parameters (a duration against the tick) are
done by the commands after loading them, with :class:`~mpcteleop.errors.ConfigError`.
"""

from __future__ import annotations

import argparse
import math

from .._input import implausible_pose
from ..config import DEFAULT_PRESET, PRESETS, load_params, preset
from ..errors import ConfigError
from ..params import SystemParams

__all__ = [
    "add_force_option",
    "add_params_options",
    "finite_float",
    "non_negative_int",
    "params_from_args",
    "positive_int",
    "preset_name",
    "share",
    "start_pose",
]


def finite_float(text: str) -> float:
    """A finite number (argparse's ``float`` accepts 'nan' and 'inf')."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return value


def _integer(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None


def share(text: str) -> float:
    """A share in [0, 1] (of the cases that carry a fault...)."""
    value = finite_float(text)
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"must be a share in [0, 1], got {text!r}")
    return value


def non_negative_int(text: str) -> int:
    """An integer >= 0 (seeds: numpy's generators reject negative seeds)."""
    value = _integer(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be a non-negative integer, got {text!r}")
    return value


def positive_int(text: str) -> int:
    """An integer >= 1 (counts of runs, episodes, scans)."""
    value = _integer(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text!r}")
    return value


def start_pose(text: str) -> tuple[float, float, float]:
    """``X,Y,THETA_DEG`` [m, m, deg] as (x [m], y [m], theta [rad]), checked as a file's
    poses are (:func:`mpcteleop._input.implausible_pose`: finite, within 10 km, a plausible
    heading). Whether the footprint fits there is checked with the world."""
    parts = text.split(",")
    try:
        x, y, theta_deg = (float(v) for v in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"wants X,Y,THETA_DEG (metres, metres, degrees), got {text!r}"
        ) from None
    if not all(math.isfinite(v) for v in (x, y, theta_deg)):
        raise argparse.ArgumentTypeError(f"X, Y and THETA_DEG must be finite, got {text!r}")
    problem = implausible_pose(x, y, math.radians(theta_deg))
    if problem is not None:
        raise argparse.ArgumentTypeError(f"{problem}, got {text!r}")
    return (x, y, math.radians(theta_deg))


def preset_name(text: str) -> str:
    """A name :func:`mpcteleop.config.preset` knows: one of :data:`~mpcteleop.config.PRESETS`,
    or a variant of one it builds (``default~LEVER``, for ablations)."""
    try:
        preset(text)
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def add_params_options(
    parser: argparse.ArgumentParser,
    default: str = DEFAULT_PRESET,
    preset_help: str = "parameter preset",
) -> None:
    """Add ``--preset NAME`` (:data:`~mpcteleop.config.PRESETS`) and ``--params FILE``."""
    parser.add_argument(
        "--preset",
        type=preset_name,
        default=default,
        metavar="{" + ",".join(sorted(PRESETS)) + "}",
        help=f"{preset_help} (default {default})",
    )
    parser.add_argument(
        "--params", help="a TOML or YAML parameter file overriding the chosen preset"
    )


def params_from_args(args: argparse.Namespace, name: str | None = None) -> SystemParams:
    """The parameters ``--preset`` (or the preset ``name``) and ``--params`` ask for."""
    base = preset(name if name is not None else args.preset)
    return load_params(args.params, base) if args.params else base


def add_force_option(parser: argparse.ArgumentParser, what: str) -> None:
    """Add ``--force``: replace an existing output (``what`` names it in the help)."""
    parser.add_argument("--force", action="store_true", help=f"replace an existing {what}")
