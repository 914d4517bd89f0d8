"""The lines of a CARMEN log, one message at a time, each checked against its exact layout.

The public reader is :mod:`mpcteleop.io.carmen`; this module turns one line into one typed
message or a :class:`~mpcteleop.errors.FormatError` naming the file, the line and the field.
Every message type has a fixed number of fields once its counts are known (CARMEN writes
them with ``fprintf``), so a line is checked for its exact field count: one field too many
or too few shifts every field after it, and a pose would be read from the wrong columns.
"""

from __future__ import annotations

import gzip
import math
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._input import MAX_ANGLE_RAD, MAX_COORDINATE_M, MAX_RANGE_M, first_implausible
from ..errors import FormatError
from ..geometry import FloatArray

__all__ = ["READ_ERRORS", "Line", "Scan", "flaser_angles", "lines", "odom", "scan"]

# Message types this reader interprets; every other line is skipped unread.
_KNOWN = frozenset({b"PARAM", b"ODOM", b"FLASER", b"ROBOTLASER1"})
# What a corrupt or truncated gzip stream raises while it is read.
READ_ERRORS = (OSError, EOFError, zlib.error)

_FLASER = "n r_1..r_n x y theta odom_x odom_y odom_theta ipc_timestamp ipc_hostname logger_ts"
_ROBOTLASER1 = (
    "7 laser fields, n r_1..r_n n_rem rem_1..rem_n_rem, laser pose, robot pose, "
    "5 motion fields, ipc_timestamp ipc_hostname logger_ts"
)
_ODOM = "x y theta tv rv accel ipc_timestamp ipc_hostname logger_ts"


def flaser_angles(n: int) -> FloatArray:
    """Beam angles (n,) [rad] of an n-beam FLASER scan, CARMEN's SICK convention."""
    if n in (180, 181):
        start, step = -math.pi / 2, math.radians(1.0)
    elif n in (360, 361):
        start, step = -math.pi / 2, math.radians(0.5)
    elif n in (400, 401):
        start, step = -math.radians(50.0), math.radians(0.25)
    else:
        start, step = -math.pi / 2, math.pi / max(n - 1, 1)
    return start + step * np.arange(n)


def _raw_lines(path: Path) -> Iterator[bytes]:
    with path.open("rb") as raw:
        gz = raw.read(2) == b"\x1f\x8b"
    with gzip.open(path, "rb") if gz else path.open("rb") as fh:
        yield from fh


def lines(path: Path) -> Iterator[tuple[int, list[str]]]:
    """(line number, tokens) of every line of a known message type, plain or gzip.

    A NUL byte anywhere means a binary file. Only the lines of known message types are
    decoded, strictly as UTF-8: the others (comments, messages of other programs) are not
    this reader's to judge, and may hold free text in any encoding.

    Raises
    ------
    FormatError
        A NUL byte, or a known line that is not UTF-8, naming the line and the byte offset
        (in the decompressed text, for a gzip log).
    """
    offset = 0
    for lineno, raw in enumerate(_raw_lines(path), start=1):
        start, offset = offset, offset + len(raw)
        nul = raw.find(b"\x00")
        if nul >= 0:
            raise FormatError(
                path, lineno, f"binary data, not text (a NUL byte at byte offset {start + nul})"
            )
        head = raw.split(None, 1)
        if not head or head[0] not in _KNOWN:
            continue
        try:
            text = raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            at = start + exc.start
            raise FormatError(
                path, lineno, f"not UTF-8 text (byte 0x{raw[exc.start]:02x} at byte offset {at})"
            ) from None
        yield lineno, text.split()


