"""The project's one error hierarchy.

Expected outcomes of a run (a collision, an infeasible MPC problem) are data in the trace,
never exceptions. These errors are for bad input at the edges: files, configuration, CLI.
"""

from __future__ import annotations

__all__ = [
    "BagError",
    "CacheError",
    "CacheWarning",
    "ConfigError",
    "FormatError",
    "MpcteleopError",
    "ProtocolError",
    "ScenarioError",
]


class MpcteleopError(Exception):
    """Base class of every error the project raises on purpose."""


class ConfigError(MpcteleopError, ValueError):
    """A parameter has a bad value or type, or a configuration has an unknown key."""


class FormatError(MpcteleopError, ValueError):
    """A file could not be parsed; the message names the file and the line."""

    def __init__(self, path: object, line: int | None, message: str) -> None:
        where = f"{path}:{line}" if line is not None else f"{path}"
        super().__init__(f"{where}: {message}")
        self.path = path
        self.line = line


class ScenarioError(MpcteleopError, ValueError):
    """A scenario or world cannot be built as asked (unknown name, missing start pose...)."""


class CacheError(MpcteleopError):
    """The compiled-code cache cannot be used as asked (``mpcteleop compile`` into a folder
    that cannot be written); the message names the folder and the setting that chose it."""


class CacheWarning(RuntimeWarning):
    """The compiled-code cache falls back to another folder, or to compiling in every
    process, because the folder asked for cannot be written."""


class ProtocolError(MpcteleopError, ValueError):
    """A network message (the cockpit's WebSocket) is malformed, too large, too frequent or
    out of range; it is refused with this message and nothing else happens."""


class BagError(MpcteleopError, ValueError):
    """A robot bag cannot be replayed or written as asked: a missing topic, a topic of the
    wrong type, stamps that go back, a truncated file; the message names the bag and the
    topic, or the offset, and the value."""
