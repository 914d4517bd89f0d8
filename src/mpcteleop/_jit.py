"""Compilation of the per-tick kernels with numba, and the on-disk cache of their machine code.

The 1 kHz loop calls a handful of small kernels every tick; numpy's per-call overhead on
3-vectors (about 1 us an operation) would cap the simulation below real-time factor 20, so
these kernels are compiled, and the machine code is cached on disk.

Cache key
---------
numba checks a cached kernel against its own source file only: a kernel that calls a compiled
function of another module, or reads a constant of it, keeps its stale machine code after
that module changes (numba issue #1833). The cache therefore lives in a folder named by
:func:`source_key`, a hash of the sources of :data:`COMPILED_MODULES` (the modules that define
kernels: kernels call kernels of, and read globals from, these modules only, which
``tests/test_jit.py`` checks) and of the numba, numpy and Python versions. An edit to one of
them starts a fresh folder; an edit anywhere else (a report, the CLI) keeps the machine code.

Cache folder
------------
``$MPCTELEOP_NUMBA_CACHE``, else ``$NUMBA_CACHE_DIR``, else ``$XDG_CACHE_HOME/mpcteleop/numba``,
else ``~/.cache/mpcteleop/numba`` when there is a home folder, else the per-user temporary
folder ``<tmp>/mpcteleop-<uid>/numba``; the key folder goes inside. A folder that cannot be
written is still read when it holds this key's kernels (a read-only install or image prepared
with ``mpcteleop compile``); otherwise the per-user temporary folder is used, and failing that
every process compiles its kernels: one :class:`~mpcteleop.errors.CacheWarning` says which.
Kernels are never written beside the sources: numba's own fallback, the source tree's
``__pycache__``, is not keyed, so it would bring stale kernels back.

The folder is chosen at the first compilation, not at import, so commands that compile
nothing never touch it. Creating a key folder deletes the sibling key folders beyond the
:data:`KEEP_KEYS` most recently used (each process marks its folder as used).

The files in a key folder are numba's (:mod:`mpcteleop._numba_cache`): an index or data file
that cannot be read back (empty, truncated, garbage) is a cache miss with one
:class:`~mpcteleop.errors.CacheWarning` naming it, and is rewritten by the recompilation.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import importlib
import os
import re
import shutil
import stat
import sys
import tempfile
import warnings
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar, cast

import numba
import numpy as np
from numba.extending import register_jitable

from ._numba_cache import KeyedCache
from .errors import CacheWarning

__all__ = [
    "COMPILED_MODULES",
    "KEEP_KEYS",
    "CacheInfo",
    "cache_info",
    "choose_cache",
    "jit",
    "jitable",
    "prune",
    "requested_root",
    "source_key",
    "user_temp_root",
]

# numba's cache internals (the ones its ``cache=True`` uses), typed differently or not at all
# across numba versions.
_numba_caching: Any = importlib.import_module("numba.core.caching")
_NumbaDispatcher: Any = importlib.import_module("numba.core.dispatcher").Dispatcher

F = TypeVar("F", bound=Callable[..., Any])

#: The modules that define compiled kernels, relative to the package. Their sources (and only
#: theirs) make the cache key; ``tests/test_jit.py`` fails when a module using :func:`jit` is
#: missing, or when a kernel reads a global of a package module that is not listed.
COMPILED_MODULES: tuple[str, ...] = (
    "_jit",  # the compilation options
    "geometry",
    "teleop",
    "robot",
    "master",
    "sim.hand",
    "sim.watchdog",
    "sim.plant",
    "avoidance.mpc.model",
    "avoidance.mpc.forecast",
    "avoidance.mpc._data",
    "avoidance.mpc._collision",
    "avoidance.mpc.unseen",
    "avoidance.mpc._kernels",
    "avoidance.mpc._qp",
    "avoidance.mpc.sqp",
    "avoidance.monitor",
    "mapping._stack_grid",
    "mapping._hough_kernel",
    "mapping._segment_kernel",
    "mapping._segment_detect",
)

#: Key folders kept by :func:`prune`: a few source versions (branches, worktrees) in use.
KEEP_KEYS = 3

_KEY = re.compile(r"[0-9a-f]{16}")
_PACKAGE = Path(__file__).resolve().parent


def source_key(package: Path = _PACKAGE, modules: Iterable[str] = COMPILED_MODULES) -> str:
    """16 hex digits: SHA-256 of the sources of ``modules`` under ``package`` and the versions
    of numba, numpy and Python (a different numba must not overwrite this one's kernels)."""
    digest = hashlib.sha256()
    for token in (numba.__version__, np.__version__, sys.implementation.cache_tag or ""):
        _update(digest, token.encode())
    for name in sorted(modules):
        _update(digest, name.encode())
        try:
            _update(digest, package.joinpath(*name.split(".")).with_suffix(".py").read_bytes())
        except OSError:  # a listed module that is gone; the tests catch the stale list
            _update(digest, b"")
    return digest.hexdigest()[:16]


def _update(digest: Any, data: bytes) -> None:
    # Length-prefixed, so that moving bytes from one file to the next changes the key.
    digest.update(len(data).to_bytes(8, "little"))
    digest.update(data)


def requested_root(env: Mapping[str, str] | None = None) -> tuple[Path, str]:
    """The cache root the settings ask for, and which setting: an environment variable's
    name, ``HOME``, or ``temp`` (no home folder). Never raises, even without HOME or a
    passwd entry."""
    env = os.environ if env is None else env
    for var in ("MPCTELEOP_NUMBA_CACHE", "NUMBA_CACHE_DIR"):
        if env.get(var):
            return Path(os.path.abspath(env[var])), var
    xdg = env.get("XDG_CACHE_HOME", "")
    if os.path.isabs(xdg):  # the XDG spec says to ignore a relative path
        return Path(xdg) / "mpcteleop" / "numba", "XDG_CACHE_HOME"
    home = _home(env)
    if home is not None:
        return home / ".cache" / "mpcteleop" / "numba", "HOME"
    return user_temp_root(), "temp"


def _home(env: Mapping[str, str]) -> Path | None:
    """The home folder if it exists (``Path.home()`` raises without HOME and passwd entry)."""
    text = env.get("HOME") or (env.get("USERPROFILE") if os.name == "nt" else None)
    if not text:
        try:
            import pwd

            text = pwd.getpwuid(os.getuid()).pw_dir
        except (ImportError, KeyError, OSError):
            return None
    path = Path(text)
    return path if path.is_absolute() and path.is_dir() else None


def user_temp_root() -> Path:
    """``<tmp>/mpcteleop-<uid>/numba``: the cache of last resort, one per user."""
    user = f"mpcteleop-{os.getuid()}" if hasattr(os, "getuid") else "mpcteleop"
    return Path(tempfile.gettempdir()) / user / "numba"


def _private(folder: Path) -> bool:
    """Create ``folder`` (mode 0700) and check that only this user can write it: in a shared
    temporary folder another user could have made it first, and cached code is run."""
    try:
        folder.mkdir(mode=0o700, parents=True, exist_ok=True)
        st = os.lstat(folder)
    except OSError:
        return False
    if not stat.S_ISDIR(st.st_mode):
        return False
    return not hasattr(os, "getuid") or (st.st_uid == os.getuid() and not st.st_mode & 0o022)


def prune(root: Path, current: str, keep: int = KEEP_KEYS) -> list[Path]:
    """Delete the key folders under ``root`` but ``current`` and the most recently used
    others, ``keep`` in all; return the deleted ones.

    Only folders named like a key are touched; errors (a folder another process deletes or
    still uses) are ignored: a process whose folder went away recompiles, it does not fail.
    """
    try:
        with os.scandir(root) as it:
            others = [
                e
                for e in it
                if _KEY.fullmatch(e.name) and e.name != current and e.is_dir(follow_symlinks=False)
            ]
    except OSError:
        return []
    others.sort(key=_mtime, reverse=True)
    removed = []
    for entry in others[max(keep - 1, 0) :]:
        shutil.rmtree(entry.path, ignore_errors=True)
        removed.append(Path(entry.path))
    return removed


def _mtime(entry: os.DirEntry[str]) -> float:
    try:
        return entry.stat(follow_symlinks=False).st_mtime
    except OSError:
        return 0.0


def _open_folder(root: Path, key: str) -> bool | None:
    """Make ``root/key`` ready: True if kernels can be saved there, False if they can only
    be loaded (a read-only folder that holds some), None if it is of no use."""
    folder = root / key
    created = not folder.is_dir()
    try:
        folder.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=folder).close()  # numba's own test that it can write
        os.utime(folder)  # marks the folder as in use, for prune
    except OSError:
        return False if _holds_files(folder) else None
    if created:
        prune(root, key)
    return True


