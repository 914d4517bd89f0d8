"""``mpcteleop drive`` refuses bad input before it serves anything: exit code 2, a message
naming the option, the file or the value, no traceback."""

from __future__ import annotations

import socket
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest


def _drive(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "mpcteleop.cli", "drive", *args],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip


@pytest.fixture
def busy_port() -> Iterator[int]:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen(1)
        yield s.getsockname()[1]


def _refused(res: subprocess.CompletedProcess[str], *words: str) -> None:
    assert res.returncode == 2, res.stderr
    assert "Traceback" not in res.stderr
    for word in words:
        assert word in res.stderr


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--port", "70000"], ["--port", "70000"]),
        (["--start", "1,2"], ["--start", "1,2"]),
        (["--start", "1,2,nan"], ["--start"]),
        (["--scenario", "moon"], ["--scenario", "moon"]),
        (["--assist", "magic"], ["--assist", "magic"]),
        (["--preset", "nope"], ["--preset"]),
    ],
)
def test_bad_options_are_refused(args: list[str], words: list[str]) -> None:
    _refused(_drive(*args), *words)


def test_a_bad_world_file_is_named(tmp_path: Path) -> None:
    bad = tmp_path / "w.yaml"
    bad.write_text("walls: [[0, 0, 1]]\n")
    _refused(_drive("--world", str(bad), "--port", "0"), str(bad))
    _refused(_drive("--world", str(tmp_path / "missing.yaml"), "--port", "0"), "missing.yaml")


def test_a_port_in_use_is_refused(busy_port: int) -> None:
    _refused(_drive("--port", str(busy_port)), "--port", str(busy_port))


def test_another_host_than_localhost_warns(busy_port: int) -> None:
    res = _drive("--host", "0.0.0.0", "--port", str(busy_port))
    assert "warning: --host 0.0.0.0" in res.stderr and "other machines" in res.stderr
