"""The signature an output folder carries, and the leftovers of killed commands.

Every folder a command writes holds :data:`SIGNATURE`, a JSON object::

    {"tool": "mpcteleop", "schema": "mpcteleop.output/1", "kind": "run",
     "version": "1.2.0", "entries": ["manifest.json", "metrics.json", "run.png", "trace.npz"]}

``kind`` says which command wrote it (:data:`KINDS`), ``entries`` what it wrote there
(paths relative to the folder, ``/``-separated, a folder ending in ``/``). A command
replaces a folder only when it carries a valid signature of its own kind and holds nothing
but the entries listed: a file a user added, or a folder of another program that happens to
hold a ``manifest.json``, is never deleted. ``version`` is the writer's, for people only.

A command killed mid-write leaves hidden siblings of its target: ``.<name>.tmp-<pid>-<hex>``
(the output being written) and ``.<name>.old-<pid>-<hex>`` (the previous output, moved aside
to be deleted). :func:`clean_leftovers` removes those whose process is gone, at the next
write to the same target.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from . import __version__

__all__ = [
    "KINDS",
    "SCHEMA",
    "SIGNATURE",
    "clean_leftovers",
    "first_foreign",
    "folder_entries",
    "read_signature",
    "signature_text",
]

SIGNATURE = ".mpcteleop-output.json"
SCHEMA = "mpcteleop.output/1"
_TOOL = "mpcteleop"

#: Each kind of output folder: what it holds (for messages) and the command that writes it.
KINDS: dict[str, tuple[str, str]] = {
    "run": ("a run", "mpcteleop simulate"),
    "recording": ("a recording", "mpcteleop drive"),
    "report": ("a report", "mpcteleop reproduce"),
    "segments": ("segments", "mpcteleop lines"),
    "replay": ("a replay", "mpcteleop replay"),
    "bag": ("a bag", "mpcteleop export or simulate --bag"),
    "sweep": ("a sweep", "mpcteleop bench closed-loop"),
}


def folder_entries(folder: Path) -> list[str]:
    """Every entry under ``folder`` but its signature, sorted, relative, folders ending in
    ``/``; symbolic links are entries, never followed."""
    return [rel for rel, _ in _walk(folder, lambda rel: True)]


def _walk(folder: Path, descend: Any, prefix: str = "") -> Iterator[tuple[str, bool]]:
    """(relative path, is a folder) of the entries under ``folder``, depth first in name
    order; a folder's content is walked when ``descend(relative path)`` is true."""
    with os.scandir(folder) as it:
        found = sorted(it, key=lambda e: e.name)
    for entry in found:
        if not prefix and entry.name == SIGNATURE:
            continue
        is_dir = entry.is_dir(follow_symlinks=False)
        rel = prefix + entry.name + ("/" if is_dir else "")
        yield rel, is_dir
        if is_dir and descend(rel):
            yield from _walk(Path(entry.path), descend, rel)


def signature_text(kind: str, entries: list[str]) -> str:
    """The signature of a folder of ``kind`` holding ``entries``, as JSON text."""
    if kind not in KINDS:
        raise ValueError(f"unknown kind of output {kind!r}")
    value = {"tool": _TOOL, "schema": SCHEMA, "kind": kind, "version": __version__,
             "entries": sorted(entries)}  # fmt: skip
    return json.dumps(value, indent=1) + "\n"


def read_signature(folder: Path) -> tuple[dict[str, Any] | None, str]:
    """``folder``'s signature, or None and why it has no valid one (for a message)."""
    path = folder / SIGNATURE
    try:
        value = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None, f"no {SIGNATURE}"
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        return None, f"its {SIGNATURE} cannot be read ({exc})"
    if not isinstance(value, dict) or value.get("tool") != _TOOL:
        return None, f"its {SIGNATURE} is not mpcteleop's"
    if value.get("schema") != SCHEMA:
        return None, f"its {SIGNATURE} has the schema {value.get('schema')!r}, not {SCHEMA!r}"
    entries = value.get("entries")
    if value.get("kind") not in KINDS or not (
        isinstance(entries, list) and all(isinstance(e, str) for e in entries)
    ):
        return None, f"its {SIGNATURE} lacks a known kind or the list of entries"
    return value, ""


def first_foreign(folder: Path, listed: list[str]) -> str | None:
    """The first entry under ``folder`` (in :func:`folder_entries` order) not in ``listed``,
    or None when every entry is listed."""
    known = set(listed)
    for rel, _ in _walk(folder, lambda rel: rel in known):
        if rel not in known:
            return rel
    return None


def _leftover_pattern(name: str) -> re.Pattern[str]:
    return re.compile(rf"\.{re.escape(name)}\.(tmp|old)-(\d+)-[0-9a-f]{{8}}")


def _alive(pid: int) -> bool:
    """Whether process ``pid`` may still run (when in doubt, yes: its files are kept)."""
    if os.name == "nt" or pid <= 0 or pid == os.getpid():
        return True  # Windows' os.kill would end the process, not probe it
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # another user's process (EPERM): alive
        return True
    return True


def clean_leftovers(target: Path) -> list[Path]:
    """Delete the hidden siblings of ``target`` left by killed commands; return them.

    Only names of the form ``.<target name>.tmp|old-<pid>-<8 hex>`` whose process no longer
    runs are touched. A previous output moved aside (``.old-``) by a command killed before
    it renamed its new output into place is put back when ``target`` is missing: the state
    before that command. Errors are ignored (another process may clean at the same time).
    """
    pattern = _leftover_pattern(target.name)
    try:
        with os.scandir(target.parent) as it:
            found = [(m, Path(e.path)) for e in it if (m := pattern.fullmatch(e.name))]
    except OSError:
        return []
    removed = []
    # .old- first ("old" < "tmp"), so that a previous output is restored, not deleted.
    for match, path in sorted(found, key=lambda mp: (mp[0].group(1), mp[1].name)):
        if _alive(int(match.group(2))):
            continue
        if match.group(1) == "old" and not os.path.lexists(target):
            with contextlib.suppress(OSError):
                os.replace(path / target.name, target)
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path, ignore_errors=True)
        else:
            try:
                path.unlink()
            except OSError:
                continue
        removed.append(path)
    return removed
