"""Where benchmark runs execute: one small interface, three implementations.

An :class:`Executor` is the part of :class:`concurrent.futures.Executor` the sweep needs:
``submit(fn, arg)`` returns a future with ``result()``, and ``as_completed(futures)`` yields
the futures as they finish. The sweep submits the same pure task function through any of:

- :class:`InlineExecutor`: runs each task in this process when its result is first asked
  for (debugging, tiny sweeps);
- :class:`ProcessPoolExecutor`: a local pool of worker processes (``spawn`` start method,
  so no lock or thread state of the parent is forked into the workers) that never outlives
  the process that made it (see the class);
- :class:`DaskExecutor`: a Dask distributed cluster (``dask.distributed.Client``) given by
  its scheduler address or by a cluster object such as ``LocalCluster``; the workers must
  have ``mpcteleop`` installed and see the same map files.

Because every task carries its own seeds, no result depends on which executor or worker ran
it.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import ctypes
import importlib
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from types import FrameType, TracebackType
from typing import Any, Protocol, TypeVar

__all__ = [
    "DaskExecutor",
    "Executor",
    "InlineExecutor",
    "ProcessPoolExecutor",
    "ResultFuture",
    "make_executor",
]

T = TypeVar("T")


class ResultFuture(Protocol):
    """What the sweep needs of a future."""

    def result(self) -> Any:
        """The task's return value (waiting for the task if need be); re-raises the task's error."""


class Executor(Protocol):
    """Submit tasks, collect them as they complete, close."""

    def submit(self, fn: Callable[[T], Any], arg: T) -> ResultFuture:
        """Schedule ``fn(arg)`` and return its future at once."""

    def as_completed(self, futures: Iterable[ResultFuture]) -> Iterator[ResultFuture]:
        """Yield ``futures`` as they finish, in any order; a failed one raises in ``result``."""

    def close(self) -> None:
        """Release the workers; tasks not yet started may be cancelled."""

    def __enter__(self) -> Executor: ...

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None: ...


class _ContextMixin:
    def close(self) -> None:
        return None

    def __enter__(self) -> Any:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


class _LazyFuture:
    """A future computed in the calling process the first time its result is asked for."""

    def __init__(self, fn: Callable[[Any], Any], arg: Any) -> None:
        self._fn, self._arg = fn, arg
        self._done = False
        self._value: Any = None
        self._error: BaseException | None = None

    def result(self) -> Any:
        if not self._done:
            try:
                self._value = self._fn(self._arg)
            except Exception as exc:  # re-raised on every result(), as a real future does
                self._error = exc
            self._done = True
        if self._error is not None:
            raise self._error
        return self._value


class InlineExecutor(_ContextMixin):
    """Runs the tasks one after the other in this process, in submission order."""

    def submit(self, fn: Callable[[T], Any], arg: T) -> ResultFuture:
        """A lazy future: ``fn(arg)`` runs in this process when its result is first asked for."""
        return _LazyFuture(fn, arg)

    def as_completed(self, futures: Iterable[ResultFuture]) -> Iterator[ResultFuture]:
        """Run each task in turn, in the order given, and yield it; errors wait in ``result``."""
        for f in futures:
            with contextlib.suppress(Exception):  # the caller sees it through result()
                f.result()
            yield f


_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>


def _exit_when_orphaned(parent_pid: int) -> None:
    """Poll for the parent's death (where the kernel cannot signal it)."""
    while os.getppid() == parent_pid:
        time.sleep(0.5)
    os._exit(1)


def _die_with_parent(parent_pid: int) -> None:
    """Worker initializer: end this worker as soon as the process that started it ends.

    A pool worker blocks on its task queue forever once its parent is gone (killed with
    SIGKILL, or SIGTERM without cleanup), and keeps multiprocessing's resource tracker
    alive with it. On Linux the kernel sends SIGKILL to the worker when the parent thread
    that spawned it exits (``prctl(PR_SET_PDEATHSIG)``); elsewhere a thread polls.
    """
    if sys.platform.startswith("linux"):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    else:
        threading.Thread(target=_exit_when_orphaned, args=(parent_pid,), daemon=True).start()
    if os.getppid() != parent_pid:  # the parent died before the signal was armed
        os._exit(1)


def _raise_exit(signum: int, frame: FrameType | None) -> None:
    raise SystemExit(128 + signum)  # the shell's convention for "ended by a signal"


