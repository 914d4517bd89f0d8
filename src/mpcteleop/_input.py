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

import hashlib
import json
import math
import os
import tokenize
import zipfile
import zlib
from collections.abc import Hashable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml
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
    "implausible_pose",
    "load_yaml",
    "read_bytes",
    "read_json",
    "read_npz",
    "read_text",
    "sha256_hex",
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
    return decode_text(read_bytes(p), p, encoding)


def read_bytes(path: str | os.PathLike[str]) -> bytes:
    """The bytes of a file; FormatError naming it when it cannot be read."""
    p = Path(path)
    try:
        return p.read_bytes()
    except OSError as exc:
        raise FormatError(p, None, f"cannot read: {exc.strerror or exc}") from None


def first_implausible(values: Sequence[float] | NDArray[Any], limit: float) -> float | None:
    """The first of ``values`` that is not finite or exceeds ``limit`` in magnitude, or None."""
    a = np.asarray(values, dtype=float)
    bad = ~(np.abs(a) <= limit)  # NaN compares False, so it is caught here too
    if not bad.any():
        return None
    return float(a.reshape(-1)[int(np.argmax(bad.reshape(-1)))])


def implausible_pose(x_m: float, y_m: float, theta_rad: float) -> str | None:
    """What is wrong with a pose (x [m], y [m], theta [rad]), or None if it is plausible.

    Every entry finite, the coordinates within :data:`MAX_COORDINATE_M`, the heading within
    :data:`MAX_ANGLE_RAD`: the limits every reader applies to the poses of its files.
    """
    values = (x_m, y_m, theta_rad)
    if not all(math.isfinite(v) for v in values):
        return "every entry must be finite"
    bad = first_implausible((x_m, y_m), MAX_COORDINATE_M)
    if bad is not None:
        return f"the coordinate {bad:g} m is beyond +-{MAX_COORDINATE_M:g} m"
    if abs(theta_rad) > MAX_ANGLE_RAD:
        return f"the heading {math.degrees(theta_rad):g} deg is not a plausible angle"
    return None


def sha256_hex(data: bytes) -> str:
    """The SHA-256 of ``data`` as 64 hex digits (the manifest's fingerprint of an input)."""
    return hashlib.sha256(data).hexdigest()


class _UniqueKeyLoader(yaml.SafeLoader):
    """PyYAML's safe loader, but a key given twice in one mapping is an error.

    YAML 1.2 requires keys to be unique; PyYAML silently keeps the last value, so a
    parameter given twice would quietly lose the first one.
    """

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: dict[Any, int] = {}
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue  # `<<: *base` then own keys: overriding a merged key is legitimate
            key = self.construct_object(key_node, deep=True)
            if not isinstance(key, Hashable):
                continue  # SafeLoader's own error names an unhashable key
            line = key_node.start_mark.line + 1
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    None,
                    None,
                    f"key {key!r} given twice (first on line {seen[key]})",
                    key_node.start_mark,
                )
            seen[key] = line
        return super().construct_mapping(node, deep=deep)


def load_yaml(text: str) -> Any:
    """``yaml.safe_load`` that refuses a key given twice in one mapping.

    Raises
    ------
    yaml.YAMLError
        As ``yaml.safe_load``; a repeated key is a ``MarkedYAMLError`` whose
        ``problem_mark`` is the second occurrence and whose ``problem`` names the key and
        the line of the first.
    """
    return yaml.load(text, Loader=_UniqueKeyLoader)  # a SafeLoader: no arbitrary objects


def read_json(path: str | os.PathLike[str]) -> Any:
    """The JSON document of a file; FormatError naming the file (and line) otherwise."""
    p = Path(path)
    text = read_text(p)
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise FormatError(p, exc.lineno, f"not JSON: {exc.msg}") from None
    except RecursionError:
        raise FormatError(p, None, "not JSON: nested too deeply") from None


def read_npz(path: str | os.PathLike[str]) -> dict[str, NDArray[Any]]:
    """Every array of a ``.npz`` archive, read whole: numbers or text, no pickled objects.

    Raises
    ------
    FormatError
        Naming the file, for a file that cannot be read, is not a numpy archive, holds a
        member that is not a numeric array (a pickled object) or is cut short.
    """
    p = Path(path)
    if not p.is_file():
        raise FormatError(p, None, "no such file")
    try:
        if not zipfile.is_zipfile(p):  # numpy would take the bytes for a pickle
            raise FormatError(p, None, "not a numpy .npz archive (not a zip file)")
        z = np.load(p, allow_pickle=False)
        if not isinstance(z, np.lib.npyio.NpzFile):
            raise FormatError(p, None, "a single numpy array, not a .npz archive")
        with z:
            arrays = {name: np.asarray(z[name]) for name in z.files}
    except FormatError:
        raise
    # A garbage archive surfaces as any of these, from numpy (its header parser tokenises),
    # zipfile (flags it cannot handle) or zlib.
    except (
        OSError,
        ValueError,
        EOFError,
        KeyError,
        SyntaxError,
        NotImplementedError,
        tokenize.TokenError,
        zipfile.BadZipFile,
        zlib.error,
    ) as exc:
        raise FormatError(p, None, f"not a readable numpy .npz archive: {exc}") from None
    except MemoryError:  # a forged header declaring an enormous array
        raise FormatError(p, None, "not a plausible numpy .npz archive (too large)") from None
    for name, a in arrays.items():
        if a.dtype.kind not in "biufUS":  # numbers and text; numpy refused pickled objects
            raise FormatError(p, None, f"array {name!r} has dtype {a.dtype}, not numbers")
    return arrays
