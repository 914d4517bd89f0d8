"""Output folders and files: checked before any work, then written whole or not at all.

Every command that writes results goes through this module, so that a folder holds either a
complete run or nothing new, and an interruption, a full disk or a bug mid-write never
leaves a new trace beside an old run's figure:

- :func:`output_dir` checks the target before the work starts (not a file; an existing
  output folder only with ``--force``, and only one this command wrote: see below; the
  parent writable), yields a temporary sibling folder (``.<name>.tmp-<pid>-<random>``, same
  parent, so the final rename stays on one file system) to write into, signs it and renames
  it into place when the block ends without error;
- :func:`output_file` does the same for one file (a temporary file in the same folder,
  then :func:`os.replace`);
- :func:`write_text_atomic` replaces a file's content in one step;
- :func:`json_text` is the project's one JSON writer: non-finite numbers become ``null``
  (JSON has no NaN or Infinity; readers other than Python reject them) and numpy scalars
  become plain numbers.

The signature (:mod:`mpcteleop._signature`) is what makes a folder replaceable: a hidden
``.mpcteleop-output.json`` naming the tool, the schema, the kind of output and every entry
the command wrote. A non-empty folder without a valid one of the command's kind, or holding
an entry it does not list, is never replaced, ``--force`` or not (a folder that merely holds
a ``manifest.json`` may be a browser extension). Leftover temporary siblings of a killed
command are deleted at the next write to the same target, once their process is gone.

Errors a user can fix (the target is a file, holds another kind of folder or a foreign
entry, already holds an output without ``--force``, cannot be created) are
:class:`~mpcteleop.errors.ConfigError` naming the option, the path and the entry.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import secrets
import shutil
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ._signature import (
    KINDS,
    SIGNATURE,
    clean_leftovers,
    first_foreign,
    folder_entries,
    read_signature,
    signature_text,
)
from .errors import ConfigError

__all__ = [
    "check_output_dir",
    "json_safe",
    "json_text",
    "output_dir",
    "output_file",
    "require_signature",
    "write_signature",
    "write_text_atomic",
]


def json_safe(value: Any) -> Any:
    """``value`` with every non-finite float replaced by None and numpy values made plain.

    Mappings become dicts, tuples, lists and arrays become lists; other values are returned
    unchanged (so :func:`json.dumps` still rejects what it cannot write).
    """
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    return value


def json_text(value: Any, indent: int | None = 2) -> str:
    """``value`` as JSON text ending in a newline (one line when ``indent`` is None).

    Raises
    ------
    TypeError
        For a value JSON cannot hold (a set, an arbitrary object).
    """
    text = json.dumps(json_safe(value), indent=indent, allow_nan=False)
    return text + "\n"


def _sibling(target: Path, tag: str, make: Callable[[Path], Any]) -> Path:
    """Create a new hidden sibling ``.<name>.<tag>-<pid>-<random>`` of ``target`` with ``make``.

    Not :mod:`tempfile`: its folders and files are private (modes 0700 and 0600), and an
    output must get the permissions of any file the user creates (the umask's).
    """
    while True:
        path = target.parent / f".{target.name}.{tag}-{os.getpid()}-{secrets.token_hex(4)}"
        try:
            make(path)
        except FileExistsError:
            continue
        return path


def _new_file(path: Path) -> None:
    os.close(os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666))


def write_text_atomic(path: str | Path, text: str) -> None:
    """Replace the content of ``path`` by ``text`` in one step (readers see old or new)."""
    target = Path(path)
    clean_leftovers(target)
    tmp = _sibling(target, "tmp", _new_file)
    try:
        with tmp.open("w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def _absolute(path: str | Path) -> Path:
    # abspath, not resolve: '--out .' and '--out a/../b' get a real name to rename onto,
    # while a symlink given as --out stays the thing that is replaced.
    return Path(os.path.abspath(path))


def _make_parent(target: Path, option: str) -> None:
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(
            f"{option} {target}: cannot create the folder {target.parent}: {exc.strerror}"
        ) from None


def _reserve(target: Path, option: str, make: Callable[[Path], Any]) -> Path:
    """The temporary sibling the output is written to; creating it proves the folder is
    writable before any work is done."""
    _make_parent(target, option)
    try:
        return _sibling(target, "tmp", make)
    except OSError as exc:
        raise ConfigError(
            f"{option} {target}: cannot write in {target.parent}: {exc.strerror}"
        ) from None


def write_signature(folder: Path, kind: str, entries: list[str] | None = None) -> None:
    """Sign ``folder`` as an output of ``kind`` holding ``entries`` (default: what it holds
    now), so that the command that wrote it may later resume or replace it."""
    entries = folder_entries(folder) if entries is None else entries
    write_text_atomic(folder / SIGNATURE, signature_text(kind, entries))


def require_signature(folder: Path, option: str, kind: str, *, exact: bool = True) -> None:
    """Refuse ``folder`` unless it carries a valid signature of ``kind`` and, if ``exact``,
    holds only the entries it lists.

    Raises
    ------
    ConfigError
        naming ``option``, the folder and the reason: no or another signature, or the first
        entry the signature does not list
    """
    what, command = KINDS[kind]
    # A replaced folder is deleted; a sweep's is written into, and deletes nothing.
    refused = "replaced, even with --force" if exact else "written into"
    sig, problem = read_signature(folder)
    if sig is None:
        first = first_foreign(folder, [])
        holds = f"; it holds {first}" if first is not None else ""
        raise ConfigError(
            f"{option} {folder}: not {what} written by {command} ({problem}{holds}; an output "
            f"of a version before signatures has none either); it is not {refused}; "
            f"move it away or choose another {option}"
        )
    if sig["kind"] != kind:
        other, by = KINDS[sig["kind"]]
        raise ConfigError(
            f"{option} {folder}: holds {other} (of {by}), not {what}; it is not {refused}; "
            f"choose another {option}"
        )
    foreign = first_foreign(folder, sig["entries"]) if exact else None
    if foreign is not None:
        raise ConfigError(
            f"{option} {folder}: holds {foreign}, which {command} did not write; the folder "
            f"is not replaced, even with --force; move {foreign} away or choose another {option}"
        )


def _check_dir_target(target: Path, option: str, force: bool, kind: str) -> bool:
    """Whether ``target`` holds an output to replace; refuses what must not be replaced."""
    if target.exists() and not target.is_dir():
        raise ConfigError(f"{option} {target}: is a file, not a folder; choose another {option}")
    if not target.is_dir() or not any(target.iterdir()):
        return False
    # Never delete what this command did not write, --force or not (--out ~).
    require_signature(target, option, kind)
    if not force:
        raise ConfigError(
            f"{option} {target}: already holds {KINDS[kind][0]}; use --force to replace it "
            f"or choose another {option}"
        )
    return True


def _swap_in(tmp: Path, target: Path, replace_old: bool, option: str, kind: str) -> None:
    """Rename ``tmp`` to ``target``; an old ``target`` is checked again (a user may have
    added a file while the command ran), moved aside, then deleted."""
    if replace_old and not (target.is_dir() and any(target.iterdir())):
        replace_old = False  # emptied or removed while the command ran: nothing to check
    if not replace_old:
        try:
            os.replace(tmp, target)  # onto nothing or an empty folder
        except OSError as exc:
            raise ConfigError(
                f"{target}: appeared while this command ran ({exc.strerror}); "
                f"the new output is kept in {tmp}"
            ) from None
        return
    try:
        require_signature(target, option, kind)
    except ConfigError as exc:
        raise ConfigError(f"{exc} (it changed while this command ran); "
                          f"the new output is kept in {tmp}") from None  # fmt: skip
    aside = _sibling(target, "old", Path.mkdir)
    os.replace(target, aside / target.name)
    try:
        os.replace(tmp, target)
    except OSError as exc:
        os.replace(aside / target.name, target)  # put the previous output back
        aside.rmdir()
        raise ConfigError(
            f"{target}: cannot be replaced ({exc.strerror}); the new output is kept in {tmp}"
        ) from None
    shutil.rmtree(aside, ignore_errors=True)


def check_output_dir(path: str | Path, *, option: str, force: bool, kind: str) -> None:
    """The check :func:`output_dir` makes, alone: for an output written later by another
    function, so that it is refused before the work rather than after.

    Raises
    ------
    ConfigError
        as :func:`output_dir` does
    """
    target = _absolute(path)
    clean_leftovers(target)
    _check_dir_target(target, option, force, kind)


@contextlib.contextmanager
def output_dir(path: str | Path, *, option: str, force: bool, kind: str) -> Iterator[Path]:
    """Check ``path`` now, yield a temporary folder to write into, move it to ``path`` at the end.

    Parameters
    ----------
    path : the output folder the user asked for
    option : the command-line option that named it (for messages), e.g. ``--out``
    force : replace an existing output folder of this command
    kind : the kind of output (a key of :data:`mpcteleop._signature.KINDS`, e.g. ``"run"``):
        an existing non-empty folder is replaced only when it carries this kind's signature
        and holds only what the signature lists

    Raises
    ------
    ConfigError
        Before any work, when ``path`` is a file, holds another kind of folder or an entry
        its signature does not list, already holds an output (without ``force``), or cannot
        be created.

    Notes
    -----
    If the block raises, the temporary folder is deleted and ``path`` is left as it was. If
    the final rename fails, the message names the temporary folder that holds the output.
    """
    target = _absolute(path)
    clean_leftovers(target)
    replace_old = _check_dir_target(target, option, force, kind)
    tmp = _reserve(target, option, Path.mkdir)
    try:
        yield tmp
        write_signature(tmp, kind)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    _swap_in(tmp, target, replace_old, option, kind)


@contextlib.contextmanager
def output_file(path: str | Path, *, option: str, force: bool) -> Iterator[Path]:
    """Check ``path`` now, yield a temporary file beside it, move it to ``path`` at the end.

    Raises
    ------
    ConfigError
        Before any work, when ``path`` is a folder, already exists (without ``force``), or
        its folder cannot be created or written.

    Notes
    -----
    If the block raises, the temporary file is deleted and ``path`` is left as it was.
    """
    target = _absolute(path)
    clean_leftovers(target)
    if target.is_dir():
        raise ConfigError(f"{option} {target}: is a folder, not a file; choose another {option}")
    if target.exists() and not force:
        raise ConfigError(
            f"{option} {target}: already exists; use --force to replace it "
            f"or choose another {option}"
        )
    tmp = _reserve(target, option, _new_file)
    try:
        yield tmp
        os.replace(tmp, target)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
