"""The messages a cockpit page may send, and their validation.

Every message is one JSON object of at most :data:`MAX_MESSAGE_BYTES`, with a ``type``:

- ``{"type": "input", "seq": int, "cursor": [x, y, theta], "clutch": bool, "hidden": bool}``:
  the cursor about the workspace centre [m, m, rad], each axis within the handle's
  half-range; ``seq`` counts the driver's messages (the frames echo it as ``ack``);
- ``{"type": "control", "action": "reset" | "pause" | "resume" | "record" | "stop" | "take"}``
  (``take``: a viewer takes control while no page drives);
- ``{"type": "config", "world": NAME, "assist": NAME}``: either or both, from the lists the
  server's ``hello`` offered.

Anything else (not JSON, ``NaN`` or ``Infinity``, a wrong type, an unknown key, a value out
of range, too large, too frequent) raises :class:`~mpcteleop.errors.ProtocolError` naming
the field; the server replies with it and touches nothing.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Collection
from dataclasses import dataclass
from typing import Any

from ..errors import ProtocolError

__all__ = [
    "CONTROL_ACTIONS",
    "MAX_MESSAGE_BYTES",
    "ConfigMessage",
    "ControlMessage",
    "InputMessage",
    "RateLimiter",
    "parse_message",
]

MAX_MESSAGE_BYTES = 1024  # an input message is about 100 bytes
CONTROL_ACTIONS = ("reset", "pause", "resume", "record", "stop", "take")
_MAX_SEQ = 2**53  # integers JavaScript counts exactly


@dataclass(frozen=True, slots=True)
class InputMessage:
    """An ``input`` message: the driver's cursor, validated.

    Attributes
    ----------
    seq : the driver's message number, in [0, 2^53) (frames echo it as ``ack``)
    cursor : (x [m], y [m], theta [rad]) about the workspace centre, within the half-range
    clutch : whether the driver holds the clutch (indexing)
    hidden : whether the page's tab is hidden (the input then counts as stale)
    """

    seq: int
    cursor: tuple[float, float, float]
    clutch: bool
    hidden: bool


@dataclass(frozen=True, slots=True)
class ControlMessage:
    """A ``control`` message; ``action`` is one of :data:`CONTROL_ACTIONS`."""

    action: str


@dataclass(frozen=True, slots=True)
class ConfigMessage:
    """A ``config`` message: the world and/or the assistance to switch to (None: keep it)."""

    world: str | None
    assist: str | None


Message = InputMessage | ControlMessage | ConfigMessage


def _no_constant(name: str) -> Any:
    raise ProtocolError(f"{name} is not a number JSON allows")


def parse_message(
    data: str | bytes,
    workspace: tuple[float, float, float],
    worlds: Collection[str],
    assists: Collection[str],
) -> Message:
    """The message ``data`` holds, validated (module notes).

    Parameters
    ----------
    data : the WebSocket payload (text; bytes are refused)
    workspace : (3,) handle half-range [m, m, rad], the bound of ``cursor``
    worlds, assists : the names a ``config`` message may choose

    Raises
    ------
    ProtocolError
        Naming what is wrong.
    """
    if isinstance(data, bytes):
        raise ProtocolError("binary messages are not accepted; send JSON text")
    if len(data.encode("utf-8")) > MAX_MESSAGE_BYTES:
        raise ProtocolError(f"message larger than {MAX_MESSAGE_BYTES} bytes")
    try:
        obj = json.loads(data, parse_constant=_no_constant)
    except json.JSONDecodeError as exc:
        raise ProtocolError(f"not JSON: {exc.msg} at {exc.pos}") from None
    except RecursionError:
        raise ProtocolError("nested too deeply") from None
    if not isinstance(obj, dict):
        raise ProtocolError("a message is a JSON object")
    kind = obj.get("type")
    if kind == "input":
        return _input(obj, workspace)
    if kind == "control":
        _keys(obj, {"type", "action"}, {"type", "action"})
        action = obj["action"]
        if action not in CONTROL_ACTIONS:
            raise ProtocolError(f"action {action!r}: one of {', '.join(CONTROL_ACTIONS)}")
        return ControlMessage(action=action)
    if kind == "config":
        _keys(obj, {"type"}, {"type", "world", "assist"})
        world, assist = obj.get("world"), obj.get("assist")
        if world is None and assist is None:
            raise ProtocolError("config: give world, assist or both")
        if world is not None and world not in worlds:
            raise ProtocolError(f"world {_short(world)}: one of {', '.join(worlds)}")
        if assist is not None and assist not in assists:
            raise ProtocolError(f"assist {_short(assist)}: one of {', '.join(assists)}")
        return ConfigMessage(world=world, assist=assist)
    raise ProtocolError(f"type {_short(kind)}: one of input, control, config")


def _input(obj: dict[str, Any], workspace: tuple[float, float, float]) -> InputMessage:
    fields = {"type", "seq", "cursor", "clutch", "hidden"}
    _keys(obj, fields, fields)
    seq = obj["seq"]
    if isinstance(seq, bool) or not isinstance(seq, int) or not 0 <= seq < _MAX_SEQ:
        raise ProtocolError(f"seq {_short(seq)}: an integer in [0, 2^53)")
    cursor = obj["cursor"]
    if not isinstance(cursor, list) or len(cursor) != 3:
        raise ProtocolError("cursor: a list of 3 numbers [x m, y m, theta rad]")
    values: list[float] = []
    for axis, v, bound in zip(("x", "y", "theta"), cursor, workspace, strict=True):
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise ProtocolError(f"cursor {axis} {_short(v)}: a finite number")
        if abs(v) > bound:
            raise ProtocolError(
                f"cursor {axis} {v:g}: outside the workspace [-{bound:g}, {bound:g}]"
            )
        values.append(float(v))
    for flag in ("clutch", "hidden"):
        if not isinstance(obj[flag], bool):
            raise ProtocolError(f"{flag} {_short(obj[flag])}: true or false")
    return InputMessage(
        seq=seq,
        cursor=(values[0], values[1], values[2]),
        clutch=obj["clutch"],
        hidden=obj["hidden"],
    )


def _keys(obj: dict[str, Any], required: set[str], allowed: set[str]) -> None:
    unknown = sorted(set(obj) - allowed)
    if unknown:
        raise ProtocolError(f"{obj['type']}: unknown field {_short(unknown[0])}")
    missing = sorted(required - set(obj))
    if missing:
        raise ProtocolError(f"{obj['type']}: missing field {missing[0]!r}")


def _short(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


class RateLimiter:
    """A token bucket: ``rate_hz`` messages a second on average, bursts of ``burst``.

    The page sends an input every 20 ms (50 Hz, on a timer) and controls now and then; 200 Hz
    with a burst of 100 leaves room for that and refuses a flood.
    """

    def __init__(
        self, rate_hz: float = 200.0, burst: int = 100, clock: Callable[[], float] = time.monotonic
    ) -> None:
        self.rate_hz, self.burst, self._clock = rate_hz, burst, clock
        self._tokens = float(burst)
        self._t = clock()

    def allow(self) -> bool:
        """Whether one more message may pass now (it then uses a token)."""
        now = self._clock()
        self._tokens = min(self.burst, self._tokens + (now - self._t) * self.rate_hz)
        self._t = now
        if self._tokens < 1.0:
            return False
        self._tokens -= 1.0
        return True
