"""Processes of the live-node tests: started with a private environment, always killed."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

SRC = str(Path(__file__).resolve().parents[1] / "src")


def free_port() -> int:
    """A TCP port free on loopback now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Procs:
    """Started processes, each in its own group; :meth:`close` kills every one."""

    def __init__(self, env: dict[str, str], logs: Path) -> None:
        self.env, self.logs, self.procs = env, logs, []  # type: ignore[var-annotated]

    def start(self, name: str, args: list[str]) -> subprocess.Popen[bytes]:
        out = open(self.logs / f"{name}.log", "wb")  # noqa: SIM115 - closed with the process
        p = subprocess.Popen(args, env=self.env, stdout=out, stderr=subprocess.STDOUT,
                             start_new_session=True)  # fmt: skip
        self.procs.append((name, p, out))
        return p

    def mpcteleop(self, name: str, args: list[str]) -> subprocess.Popen[bytes]:
        return self.start(name, [sys.executable, "-m", "mpcteleop.cli", *args])

    def log(self, name: str) -> str:
        return (self.logs / f"{name}.log").read_text(errors="replace")

    def wait_for(self, name: str, text: str, timeout_s: float) -> None:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if text in self.log(name):
                return
            if any(n == name and p.poll() is not None for n, p, _ in self.procs):
                break  # it ended: no use waiting
            time.sleep(0.2)
        raise AssertionError(f"{name} did not say {text!r} in {timeout_s} s:\n{self.log(name)}")

    def close(self) -> None:
        for _, p, out in reversed(self.procs):
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
                try:
                    p.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    os.killpg(p.pid, signal.SIGKILL)
                    p.wait(timeout=5)
            out.close()


@contextmanager
def procs(env: dict[str, str], logs: Path) -> Iterator[Procs]:
    """:class:`Procs` that are killed however the block ends."""
    group = Procs({**os.environ, "PYTHONPATH": SRC, **env}, logs)
    try:
        yield group
    finally:
        group.close()
