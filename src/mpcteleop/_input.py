"""What every reader of an input file shares: strict text decoding and plausibility limits.

A reader turns bytes from outside into numbers the simulation trusts, so every reader checks
the same things the same way: the file is UTF-8 text (a binary file or another encoding is
named, with its line and byte offset, instead of being decoded into garbage), every number
is finite, and every physical quantity lies in a range a real robot world can have. A value
outside that range is corrupt (``1e300``) or in the wrong unit (millimetres read as metres
multiply by 1000); it is cheaper to say so at the line that holds it than after a whole run.

The limits are deliberately generous: they exist to catch garbage, not to judge a world.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import FormatError

__all__ = [
    "MAX_ANGLE_RAD",
    "MAX_COORDINATE_M",
    "MAX_FORCE_N",
    "MAX_RANGE_M",
    "MAX_REPLAY_TIME_S",
    "MAX_TORQUE_N_M",
    "decode_text",
    "first_implausible",
    "read_text",
]

MAX_COORDINATE_M = 1.0e4
"""Largest ``|x|`` or ``|y|`` of a wall end, map point or pose [m]: 10 km.

The largest buildings are about 1 km across and the outdoor logs of the field (the Radish
campus logs, a Seekur's ARIA map) span a few hundred metres to a few km; ten kilometres
leaves room for all of them. Beyond it a value is a unit error or corrupt, and the float64
resolution there (2e-12 m) is still far below any sensor's."""

MAX_ANGLE_RAD = 1.0e4
"""Largest ``|theta|`` of a pose or beam angle [rad], about 1600 turns.

Odometry headings may be unwrapped over a long run, so the bound is not one turn; past it
``cos`` and ``sin`` still work but the value is corrupt, not a heading."""

MAX_RANGE_M = MAX_COORDINATE_M
"""Largest ``|range|`` of a laser beam [m]: no beam reaches beyond the world it measures.

Ranges at or beyond a scan's own maximum range (81.91 m for a SICK LMS) are no echo, and
they stay so; only values past this bound are rejected as corrupt."""

MAX_FORCE_N = 1.0e3
"""Largest ``|f_x|``, ``|f_y|`` of a recorded hand force [N]: about the weight of 100 kg.

A hand on a haptic handle (rated 5 N, Table 6.1) pushes with tens of newtons at most; a
kilonewton is a recording in millinewtons or a corrupt value."""

MAX_TORQUE_N_M = 1.0e2
"""Largest ``|tau|`` of a recorded hand torque [N m]: a wrist turns a handle with a few N m."""

MAX_REPLAY_TIME_S = 86_400.0
"""Latest time of a replayed force sample [s]: one day after the start of the run.

Replay times count from the start of the run (t = 0); larger values are absolute clock
stamps or milliseconds, which would replay the first sample for the whole run."""


def decode_text(data: bytes, source: object, encoding: str = "utf-8-sig") -> str:
    """Decode ``data`` as text, UTF-8 by default (an optional byte-order mark is dropped).

    Raises
    ------
    FormatError
        Naming ``source``, the line and the byte offset of a NUL byte (a binary file) or of
        the first byte that does not decode.
    """
    nul = data.find(b"\x00")
    if nul >= 0:
        line = data.count(b"\n", 0, nul) + 1
        raise FormatError(source, line, f"binary data, not text (a NUL byte at byte offset {nul})")
    try:
        return data.decode(encoding)
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise FormatError(
            source,
            line,
            f"not {exc.encoding.upper()} text (byte 0x{data[exc.start]:02x} at byte offset "
            f"{exc.start}); save the file as UTF-8",
        ) from None


def read_text(path: str | os.PathLike[str], encoding: str = "utf-8-sig") -> str:
    """Read a text file; see :func:`decode_text`.

    Raises
    ------
    FormatError
        The file cannot be read, is binary or does not decode; the message names the file.
    """
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise FormatError(p, None, f"cannot read: {exc.strerror or exc}") from None
    return decode_text(data, p, encoding)


def first_implausible(values: Sequence[float] | NDArray[Any], limit: float) -> float | None:
    """The first of ``values`` that is not finite or exceeds ``limit`` in magnitude, or None."""
    a = np.asarray(values, dtype=float)
    bad = ~(np.abs(a) <= limit)  # NaN compares False, so it is caught here too
    if not bad.any():
        return None
    return float(a.reshape(-1)[int(np.argmax(bad.reshape(-1)))])