class Line:
    """Checked numeric access to the tokens of one line, failing with the file and line."""

    def __init__(self, path: Path, lineno: int, tok: list[str]) -> None:
        self.path, self.lineno, self.tok = path, lineno, tok

    def fail(self, msg: str) -> FormatError:
        """An error naming the file, the line and the message type."""
        return FormatError(self.path, self.lineno, f"{self.tok[0]}: {msg}")

    def need(self, n: int) -> None:
        """At least ``n`` tokens, to read a count further on."""
        if len(self.tok) < n:
            raise self.fail(f"expected at least {n} fields, got {len(self.tok)}")

    def exactly(self, n: int, layout: str) -> None:
        """Exactly ``n`` tokens, the message name included; ``layout`` names the fields."""
        if len(self.tok) != n:
            raise self.fail(f"expected {n} fields ({layout}), got {len(self.tok)}")

    def floats(self, a: int, b: int) -> FloatArray:
        """Tokens ``a`` to ``b - 1`` as finite numbers."""
        self.need(b)
        try:
            values = np.array([float(t) for t in self.tok[a:b]], dtype=float)
        except ValueError:
            raise self.fail(f"non-numeric value among fields {a}..{b - 1}") from None
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size:
            i = int(bad[0])
            raise self.fail(f"field {a + i} is not finite: {self.tok[a + i]!r}")
        return values

    def int_at(self, i: int) -> int:
        """Token ``i`` as a count >= 0."""
        self.need(i + 1)
        try:
            v = int(self.tok[i])
        except ValueError:
            raise self.fail(f"field {i} must be an integer, got {self.tok[i]!r}") from None
        if v < 0:
            raise self.fail(f"field {i} must be >= 0, got {v}")
        return v

    def pose(self, v: FloatArray, what: str) -> FloatArray:
        """``v`` as a plausible pose (x [m], y [m], theta [rad])."""
        bad = first_implausible(v[:2], MAX_COORDINATE_M)
        if bad is not None:
            raise self.fail(f"{what} coordinate {bad:g} m is beyond +-{MAX_COORDINATE_M:g} m")
        if abs(v[2]) > MAX_ANGLE_RAD:
            raise self.fail(f"{what} heading {v[2]:g} rad is not a plausible angle")
        return v

    def ranges(self, r: FloatArray) -> FloatArray:
        """``r`` as plausible ranges [m]; the no-echo cut is the caller's."""
        bad = first_implausible(r, MAX_RANGE_M)
        if bad is not None:
            raise self.fail(f"range {bad:g} m is beyond +-{MAX_RANGE_M:g} m")
        return r


@dataclass(frozen=True, slots=True)
class Scan:
    """One laser message: its line, time [s], poses, ranges [m], beam angles [rad]."""

    lineno: int
    time_s: float
    pose: FloatArray
    odom_pose: FloatArray
    ranges_m: FloatArray
    angles_rad: FloatArray
    max_range_m: float | None  # ROBOTLASER1 states its own; FLASER does not


def _flaser(ln: Line) -> Scan:
    n = ln.int_at(1)
    ln.exactly(n + 11, f"{n} ranges: FLASER {_FLASER}")
    v = ln.floats(2, n + 9)  # ranges, pose, odometry pose, ipc timestamp
    ln.floats(n + 10, n + 11)  # logger timestamp: numeric, or the layout is not FLASER's
    return Scan(
        lineno=ln.lineno,
        time_s=float(v[n + 6]),
        pose=ln.pose(v[n : n + 3], "pose"),
        odom_pose=ln.pose(v[n + 3 : n + 6], "odometry pose"),
        ranges_m=ln.ranges(v[:n]),
        angles_rad=flaser_angles(n),
        max_range_m=None,
    )


def _robotlaser1(ln: Line) -> Scan:
    head = ln.floats(2, 8)  # start fov res max_range accuracy remission_mode
    n = ln.int_at(8)
    nrem = ln.int_at(9 + n)
    ln.exactly(n + nrem + 24, f"{n} ranges, {nrem} remissions: {_ROBOTLASER1}")
    ranges = ln.ranges(ln.floats(9, 9 + n))
    ln.floats(10 + n, 10 + n + nrem)  # remissions: unused, but part of the layout
    tail = ln.floats(10 + n + nrem, 22 + n + nrem)
    ln.floats(23 + n + nrem, 24 + n + nrem)  # logger timestamp
    bad = first_implausible(head[:3], MAX_ANGLE_RAD)
    if bad is not None:
        raise ln.fail(f"beam angle {bad:g} rad is not a plausible angle")
    if not 0.0 < head[3] <= MAX_RANGE_M:
        raise ln.fail(f"max_range must be in (0, {MAX_RANGE_M:g}] m, got {head[3]:g}")
    return Scan(
        lineno=ln.lineno,
        time_s=float(tail[11]),
        pose=ln.pose(tail[0:3], "laser pose"),
        odom_pose=ln.pose(tail[3:6], "robot pose"),
        ranges_m=np.where(ranges >= head[3], np.nan, ranges),  # its own max range
        angles_rad=head[0] + head[2] * np.arange(n),
        max_range_m=float(head[3]),
    )


def scan(ln: Line) -> Scan:
    """The FLASER or ROBOTLASER1 message of ``ln``."""
    return _flaser(ln) if ln.tok[0] == "FLASER" else _robotlaser1(ln)


def odom(ln: Line) -> FloatArray:
    """An ODOM message as (7,): x y theta tv rv accel ipc_timestamp."""
    ln.exactly(10, f"ODOM {_ODOM}")
    v = ln.floats(1, 8)
    ln.floats(9, 10)
    ln.pose(v[:3], "pose")
    return v
