"""Compilation of the per-tick kernels with numba, keeping their Python types.

The 1 kHz loop calls a handful of small kernels every tick; numpy's per-call overhead on
3-vectors (about 1 us an operation) would cap the simulation below real-time factor 20, so
these kernels are compiled, and the machine code is cached on disk.

numba keys a cached kernel on its own source file only: a kernel that calls a compiled
function of another module keeps its stale machine code after that module changes (numba
issue #1833). The cache therefore lives in a folder named by a hash of every source file of
the package, so any edit starts a fresh cache. The folder is under ``MPCTELEOP_NUMBA_CACHE``,
or ``NUMBA_CACHE_DIR``, or ``~/.cache/mpcteleop/numba``; old hashes can be deleted freely.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar, cast

import numba
from numba.core import config as numba_config

__all__ = ["cache_dir", "jit"]

F = TypeVar("F", bound=Callable[..., Any])

_PACKAGE = Path(__file__).resolve().parent


def _source_hash() -> str:
    digest = hashlib.sha256()
    for path in sorted(_PACKAGE.rglob("*.py")):
        digest.update(str(path.relative_to(_PACKAGE)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def cache_dir() -> Path:
    """The folder of this source tree's compiled kernels."""
    root = os.environ.get("MPCTELEOP_NUMBA_CACHE") or os.environ.get("NUMBA_CACHE_DIR")
    base = Path(root) if root else Path.home() / ".cache" / "mpcteleop" / "numba"
    return base / _source_hash()


_CACHE_DIR = str(cache_dir())


def jit(fn: F) -> F:
    """``numba.njit(cache=True)`` into :func:`cache_dir`, keeping ``fn``'s signature for mypy.

    numba picks a kernel's cache folder when it is decorated, so the setting is made for that
    moment only and other numba code in the process keeps its own.
    """
    previous = getattr(numba_config, "CACHE_DIR", "")
    setattr(numba_config, "CACHE_DIR", _CACHE_DIR)  # noqa: B010 (numba's config is untyped)
    try:
        return cast(F, numba.njit(cache=True, fastmath=False)(fn))
    finally:
        setattr(numba_config, "CACHE_DIR", previous)  # noqa: B010
