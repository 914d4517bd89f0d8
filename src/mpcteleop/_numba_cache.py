"""numba's on-disk cache of one kernel, in the key folder :mod:`mpcteleop._jit` chooses.

numba keeps, per kernel, an index file (``<module>.<kernel>-<line>.pyXY.nbi``: the numba
version, the source stamp and which data file holds which signature) and one data file per
signature (``....<n>.nbc``: the pickled machine code). The classes here are numba's own
(``numba.core.caching``) with three changes:

- the key folder is the only place looked at (numba's locators fall back to the source
  tree's ``__pycache__``, which is not keyed);
- a read-only folder is load-only (kernels it lacks are compiled for the process, with one
  :class:`~mpcteleop.errors.CacheWarning`);
- an index or data file that cannot be unpickled (empty, truncated, garbage: a crash or a
  full disk while an older numba wrote it, a bad copy of an image) is a cache miss, not a
  traceback in every command: the kernel is compiled again, the file is rewritten by the
  save that follows, and one :class:`~mpcteleop.errors.CacheWarning` names it.
"""

from __future__ import annotations

import contextlib
import functools
import importlib
import inspect
import sys
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .errors import CacheWarning

__all__ = ["KeyedCache"]

# numba's cache internals (the ones its ``cache=True`` uses), typed differently or not at all
# across numba versions.
_numba_caching: Any = importlib.import_module("numba.core.caching")

_PACKAGE = Path(__file__).resolve().parent


@functools.cache
def _warn_unsaved(folder: str) -> None:
    warnings.warn(
        f"the compiled-code cache {folder} is read-only and lacks some kernels of these "
        "sources: they are compiled for this process only; run `mpcteleop compile` with "
        "write access to it",
        CacheWarning,
        stacklevel=3,
    )


_SourceFileMixin: Any = _numba_caching._SourceFileBackedLocatorMixin


class _KeyedLocator(_SourceFileMixin, _numba_caching._CacheLocator):  # type: ignore[misc]
    """numba's locator of one kernel's cache files: the key folder, then the kernel's module
    folder inside the package. The only place looked at: numba's own locators would fall
    back to the source tree's ``__pycache__``."""

    def __init__(self, py_func: Callable[..., Any], py_file: str, folder: Path) -> None:
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno
        source_dir = Path(py_file).resolve().parent
        try:
            sub = Path(_PACKAGE.name) / source_dir.relative_to(_PACKAGE)
        except ValueError:  # a kernel outside the package (a test's)
            sub = Path(self.get_suitable_cache_subpath(py_file))
        self._cache_path = str(folder / sub)

    def get_cache_path(self) -> str:
        return self._cache_path


class _KeyedImpl(_numba_caching.CompileResultCacheImpl):  # type: ignore[misc]
    """numba's cache of compile results with :class:`_KeyedLocator` as the only locator (the
    base class's constructor tries numba's list of locators)."""

    def __init__(self, py_func: Callable[..., Any], folder: Path) -> None:
        source = inspect.getfile(py_func)
        self._lineno = py_func.__code__.co_firstlineno
        self._locator = _KeyedLocator(py_func, source, folder)
        fullname = f"{Path(source).stem}.{py_func.__qualname__}"
        self._filename_base = self.get_filename_base(fullname, getattr(sys, "abiflags", ""))


class _CheckedFiles(_numba_caching.IndexDataCacheFile):  # type: ignore[misc]
    """numba's index and data files of one kernel, where a file that cannot be unpickled
    reads as empty (a miss) and is warned about once.

    numba reads the index both to load and, before writing, to save: the save after the
    recompilation finds the same corrupt index, starts a fresh one and replaces the file.
    An OSError (no access, a folder pruned meanwhile) is not corruption: it propagates, and
    :class:`KeyedCache` makes it a miss without a warning, as numba's callers expect.
    """

    def __init__(self, cache_path: str, filename_base: str, source_stamp: Any) -> None:
        super().__init__(cache_path, filename_base, source_stamp)
        self._warned: set[str] = set()

    def _corrupt(self, path: str, exc: Exception) -> None:
        if path in self._warned:
            return
        self._warned.add(path)
        warnings.warn(
            f"the compiled-code cache file {path} is corrupt ({type(exc).__name__}: {exc}); "
            "the kernel is compiled again, and the file rewritten if the cache can be written",
            CacheWarning,
            stacklevel=2,
        )

    def _load_index(self) -> dict[Any, str]:
        try:
            overloads = super()._load_index()
            if not isinstance(overloads, dict):  # a pickle, but not numba's index
                raise TypeError(f"the index holds a {type(overloads).__name__}, not a dict")
        except OSError:
            raise
        except Exception as exc:  # pickle raises nearly any type on garbage
            self._corrupt(self._index_path, exc)
            return {}
        return overloads

    def _load_data(self, name: str) -> Any:
        try:
            return super()._load_data(name)
        except OSError:
            raise
        except Exception as exc:
            self._corrupt(self._data_path(name), exc)
            return None  # numba's load returns it: a miss; the save overwrites the file


class KeyedCache(_numba_caching.Cache):  # type: ignore[misc]
    """numba's per-kernel index and data files in the key folder ``folder``; load-only when
    not ``writable``.

    A failure to read or write a cache file costs a compilation, never the run: the folder
    may be pruned by a process of newer sources, or made read-only, while this one runs, and
    a corrupt file is a miss (:class:`_CheckedFiles`).
    """

    def __init__(self, py_func: Callable[..., Any], folder: Path, writable: bool) -> None:
        # numba's constructor builds its implementation as self._impl_class(py_func), and
        # its index and data files as an IndexDataCacheFile, which is swapped for ours.
        self._impl_class = functools.partial(_KeyedImpl, folder=folder)
        super().__init__(py_func)
        self._cache_file = _CheckedFiles(
            cache_path=self._cache_path,
            filename_base=self._impl.filename_base,
            source_stamp=self._impl.locator.get_source_stamp(),
        )
        self._folder = folder
        self._writable = writable

    def load_overload(self, sig: Any, target_context: Any) -> Any:
        try:
            return super().load_overload(sig, target_context)
        except OSError:
            return None

    def save_overload(self, sig: Any, data: Any) -> None:
        if not self._writable:
            _warn_unsaved(str(self._folder))
            return
        with contextlib.suppress(OSError):
            super().save_overload(sig, data)
