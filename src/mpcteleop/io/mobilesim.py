"""Reader and writer of MobileSim / ARIA ``.map`` files, in SI units.

The format (ARIA's ArMap): a first line ``2D-Map`` (or ``2D-Map-Ex...``), then header lines
``Key: values`` such as ``LineMinPos: x y``, ``NumLines: n`` and
``Cairn: Kind x y theta "description" ICON "name" [extra numbers]``, then sections opened by a
line holding one word: ``LINES`` with one ``x1 y1 x2 y2`` wall per line and ``DATA`` with one
``x y`` laser point per line. Lengths are millimetres and cairn headings degrees. Blank lines
and ``;`` comments are skipped, unknown header keys and unknown sections are ignored (ARIA
does the same). :class:`~mpcteleop.errors.FormatError`, with the line number, is raised for
a malformed row of LINES or DATA or a malformed Cairn; for a coordinate that is not finite
or lies beyond :data:`~mpcteleop._input.MAX_COORDINATE_M` (10 km, 1e7 mm); for a
``NumLines`` or ``NumPoints`` header that disagrees with the rows of its section (a file cut
short loses walls silently otherwise); and for a file that is not UTF-8 text. Without a
``NumLines`` header a cut cannot be proved, so a file that ends inside its LINES section (no
DATA or other section after it, as every map ARIA writes has) is read with an
:class:`~mpcteleop.errors.InputWarning`, as is a map without any wall.
"""

from __future__ import annotations

import math
import os
import shlex
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .._input import MAX_ANGLE_RAD, MAX_COORDINATE_M, first_implausible, read_text
from ..errors import FormatError, InputWarning
from ..geometry import FloatArray

__all__ = ["Cairn", "MobileSimMap", "parse_map", "read_map", "write_map"]

Cairn = tuple[str, float, float, float, str]  # (kind, x [m], y [m], theta [rad], name)

_MM = 1e-3
_MAX_MM = MAX_COORDINATE_M / _MM
# Header keys that declare the number of rows of a section: key -> (section, what a row is).
_COUNTS = {"NumLines:": ("LINES", "walls"), "NumPoints:": ("DATA", "points")}


@dataclass(frozen=True, slots=True)
class MobileSimMap:
    """A MobileSim map in SI units, world frame.

    Attributes
    ----------
    lines : (M, 4) walls ``x1, y1, x2, y2`` [m]
    points : (N, 2) laser points of the DATA section [m]
    home : the first ``RobotHome`` cairn as (x [m], y [m], theta [rad]), or None
    cairns : every cairn as (kind, x [m], y [m], theta [rad], name), in file order
    line_numbers : the line of the file that holds each wall (M,), 1-based; empty for a map
        not read from a file
    """

    lines: FloatArray = field(default_factory=lambda: np.zeros((0, 4)))
    points: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    home: tuple[float, float, float] | None = None
    cairns: list[Cairn] = field(default_factory=list)
    line_numbers: tuple[int, ...] = ()


def read_map(path: str | os.PathLike[str]) -> MobileSimMap:
    """Read a ``.map`` file; see the module notes for the format."""
    p = Path(path)
    return parse_map(read_text(p), source=p)


def _numbers(
    tokens: list[str], n: int, what: str, source: object, lineno: int, coords: int | None = None
) -> list[float]:
    """``n`` finite numbers, the first ``coords`` (all: None) coordinates [mm] in the world."""
    if len(tokens) != n:
        raise FormatError(source, lineno, f"{what} needs {n} numbers, got {len(tokens)}")
    try:
        values = [float(t) for t in tokens]
    except ValueError:
        raise FormatError(source, lineno, f"{what} has a non-numeric value: {tokens}") from None
    if not all(math.isfinite(v) for v in values):
        raise FormatError(source, lineno, f"{what} has a non-finite value: {tokens}")
    bad = first_implausible(values[:coords], _MAX_MM)
    if bad is not None:
        raise FormatError(
            source, lineno, f"{what} has the coordinate {bad:g} mm, beyond +-{_MAX_MM:g} mm"
        )
    return values


def _count(rest: str, key: str, source: object, lineno: int) -> int:
    """The row count a ``NumLines:`` or ``NumPoints:`` header declares."""
    try:
        value = int(rest.strip())
    except ValueError:
        raise FormatError(
            source, lineno, f"{key} wants one integer, got {rest.strip()!r}"
        ) from None
    if value < 0:
        raise FormatError(source, lineno, f"{key} must be >= 0, got {value}")
    return value


def _cairn(rest: str, source: object, lineno: int) -> Cairn:
    try:
        tok = shlex.split(rest, posix=True)
    except ValueError as exc:
        raise FormatError(source, lineno, f"malformed Cairn: {exc}") from None
    if len(tok) < 4:
        raise FormatError(source, lineno, "Cairn needs a kind, x, y and theta")
    x, y, th = _numbers(tok[1:4], 3, "Cairn", source, lineno, coords=2)
    if abs(math.radians(th)) > MAX_ANGLE_RAD:
        raise FormatError(source, lineno, f"Cairn heading {th:g} deg is not a plausible angle")
    name = tok[6] if len(tok) > 6 else (tok[4] if len(tok) > 4 else "")
    return (tok[0], x * _MM, y * _MM, math.radians(th), name)


