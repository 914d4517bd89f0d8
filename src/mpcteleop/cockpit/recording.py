"""Writing a recording beside the drive: in a worker process, at a lower CPU priority.

The run folder's figure (matplotlib) and its files take about a second of CPU under load,
most of it holding the interpreter lock: in a thread of the drive's process it stalls the
1 kHz loop and the frames to the page. A worker process (``python -m
mpcteleop.cockpit.recording``, handed the pickled trace on its stdin) shares no lock with
them, and at ``nice`` +10 it yields the cores to the loop on a busy machine. A plain
subprocess, not :mod:`multiprocessing`: that would import the caller's main module again.
The folder is written whole or not at all (:func:`~mpcteleop.outputs.output_dir`).
"""

from __future__ import annotations

import contextlib
import os
import pickle
import subprocess
import sys
import threading
from collections.abc import Callable
from pathlib import Path

from ..errors import MpcteleopError
from ..outputs import output_dir
from ..sim.trace import Trace

__all__ = ["RecordingWriter", "write_recording"]

_NICE = 10  # the worker's priority below the loop's
_PACKAGE_ROOT = str(Path(__file__).resolve().parents[2])  # the worker imports this mpcteleop


def write_recording(trace: Trace, target: Path, replay: str) -> str | None:
    """Write the run folder of ``trace`` with its hand-force CSV and ``replay.txt`` at
    ``target``; None, or the error text."""
    from ..report.run_folder import write_run
    from ..sim.operators import write_hand_csv

    try:
        with output_dir(target, option="--out", force=False, kind="recording") as tmp:
            write_run(trace, tmp)
            write_hand_csv(tmp / "hand_force.csv", trace["t"], trace["f_m"], trace["clutch"])
            (tmp / "replay.txt").write_text(replay + "\n", encoding="utf-8")
    except (MpcteleopError, OSError) as exc:
        return str(exc)
    return None


class RecordingWriter:
    """Writes each recording in a worker process of its own (module notes)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._reserved: set[Path] = set()  # folders handed to a worker, not yet written
        self._threads: list[threading.Thread] = []

    def next_target(self, out: Path) -> Path:
        """``out/run-001``, ``run-002`` ...: the first neither on disk nor being written."""
        with self._lock:
            i = 1
            while (out / f"run-{i:03d}").exists() or out / f"run-{i:03d}" in self._reserved:
                i += 1
            target = out / f"run-{i:03d}"
            self._reserved.add(target)
            return target

    def submit(
        self, trace: Trace, target: Path, replay: str, done: Callable[[str | None], None]
    ) -> None:
        """Write ``trace`` at ``target`` (from :meth:`next_target`); ``done`` is then called
        (from another thread) with None or the error text."""
        thread = threading.Thread(
            target=self._run, args=(trace, target, replay, done), name="mpcteleop-record"
        )
        with self._lock:
            self._threads = [t for t in self._threads if t.is_alive()] + [thread]
        thread.start()

    def _run(
        self, trace: Trace, target: Path, replay: str, done: Callable[[str | None], None]
    ) -> None:
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(p for p in (_PACKAGE_ROOT, env.get("PYTHONPATH")) if p)
        try:
            payload = pickle.dumps((trace, target, replay), protocol=pickle.HIGHEST_PROTOCOL)
            res = subprocess.run(
                [sys.executable, "-m", "mpcteleop.cockpit.recording"],
                input=payload, capture_output=True, env=env, check=False,
            )  # fmt: skip
            error = res.stdout.decode("utf-8", "replace").strip() or None
            if res.returncode != 0:
                tail = res.stderr.decode("utf-8", "replace").strip().splitlines()[-1:]
                error = f"the writer process failed ({res.returncode}): {' '.join(tail)}"
        except OSError as exc:
            error = f"the writer process did not start: {exc}"
        finally:
            with self._lock:
                self._reserved.discard(target)
        done(error)

    def close(self) -> None:
        """Wait for the recordings handed over (a stopped recording is saved)."""
        with self._lock:
            threads = list(self._threads)
        for thread in threads:
            thread.join()


def _main() -> int:
    """The worker: read (trace, target, replay) pickled on stdin, write, print any error."""
    with contextlib.suppress(OSError, AttributeError):  # not on every platform
        os.nice(_NICE)
    trace, target, replay = pickle.loads(sys.stdin.buffer.read())
    error = write_recording(trace, target, replay)
    if error is not None:
        print(error, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(_main())
