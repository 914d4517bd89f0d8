"""Reader of ARIA robot parameter files (``.p``), such as ``p3dx-sh.p`` of the P3-DX.

The format (ARIA's ``ArFileParser``): one ``Keyword value ...`` per line, ``;`` starts a
comment anywhere on a line, ``Section <name>`` opens a section, and keywords are matched
without regard to case. Lengths are in millimetres, angles in degrees, speeds in mm/s and
deg/s. This reader converts to SI, except sonar headings, which stay in degrees so that the
units plug into :class:`mpcteleop.params.SonarParams` unchanged.

Only the keywords this project uses are interpreted, each in its ARIA section:
``RobotRadius``, ``RobotWidth``, ``RobotLength``, ``RobotLengthFront``, ``RobotLengthRear``,
``MaxVelocity`` and ``MaxRVelocity`` in ``General settings``; ``SonarNum`` and
``SonarUnit <i> <x mm> <y mm> <heading deg> [board fields...]`` in ``Sonar parameters``.
Every other line is ignored, as ARIA ignores keywords it has no handler for (this also skips
the wrapped continuation lines of long comments that real files contain). A malformed line
of a known keyword, a value that is not finite, or one beyond a generous plausibility bound
(10 m for a length, 100 m/s, 360 degrees for a sonar heading), raises
:class:`~mpcteleop.errors.FormatError` naming the file and line.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import dataclass

from .._input import read_text
from ..errors import FormatError

__all__ = ["AriaRobot", "parse_robot_params", "read_robot_params"]

SonarUnitTuple = tuple[float, float, float]
_Fail = Callable[[str], FormatError]

_GENERAL = "general settings"
_SONAR = "sonar parameters"


def _mm(value: float) -> float:
    # Division (not multiplication by 1e-3) gives the double nearest to the decimal in metres.
    return value / 1000.0


# Plausibility bounds, in the file's units: far above any ARIA robot (a Seekur is 1.4 m long
# and drives at 2 m/s), so a value beyond one is corrupt or in another unit, not a robot.
_MAX_SIZE_MM = 1.0e4  # 10 m
_MAX_SPEED_MM_S = 1.0e5  # 100 m/s
_MAX_TURN_DEG_S = 1.0e5  # ~280 turns a second
_MAX_HEADING_DEG = 360.0  # a sonar heading is one direction, within a turn either way

# keyword (lower case) -> (conversion to SI, zero allowed, largest value in the file's unit)
_SCALARS: dict[str, tuple[Callable[[float], float], bool, float]] = {
    "robotradius": (_mm, False, _MAX_SIZE_MM),
    "robotwidth": (_mm, False, _MAX_SIZE_MM),
    "robotlength": (_mm, False, _MAX_SIZE_MM),
    "robotlengthfront": (_mm, True, _MAX_SIZE_MM),
    "robotlengthrear": (_mm, True, _MAX_SIZE_MM),
    "maxvelocity": (_mm, False, _MAX_SPEED_MM_S),
    "maxrvelocity": (math.radians, False, _MAX_TURN_DEG_S),
}
_REQUIRED = ("robotradius", "robotwidth", "robotlength", "maxvelocity", "maxrvelocity")
_SPELLING = {
    "robotradius": "RobotRadius",
    "robotwidth": "RobotWidth",
    "robotlength": "RobotLength",
    "maxvelocity": "MaxVelocity",
    "maxrvelocity": "MaxRVelocity",
}


@dataclass(frozen=True, slots=True, kw_only=True)
class AriaRobot:
    """The parts of an ARIA robot parameter file the project uses, in SI units.

    Attributes
    ----------
    radius_m : ``RobotRadius`` [m]
    width_m : ``RobotWidth`` [m]
    length_m : ``RobotLength`` [m]
    length_front_m : ``RobotLengthFront`` [m], from the rotation centre to the front; half
        of ``length_m`` when absent or 0, as in ARIA
    length_rear_m : ``RobotLengthRear`` [m], likewise
    max_speed_m_s : ``MaxVelocity`` [m/s]
    max_turn_rate_rad_s : ``MaxRVelocity`` [rad/s]
    sonar_units : ``SonarUnit`` lines ordered by index, each ``(x [m], y [m], heading
        [deg])`` in the robot frame (x forward, y left, heading counter-clockwise)
    """

    radius_m: float
    width_m: float
    length_m: float
    length_front_m: float
    length_rear_m: float
    max_speed_m_s: float
    max_turn_rate_rad_s: float
    sonar_units: tuple[SonarUnitTuple, ...]


def read_robot_params(path: str | os.PathLike[str]) -> AriaRobot:
    """Read an ARIA robot parameter file.

    Parameters
    ----------
    path : the ``.p`` file

    Returns
    -------
    The robot, in SI units (sonar headings in degrees).

    Raises
    ------
    FormatError
        A known keyword has a malformed, non-finite or implausible value, a required
        keyword is missing, the sonar units are inconsistent (duplicate or missing indices,
        ``SonarNum`` disagreeing), or the file cannot be read or is binary.
    """
    # ARIA reads bytes, and its files come from Windows editors: Latin-1 decodes them all.
    text = read_text(path, encoding="latin-1")
    return parse_robot_params(text, source=path)


def parse_robot_params(text: str, source: object = "<string>") -> AriaRobot:
    """Parse the text of an ARIA robot parameter file; ``source`` names it in errors.

    See :func:`read_robot_params`.
    """
    scalars: dict[str, float] = {}
    units: dict[int, tuple[int, SonarUnitTuple]] = {}  # index -> (line, unit)
    sonar_num: tuple[int, int] | None = None  # (line, value)
    section = ""
    for line_no, raw in enumerate(text.splitlines(), start=1):
        tokens = raw.split(";", 1)[0].split()
        if not tokens:
            continue
        key = tokens[0].lower()
        args = tokens[1:]

        def fail(message: str, line: int = line_no) -> FormatError:
            return FormatError(source, line, message)

        if key == "section":
            section = " ".join(args).lower()
        elif section == _GENERAL and key in _SCALARS:
            if key in scalars:
                raise fail(f"{tokens[0]} given twice in section 'General settings'")
            to_si, zero_ok, limit = _SCALARS[key]
            value = _one_number(tokens[0], args, fail)
            if value < 0 or (value == 0 and not zero_ok):
                raise fail(f"{tokens[0]} must be {'>= 0' if zero_ok else '> 0'}, got {value}")
            if value > limit:
                raise fail(f"{tokens[0]} {value:g} is beyond the plausible {limit:g}")
            scalars[key] = to_si(value)
        elif section == _SONAR and key == "sonarnum":
            if sonar_num is not None:
                raise fail("SonarNum given twice")
            count = _integer(tokens[0], _one_token(tokens[0], args, fail), fail)
            sonar_num = (line_no, count)
        elif section == _SONAR and key == "sonarunit":
            index, unit = _sonar_unit(args, fail)
            if index in units:
                raise fail(f"SonarUnit {index} given twice (first on line {units[index][0]})")
            units[index] = (line_no, unit)

    for key in _REQUIRED:
        if key not in scalars:
            raise FormatError(source, None, f"missing {_SPELLING[key]} in 'General settings'")
    missing = sorted(set(range(len(units))) - set(units))
    if missing:
        first_extra = min(i for i in units if i >= len(units))
        raise FormatError(
            source,
            units[first_extra][0],
            f"SonarUnit indices must be 0..{len(units) - 1}: {missing[0]} is missing",
        )
    if sonar_num is not None and sonar_num[1] != len(units):
        raise FormatError(
            source, sonar_num[0], f"SonarNum {sonar_num[1]} but {len(units)} SonarUnit lines"
        )
    half = scalars["robotlength"] / 2.0
    return AriaRobot(
        radius_m=scalars["robotradius"],
        width_m=scalars["robotwidth"],
        length_m=scalars["robotlength"],
        length_front_m=scalars.get("robotlengthfront") or half,
        length_rear_m=scalars.get("robotlengthrear") or half,
        max_speed_m_s=scalars["maxvelocity"],
        max_turn_rate_rad_s=scalars["maxrvelocity"],
        sonar_units=tuple(units[i][1] for i in range(len(units))),
    )


def _one_token(name: str, args: list[str], fail: _Fail) -> str:
    if len(args) != 1:
        raise fail(f"{name} takes one value, got {len(args)}")
    return args[0]


def _number(name: str, token: str, fail: _Fail) -> float:
    try:
        value = float(token)
    except ValueError:
        raise fail(f"{name}: {token!r} is not a number") from None
    if not math.isfinite(value):
        raise fail(f"{name}: {token!r} is not finite")
    return value


def _integer(name: str, token: str, fail: _Fail) -> int:
    try:
        value = int(token)
    except ValueError:
        raise fail(f"{name}: {token!r} is not an integer") from None
    if value < 0:
        raise fail(f"{name} must be >= 0, got {value}")
    return value


def _one_number(name: str, args: list[str], fail: _Fail) -> float:
    return _number(name, _one_token(name, args, fail), fail)


def _sonar_unit(args: list[str], fail: _Fail) -> tuple[int, SonarUnitTuple]:
    """``SonarUnit <i> <x mm> <y mm> <heading deg> [board fields...]`` -> (i, (x, y, h))."""
    if len(args) < 4:
        raise fail(f"SonarUnit needs <index> <x mm> <y mm> <heading deg>, got {len(args)} values")
    index = _integer("SonarUnit index", args[0], fail)
    x_mm, y_mm, heading_deg = (_number("SonarUnit", t, fail) for t in args[1:4])
    for name, value, limit in (("x", x_mm, _MAX_SIZE_MM), ("y", y_mm, _MAX_SIZE_MM),
                               ("heading", heading_deg, _MAX_HEADING_DEG)):  # fmt: skip
        if abs(value) > limit:
            raise fail(f"SonarUnit {index} {name} {value:g} is beyond the plausible +-{limit:g}")
    return index, (_mm(x_mm), _mm(y_mm), heading_deg)