def _holds_files(folder: Path) -> bool:
    try:
        return os.access(folder, os.R_OK | os.X_OK) and any(folder.iterdir())
    except OSError:
        return False


@dataclass(frozen=True, slots=True, kw_only=True)
class CacheInfo:
    """Where a process keeps its compiled kernels.

    Attributes
    ----------
    key : :func:`source_key` of the running sources
    requested : the root folder the settings ask for
    origin : the setting that chose it: an environment variable's name, ``HOME`` or ``temp``
    folder : the key folder kernels are loaded from; None when nothing is cached
    writable : whether newly compiled kernels are saved into ``folder``
    warning : why ``folder`` is not ``requested / key`` (empty when it is)
    """

    key: str
    requested: Path
    origin: str
    folder: Path | None
    writable: bool
    warning: str = ""

    @property
    def as_requested(self) -> bool:
        """Whether kernels are loaded from, and saved into, the requested folder."""
        return self.writable and self.folder == self.requested / self.key


def choose_cache(key: str, env: Mapping[str, str] | None = None) -> CacheInfo:
    """Pick (and create) the key folder for ``key`` as the module notes say."""
    root, origin = requested_root(env)

    def chosen(folder: Path | None, writable: bool, warning: str = "") -> CacheInfo:
        return CacheInfo(
            key=key, requested=root, origin=origin, folder=folder, writable=writable,
            warning=warning,
        )  # fmt: skip

    # The temporary folder is shared with other users: only a folder of ours will do.
    mode = _open_folder(root, key) if origin != "temp" or _private(root.parent) else None
    if mode is not None:
        return chosen(root / key, mode)
    where = f"{root / key} (from {origin})"
    temp = user_temp_root()
    if temp != root and _private(temp.parent) and _open_folder(temp, key):
        return chosen(
            temp / key, True, f"cannot write the compiled-code cache {where}; using {temp / key}"
        )
    return chosen(
        None,
        False,
        f"cannot write the compiled-code cache {where} nor {temp}: every process compiles "
        "its kernels (about 30 s); set MPCTELEOP_NUMBA_CACHE to a writable folder",
    )


