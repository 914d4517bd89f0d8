"""The project's one error hierarchy.

Expected outcomes of a run (a collision, an infeasible MPC problem) are data in the trace,
never exceptions. These errors are for bad input at the edges: files, configuration, CLI.

Every class pickles with its message and attributes (a sweep's worker process sends its
errors back to the parent; an error that does not unpickle there breaks the whole pool).
Warnings derive from :class:`MpcteleopWarning`; the command line prints them as
``mpcteleop: warning: ...``.
"""

from __future__ import annotations

__all__ = [
    "BagError",
    "CacheError",
    "CacheWarning",
    "ConfigError",
    "FormatError",
    "InputWarning",
    "MpcteleopError",
    "MpcteleopWarning",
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
        self.message = message

    def __reduce__(self) -> tuple[type[FormatError], tuple[object, int | None, str]]:
        # The default rebuilds from ``args`` (one string): that fails for three parameters.
        return (type(self), (self.path, self.line, self.message))


class ScenarioError(MpcteleopError, ValueError):
    """A scenario or world cannot be built as asked (unknown name, missing start pose...)."""


class CacheError(MpcteleopError):
    """The compiled-code cache cannot be used as asked (``mpcteleop compile`` into a folder
    that cannot be written); the message names the folder and the setting that chose it."""


class MpcteleopWarning(Warning):
    """Base class of every warning the project gives on purpose."""


class InputWarning(MpcteleopWarning, UserWarning):
    """An input was read, but looks incomplete or empty (a map cut short inside its LINES
    section, a map without walls): the run goes on, and the user is told."""


class CacheWarning(MpcteleopWarning, RuntimeWarning):
    """The compiled-code cache falls back to another folder, or to compiling in every
    process, because the folder asked for cannot be written."""


class ProtocolError(MpcteleopError, ValueError):
    """A network message (the cockpit's WebSocket) is malformed, too large, too frequent or
    out of range; it is refused with this message and nothing else happens."""


class BagError(MpcteleopError, ValueError):
    """A robot bag cannot be replayed or written as asked: a missing topic, a topic of the
    wrong type, stamps that go back, a truncated file; the message names the bag and the
    topic, or the offset, and the value."""