class ProcessPoolExecutor(_ContextMixin):
    """A local pool of ``workers`` processes (:class:`concurrent.futures.ProcessPoolExecutor`).

    The pool never outlives its parent: each worker dies with the parent process
    (:func:`_die_with_parent`), and while the pool is open as a context manager in the main
    thread, SIGTERM ends the parent through :class:`SystemExit`, which terminates the
    workers instead of waiting for their runs. Submit from the thread that will close the
    pool: on Linux a worker dies when the thread that spawned it exits.
    """

    def __init__(self, workers: int) -> None:
        if workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        self.workers = workers
        self._pool = cf.ProcessPoolExecutor(
            max_workers=workers,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_die_with_parent,
            initargs=(os.getpid(),),
        )
        self._previous_sigterm: Any = None

    def submit(self, fn: Callable[[T], Any], arg: T) -> ResultFuture:
        """Queue ``fn(arg)`` on the pool (both must pickle: the workers are spawned)."""
        return self._pool.submit(fn, arg)

    def as_completed(self, futures: Iterable[ResultFuture]) -> Iterator[ResultFuture]:
        """Yield ``futures`` as the workers finish them (``concurrent.futures.as_completed``)."""
        return cf.as_completed(list(futures))  # type: ignore[arg-type]

    def close(self) -> None:
        """Cancel the queued tasks, wait for the running ones, and end the workers."""
        self._pool.shutdown(wait=True, cancel_futures=True)

    def terminate(self) -> None:
        """Stop now: cancel what is queued and kill the running workers."""
        # concurrent.futures has no public way to stop running tasks; its process table is
        # the only handle on them.
        processes = list((self._pool._processes or {}).values())
        self._pool.shutdown(wait=False, cancel_futures=True)
        for proc in processes:
            proc.terminate()
        for proc in processes:
            proc.join(timeout=5.0)

    def __enter__(self) -> ProcessPoolExecutor:
        if threading.current_thread() is threading.main_thread():
            self._previous_sigterm = signal.signal(signal.SIGTERM, _raise_exit)
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self._previous_sigterm is not None:
            signal.signal(signal.SIGTERM, self._previous_sigterm)
            self._previous_sigterm = None
        if exc_type is None:
            self.close()
        else:  # an interruption or an error: do not wait for runs nobody will read
            self.terminate()


def _dask_distributed() -> Any:
    """``dask.distributed``, imported on first use (typed as Any: it ships no stubs)."""
    return importlib.import_module("dask.distributed")


class DaskExecutor(_ContextMixin):
    """Tasks on a Dask distributed cluster.

    Parameters
    ----------
    address : a scheduler address (``tcp://host:8786``) or a cluster object (``LocalCluster``)
        that :class:`dask.distributed.Client` accepts

    Raises
    ------
    ImportError
        If ``dask.distributed`` is not installed (``pip install 'dask[distributed]'``).
    """

    def __init__(self, address: Any) -> None:
        self._distributed = _dask_distributed()
        self._client: Any = self._distributed.Client(address, set_as_default=False)

    def submit(self, fn: Callable[[T], Any], arg: T) -> ResultFuture:
        """Send ``fn(arg)`` to the cluster, as a run of its own (never merged with an equal one)."""
        # pure=False: two identical submissions are two runs, never merged by key.
        future: ResultFuture = self._client.submit(fn, arg, pure=False)
        return future

    def as_completed(self, futures: Iterable[ResultFuture]) -> Iterator[ResultFuture]:
        """Yield ``futures`` as the cluster finishes them; a failed one raises in ``result``."""
        # The client is not the process-wide default, so as_completed gets its event loop.
        done: Iterator[ResultFuture] = iter(
            self._distributed.as_completed(
                list(futures), loop=self._client.loop, raise_errors=False
            )
        )
        return done

    def close(self) -> None:
        """Close the client; the cluster itself is left running."""
        self._client.close()


def make_executor(workers: int, scheduler: str | None = None) -> Executor:
    """The executor of the CLI: Dask when ``scheduler`` is given, else a process pool of
    ``workers`` processes, or in-process runs when ``workers`` is 0."""
    if scheduler:
        return DaskExecutor(scheduler)
    if workers == 0:
        return InlineExecutor()
    return ProcessPoolExecutor(workers)
