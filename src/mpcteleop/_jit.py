"""Ahead-of-use compilation of the per-tick kernels with numba, keeping their Python types.

The 1 kHz loop calls a handful of small kernels every tick; numpy's per-call overhead on
3-vectors (about 1 us an operation) would cap the simulation below real-time factor 20, so
these kernels are compiled. Compiled code is cached beside the sources after the first run.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar, cast

import numba

__all__ = ["jit"]

F = TypeVar("F", bound=Callable[..., Any])


def jit(fn: F) -> F:
    """``numba.njit(cache=True)`` that keeps the decorated function's signature for mypy."""
    return cast(F, numba.njit(cache=True, fastmath=False)(fn))
