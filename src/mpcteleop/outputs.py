"""Output folders and files: checked before any work, then written whole or not at all.

Every command that writes results goes through this module, so that a folder holds either a
complete run or nothing new, and an interruption, a full disk or a bug mid-write never
leaves a new trace beside an old run's figure:

- :func:`output_dir` checks the target before the work starts (not a file; an existing run
  folder only with ``--force``; the parent writable), yields a temporary sibling folder
  (``.<name>.tmp-<pid>-<random>``, same parent, so the final rename stays on one file
  system) to write into, and renames it into place when the block ends without error;
- :func:`output_file` does the same for one file (a temporary file in the same folder,
  then :func:`os.replace`);
- :func:`write_text_atomic` replaces a file's content in one step;
- :func:`json_text` is the project's one JSON writer: non-finite numbers become ``null``
  (JSON has no NaN or Infinity; readers other than Python reject them) and numpy scalars
  become plain numbers.

Errors a user can fix (the target is a file, holds another kind of folder, already holds a
run without ``--force``, cannot be created) are :class:`~mpcteleop.errors.ConfigError`
naming the option and the path.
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

from .errors import ConfigError

__all__ = ["json_safe", "json_text", "output_dir", "output_file", "write_text_atomic"]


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


def _check_dir_target(target: Path, option: str, force: bool, marker: str, what: str) -> bool:
    """Whether ``target`` holds an output to replace; refuses what must not be replaced."""
    if target.exists() and not target.is_dir():
        raise ConfigError(f"{option} {target}: is a file, not a folder; choose another {option}")
    if not target.is_dir():
        return False
    entries = [p.name for p in target.iterdir()]
    if not entries:
        return False
    if marker not in entries:
        # Never delete a folder this command did not write, --force or not (--out ~).
        raise ConfigError(
            f"{option} {target}: the folder is not empty and does not hold {what} "
            f"(no {marker}); it is not replaced, even with --force; choose another {option}"
        )
    if not force:
        raise ConfigError(
            f"{option} {target}: already holds {what}; use --force to replace it "
            f"or choose another {option}"
        )
    return True


def _swap_in(tmp: Path, target: Path, replace_old: bool) -> None:
    """Rename ``tmp`` to ``target``; an old ``target`` is moved aside first, then deleted."""
    if not replace_old:
        try:
            os.replace(tmp, target)  # onto nothing or an empty folder
        except OSError as exc:
            raise ConfigError(
                f"{target}: appeared while this command ran ({exc.strerror}); "
                f"the new output is kept in {tmp}"
            ) from None
        return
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


@contextlib.contextmanager
def output_dir(
    path: str | Path, *, option: str, force: bool, marker: str, what: str = "a run"
) -> Iterator[Path]:
    """Check ``path`` now, yield a temporary folder to write into, move it to ``path`` at the end.

    Parameters
    ----------
    path : the output folder the user asked for
    option : the command-line option that named it (for messages), e.g. ``--out``
    force : replace an existing output folder of this command
    marker : a file every complete output of this command holds (``manifest.json``); an
        existing non-empty folder without it is never replaced
    what : what the folder holds, for messages ("a run", "a report")

    Raises
    ------
    ConfigError
        Before any work, when ``path`` is a file, holds another kind of folder, already
        holds an output (without ``force``), or cannot be created.

    Notes
    -----
    If the block raises, the temporary folder is deleted and ``path`` is left as it was. If
    the final rename fails, the message names the temporary folder that holds the output.
    """
    target = _absolute(path)
    replace_old = _check_dir_target(target, option, force, marker, what)
    tmp = _reserve(target, option, Path.mkdir)
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    _swap_in(tmp, target, replace_old)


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
