"""A stream of picklable items produced in a forked child process, consumed here in order.

The export spends half its time on the solve topics (the mapper run again over the recorded
sweeps, the carving, the marker arrays); the other topics are independent of them. Producing
those in a second process while this one builds and writes the rest halves the wall time
on two cores. Fork is what makes it cheap: the child starts with the trace and the compiled
kernels already in memory, nothing is pickled on the way in.

Items travel in batches over a pipe; a full pipe blocks the child, so it runs at most a
batch or two ahead and memory stays bounded whatever the length of the run. Where fork is
unsafe or unavailable (another thread is running, e.g. a live server; a platform without
fork) the stream is produced in this process instead: the same items, in the same order.
"""

from __future__ import annotations

import multiprocessing
import threading
from collections.abc import Callable, Iterable, Iterator
from multiprocessing.connection import Connection
from typing import TypeVar

__all__ = ["ForkedStreamError", "can_fork", "forked_stream"]

T = TypeVar("T")

BATCH = 64  # items per message on the pipe: few enough to keep the child close behind


class ForkedStreamError(RuntimeError):
    """The child process died without finishing its stream."""


def can_fork() -> bool:
    """True if a child can be forked safely: fork exists and this is the only thread (a
    fork copies no other thread, and a lock one of them held would stay locked)."""
    return "fork" in multiprocessing.get_all_start_methods() and threading.active_count() == 1


def forked_stream(produce: Callable[[], Iterable[T]], *, fork: bool | None = None) -> Iterator[T]:
    """Yield the items of ``produce()``, produced in a forked child when ``fork`` (None:
    :func:`can_fork`).

    An exception raised in the child is raised here, where the stream reaches it; closing
    the iterator early stops the child.
    """
    if not (can_fork() if fork is None else fork):
        yield from produce()
        return
    ctx = multiprocessing.get_context("fork")
    receiver, sender = ctx.Pipe(duplex=False)
    child = ctx.Process(target=_produce_into, args=(produce, sender), daemon=True)
    child.start()
    sender.close()  # the child's end: EOF here once the child is gone
    try:
        while True:
            try:
                batch = receiver.recv()
            except EOFError:
                raise ForkedStreamError(
                    f"the producer process ended without finishing (exit code {child.exitcode})"
                ) from None
            if batch is None:
                return
            if isinstance(batch, BaseException):
                raise batch
            yield from batch
    finally:
        receiver.close()
        if child.is_alive():
            child.terminate()
        child.join()


def _produce_into(produce: Callable[[], Iterable[T]], sender: Connection) -> None:
    batch: list[T] = []
    try:
        for item in produce():
            batch.append(item)
            if len(batch) >= BATCH:
                sender.send(batch)
                batch = []
        if batch:
            sender.send(batch)
        sender.send(None)
    except Exception as exc:  # handed to the consumer, which raises it where it stands
        if batch:
            sender.send(batch)  # the items produced before it are delivered first
        try:
            sender.send(exc)
        except Exception:  # an exception that does not pickle: its text then
            sender.send(ForkedStreamError(f"{type(exc).__name__}: {exc}"))
    finally:
        sender.close()