@functools.cache
def cache_info() -> CacheInfo:
    """The cache of this process, chosen once (at the first compilation, or here), so that
    all its kernels share one folder and a fallback is warned about once."""
    info = choose_cache(source_key())
    if info.warning:
        warnings.warn(info.warning, CacheWarning, stacklevel=2)
    return info


class _LazyCache(_numba_caching._Cache):  # type: ignore[misc]
    """A kernel's cache, opened at its first compilation: importing the package reads and
    writes no cache folder, and the folder is chosen once for all kernels."""

    def __init__(self, py_func: Callable[..., Any]) -> None:
        self._py_func = py_func
        self._opened: Any = None
        self._enabled = True

    def _cache(self) -> Any:
        if self._opened is None:
            info = cache_info()
            opened: Any = _numba_caching.NullCache()
            if info.folder is not None:
                # OSError: no source file to stamp the entries with (a sourceless install)
                with contextlib.suppress(OSError):
                    opened = KeyedCache(self._py_func, info.folder, info.writable)
            if not self._enabled:
                opened.disable()
            self._opened = opened
        return self._opened

    @property
    def cache_path(self) -> Any:
        return self._cache().cache_path

    def load_overload(self, sig: Any, target_context: Any) -> Any:
        return self._cache().load_overload(sig, target_context)

    def save_overload(self, sig: Any, data: Any) -> None:
        self._cache().save_overload(sig, data)

    def enable(self) -> None:
        self._enabled = True
        if self._opened is not None:
            self._opened.enable()

    def disable(self) -> None:
        self._enabled = False
        if self._opened is not None:
            self._opened.disable()

    def flush(self) -> None:
        self._cache().flush()


def jit(fn: F) -> F:
    """``numba.njit`` with its machine code cached in the key folder (module notes), keeping
    ``fn``'s signature for mypy."""
    dispatcher: Any = numba.njit(cache=False, fastmath=False)(fn)
    if isinstance(dispatcher, _NumbaDispatcher):  # NUMBA_DISABLE_JIT=1 gives fn back
        # What numba's cache=True does (Dispatcher.enable_caching), with this module's cache.
        dispatcher._cache = _LazyCache(fn)
    return cast(F, dispatcher)


def jitable(fn: F) -> F:
    """``fn`` unchanged for Python callers (floats or numpy arrays), and compiled into the
    kernels that call it (``numba.extending.register_jitable``): a helper shared by both,
    which a :func:`jit` dispatcher would recompile for every array type it is given."""
    register_jitable(fn)  # registers fn with numba and returns it
    return fn