def _check_counts(
    declared: dict[str, tuple[int, int]], rows: dict[str, int], source: object
) -> None:
    """Each declared count (value, header line) must equal the rows of its section."""
    for key, (value, lineno) in declared.items():
        section, what = _COUNTS[key]
        if rows[section] != value:
            raise FormatError(
                source,
                lineno,
                f"{key} {value} declared, but the {section} section holds {rows[section]} "
                f"{what}: the file is cut short or the count is wrong",
            )


def _warn_if_incomplete(
    walls: int, declared: dict[str, tuple[int, int]], last_section: str, source: object
) -> None:
    """An :class:`InputWarning` for a map that may have lost walls unseen (module notes)."""
    if walls == 0:
        warnings.warn(
            f"{source}: the map has no walls (its LINES section is empty or missing)",
            InputWarning,
            stacklevel=3,
        )
    elif last_section == "LINES" and "NumLines:" not in declared:
        warnings.warn(
            f"{source}: the file ends inside its LINES section, with no NumLines header to "
            f"check it against: it may be cut short ({walls} walls read)",
            InputWarning,
            stacklevel=3,
        )


def parse_map(text: str, source: object = "<string>") -> MobileSimMap:
    """Parse the text of a ``.map`` file; ``source`` names it in errors and warnings.

    Warns
    -----
    InputWarning
        For a map without walls, or one that ends inside LINES without a ``NumLines``
        header (it may be cut short).
    """
    raw = text.splitlines()
    first = next((i for i, s in enumerate(raw) if s.strip() and not s.lstrip().startswith(";")),
                 None)  # fmt: skip
    if first is None or not raw[first].strip().startswith("2D-Map"):
        raise FormatError(source, 1 if first is None else first + 1, "not a 2D-Map file")
    lines: list[list[float]] = []
    line_numbers: list[int] = []
    points: list[list[float]] = []
    cairns: list[Cairn] = []
    declared: dict[str, tuple[int, int]] = {}  # count header -> (value, line)
    section = ""
    for lineno, line in enumerate(raw[first + 1 :], start=first + 2):
        s = line.split(";", 1)[0].strip()
        if not s:
            continue
        head = s.split(None, 1)
        rest = head[1] if len(head) > 1 else ""
        if len(head) == 1 and head[0].isalpha() and head[0].isupper():
            section = head[0]  # LINES, DATA, or a section of a newer format we skip
            continue
        if section == "LINES":
            lines.append(_numbers(s.split(), 4, "a LINES row", source, lineno))
            line_numbers.append(lineno)
        elif section == "DATA":
            points.append(_numbers(s.split(), 2, "a DATA row", source, lineno))
        elif section == "" and head[0] == "Cairn:":
            cairns.append(_cairn(rest, source, lineno))
        elif section == "" and head[0] in _COUNTS:
            if head[0] in declared:
                first_line = declared[head[0]][1]
                raise FormatError(
                    source, lineno, f"{head[0]} given twice (first on line {first_line})"
                )
            declared[head[0]] = (_count(rest, head[0], source, lineno), lineno)
        elif section == "" and not head[0].endswith(":"):
            raise FormatError(source, lineno, f"expected a 'Key:' header line, got {s[:40]!r}")
    _check_counts(declared, {"LINES": len(lines), "DATA": len(points)}, source)
    _warn_if_incomplete(len(lines), declared, section, source)
    home = next(((c[1], c[2], c[3]) for c in cairns if c[0] == "RobotHome"), None)
    return MobileSimMap(
        lines=np.array(lines, dtype=float).reshape(-1, 4) * _MM,
        points=np.array(points, dtype=float).reshape(-1, 2) * _MM,
        home=home,
        cairns=cairns,
        line_numbers=tuple(line_numbers),
    )


def _mm(v: float) -> str:
    mm = v / _MM
    r = round(mm)
    return str(int(r)) if abs(mm - r) < 1e-9 else format(mm, ".10g")


def write_map(m: MobileSimMap, path: str | os.PathLike[str]) -> None:
    """Write ``m`` as a ``.map`` file that :func:`read_map` (and MobileSim) reads back.

    Coordinates are written in millimetres, integers where they are whole; the header's
    bounding boxes and counts are computed from the data.
    """
    out = ["2D-Map"]
    if m.points.shape[0]:
        lo, hi = m.points.min(axis=0), m.points.max(axis=0)
        out.append(f"MinPos: {_mm(lo[0])} {_mm(lo[1])}")
        out.append(f"MaxPos: {_mm(hi[0])} {_mm(hi[1])}")
    out.append(f"NumPoints: {m.points.shape[0]}")
    if m.lines.shape[0]:
        ends = m.lines.reshape(-1, 2)
        lo, hi = ends.min(axis=0), ends.max(axis=0)
        out.append(f"LineMinPos: {_mm(lo[0])} {_mm(lo[1])}")
        out.append(f"LineMaxPos: {_mm(hi[0])} {_mm(hi[1])}")
    out.append(f"NumLines: {m.lines.shape[0]}")
    for kind, x, y, th, name in m.cairns:
        label = name.replace('"', "'")
        deg = format(math.degrees(th), ".10g")
        out.append(f'Cairn: {kind} {_mm(x)} {_mm(y)} {deg} "" ICON "{label}"')
    out.append("LINES")
    out.extend(" ".join(_mm(v) for v in row) for row in m.lines)
    out.append("DATA")
    out.extend(" ".join(_mm(v) for v in row) for row in m.points)
    Path(path).write_text("\n".join(out) + "\n", encoding="utf-8")
