"""``mpcteleop compile``: compile (or load) every kernel into the compiled-code cache.

Runs a short simulation with each assistance method under each preset (a kernel may serve
one preset's options only): the loop's warm-ups compile every kernel a run calls, for the
argument types it calls them with. Run it after installing, or when
building a read-only image or root file system with ``MPCTELEOP_NUMBA_CACHE`` pointing into
it: later runs then only load machine code, even from a read-only folder. Prints the cache
folder and the time taken. Exit status 0, or 2 when the cache folder cannot be written.
"""

from __future__ import annotations

import argparse
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from numba.core import event

from .._jit import CacheInfo, cache_info
from ..errors import CacheError, CacheWarning

__all__ = ["CompileReport", "add_compile_parser", "compile_all", "run_compile"]

_SCENARIO = "corridor"  # walls near the start: the obstacle models and the MPC have work
_DURATION_S = 0.05


@dataclass(frozen=True, slots=True)
class CompileReport:
    """What :func:`compile_all` did: the cache, kernels compiled (the others were loaded from
    the cache) and the wall time [s]."""

    cache: CacheInfo
    compiled: int
    seconds: float


def writable_cache() -> CacheInfo:
    """The cache this process uses, if it is the requested folder and can be written.

    Raises
    ------
    CacheError
        naming the folder and the setting that chose it, when it cannot be written
    """
    with warnings.catch_warnings():  # the error below says it all
        warnings.simplefilter("ignore", CacheWarning)
        info = cache_info()
    if not info.as_requested:
        raise CacheError(
            f"cannot write the compiled-code cache {info.requested / info.key} "
            f"(from {info.origin}); point MPCTELEOP_NUMBA_CACHE to a writable folder"
        )
    return info


def compile_all(progress: Callable[[str], None] | None = None) -> CompileReport:
    """Compile (or load) every kernel: one short run of each assistance method under each
    preset.

    Parameters
    ----------
    progress : called with each run's method and preset (``"mpc-lines@thesis"``) before it
    """
    from ..avoidance.registry import ASSISTS
    from ..config import PRESETS, preset
    from ..sim.session import RunSpec, simulate

    info = writable_cache()
    t0 = time.perf_counter()
    with event.install_recorder("numba:compile") as recorder:
        for preset_name in PRESETS:
            params = preset(preset_name)
            for name in sorted(ASSISTS):
                if progress is not None:
                    progress(f"{name}@{preset_name}")
                spec = RunSpec(scenario=_SCENARIO, assist=name, duration_s=_DURATION_S)
                simulate(spec, params)
    compiled = sum(1 for _, ev in recorder.buffer if ev.is_start and _ours(ev.data))
    return CompileReport(cache=info, compiled=compiled, seconds=time.perf_counter() - t0)


def _ours(data: Any) -> bool:
    """Whether a numba compile event is for one of the package's kernels (not numba's own
    helpers, which are compiled along with them)."""
    dispatcher = data.get("dispatcher") if isinstance(data, dict) else None
    module = getattr(getattr(dispatcher, "py_func", None), "__module__", "") or ""
    return module.split(".")[0] == __name__.split(".")[0]


def add_compile_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Register the ``compile`` subcommand on an ``argparse`` subparsers object."""
    p: argparse.ArgumentParser = subparsers.add_parser(
        "compile", help="compile every kernel into the compiled-code cache",
        description=__doc__.split("\n\n")[0] if __doc__ else None,
    )  # fmt: skip
    p.set_defaults(func=run_compile)
    return p


def run_compile(args: argparse.Namespace) -> int:
    """The ``compile`` command: compile, then print the folder and the time taken."""
    report = compile_all()
    print(f"compiled-code cache: {report.cache.folder} (from {report.cache.origin})")
    print(
        f"compiled {report.compiled} kernels (any others were in the cache already) "
        f"in {report.seconds:.1f} s"
    )
    return 0
