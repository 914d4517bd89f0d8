"""The forked stream: the same items in the same order as in-process, a child's exception
raised in the consumer, no child left behind; and an export identical whichever way the
solve topics were produced."""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Iterator
from pathlib import Path

import pytest

pytest.importorskip("rosbags")

from rosbags.highlevel import AnyReader

from mpcteleop.ros import forked_stream as fs
from mpcteleop.ros.trace_export import export_trace
from mpcteleop.sim.trace import Trace

needs_fork = pytest.mark.skipif(
    "fork" not in multiprocessing.get_all_start_methods(), reason="no fork on this platform"
)


def _items(n: int) -> Iterator[tuple[int, int, bytes]]:
    for i in range(n):
        yield i, os.getpid(), bytes([i % 256]) * (i % 7)


@needs_fork
def test_forked_items_equal_the_in_process_ones_in_order() -> None:
    n = 3 * fs.BATCH + 5  # a partial last batch too
    here = list(fs.forked_stream(lambda: _items(n), fork=False))
    there = list(fs.forked_stream(lambda: _items(n), fork=True))
    assert [(i, b) for i, _, b in there] == [(i, b) for i, _, b in here]
    assert {pid for _, pid, _ in here} == {os.getpid()}
    assert len({pid for _, pid, _ in there}) == 1 and there[0][1] != os.getpid()


class _ProducerError(ValueError):
    pass


def _fails_after(n: int) -> Iterator[int]:
    yield from range(n)
    raise _ProducerError(f"no more after {n}")


@needs_fork
def test_a_child_exception_is_raised_in_the_consumer_after_the_items_before_it() -> None:
    got: list[int] = []
    with pytest.raises(_ProducerError, match="no more after 10"):
        for item in fs.forked_stream(lambda: _fails_after(10), fork=True):
            got.append(item)
    assert got == list(range(10))
    assert multiprocessing.active_children() == []


def _endless() -> Iterator[int]:
    i = 0
    while True:
        yield i
        i += 1


@needs_fork
def test_closing_the_stream_early_stops_the_child() -> None:
    stream = fs.forked_stream(_endless, fork=True)
    assert [next(stream) for _ in range(5)] == list(range(5))
    stream.close()
    assert multiprocessing.active_children() == []


def _raw(bag: Path) -> list[tuple[str, int, bytes]]:
    with AnyReader([bag]) as reader:
        return [(c.topic, ns, bytes(raw)) for c, ns, raw in reader.messages()]


@needs_fork
def test_export_is_the_same_bag_with_or_without_the_fork(
    corridor_run: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    trace = Trace.load(corridor_run)
    produce_into = fs._produce_into
    marker = tmp_path / "producer.pid"

    def spy(produce, sender):  # type: ignore[no-untyped-def]
        marker.write_text(str(os.getpid()))  # in the child: its memory is not ours
        produce_into(produce, sender)

    monkeypatch.setattr(fs, "_produce_into", spy)
    monkeypatch.setattr(fs, "can_fork", lambda: True)
    export_trace(trace, tmp_path / "forked")
    monkeypatch.setattr(fs, "can_fork", lambda: False)
    export_trace(trace, tmp_path / "here")
    assert int(marker.read_text()) != os.getpid()  # the first export did fork
    forked, here = _raw(tmp_path / "forked"), _raw(tmp_path / "here")
    assert len(here) > 1000 and any(t == "/mpc/obstacles" for t, _, _ in here)
    assert forked == here
