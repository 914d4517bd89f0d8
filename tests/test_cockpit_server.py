"""The cockpit's server over real sockets (uvicorn in a thread): which Host names it answers
for the address it is bound to, and who drives when the driver leaves."""

from __future__ import annotations

import http.client
import json
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

pytest.importorskip("uvicorn")
pytest.importorskip("websockets")

from mpcteleop.cli.drive import _bind
from mpcteleop.cockpit.server import Hub, build_app
from mpcteleop.cockpit.session import DriveSession, DriveSetup, WorldChoice
from mpcteleop.params import SystemParams


def _own_address() -> str | None:
    """This machine's address on its default route, found independently of the server."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.connect(("192.0.2.1", 9))
        except OSError:
            return None
        address = str(s.getsockname()[0])
    return None if address.startswith("127.") else address


class Served:
    """``build_app`` under uvicorn on ``bind`` (port 0), its session not started."""

    def __init__(self, bind: str) -> None:
        import uvicorn

        setup = DriveSetup(
            params=SystemParams(),
            worlds={"corridor": WorldChoice(scenario="corridor")},
            world="corridor",
            assist="none",
            out_dir=Path("unused"),
        )
        self.session = DriveSession(setup, lambda text: None)
        sock = _bind(bind, 0)
        self.port = int(sock.getsockname()[1])
        app = build_app(self.session, Hub(), bind, self.port)
        self.server = uvicorn.Server(uvicorn.Config(app, log_level="warning", lifespan="on"))
        self.thread = threading.Thread(
            target=self.server.run, kwargs={"sockets": [sock]}, daemon=True
        )
        self.thread.start()
        deadline = time.monotonic() + 10
        while not self.server.started and time.monotonic() < deadline:
            time.sleep(0.02)
        assert self.server.started

    def status(self, connect_to: str, host: str) -> int:
        """The status of ``GET /`` sent to ``connect_to`` with the header ``Host: host``."""
        conn = http.client.HTTPConnection(connect_to, self.port, timeout=5)
        try:
            conn.putrequest("GET", "/", skip_host=True)
            conn.putheader("Host", host)
            conn.endheaders()
            return conn.getresponse().status
        finally:
            conn.close()

    def close(self) -> None:
        self.server.should_exit = True
        self.thread.join(timeout=5)


@pytest.fixture
def served(request: pytest.FixtureRequest) -> Iterator[Served]:
    s = Served(request.param)
    yield s
    s.close()


EVIL = ("evil.example", "127.0.0.1.evil.example", "localhost.evil.example")


@pytest.mark.parametrize("served", ["0.0.0.0"], indirect=True)
def test_bound_to_every_interface_it_answers_each_local_address_and_no_other(
    served: Served,
) -> None:
    port = served.port
    for name in ("127.0.0.1", "localhost", socket.gethostname()):
        assert served.status("127.0.0.1", f"{name}:{port}") == 200, name
    own = _own_address()
    if own is not None:  # the machine's address, asked through that address
        assert served.status(own, f"{own}:{port}") == 200
    for name in EVIL:
        assert served.status("127.0.0.1", f"{name}:{port}") == 400, name


@pytest.mark.parametrize("served", ["127.0.0.1"], indirect=True)
def test_bound_to_loopback_it_answers_only_loopback_names(served: Served) -> None:
    port = served.port
    assert served.status("127.0.0.1", f"127.0.0.1:{port}") == 200
    assert served.status("127.0.0.1", f"localhost:{port}") == 200
    own = _own_address()
    if own is not None:
        assert served.status("127.0.0.1", f"{own}:{port}") == 400
    for name in EVIL:
        assert served.status("127.0.0.1", f"{name}:{port}") == 400, name


def test_bound_to_one_address_it_answers_that_address_only() -> None:
    own = _own_address()
    if own is None:
        pytest.skip("no address besides the loopback")
    served = Served(own)
    try:
        assert served.status(own, f"{own}:{served.port}") == 200
        assert served.status(own, f"127.0.0.1:{served.port}") == 400
        assert served.status(own, f"localhost:{served.port}") == 400
    finally:
        served.close()


@pytest.mark.parametrize("served", ["0.0.0.0"], indirect=True)
def test_a_page_at_the_machines_address_gets_its_websocket(served: Served) -> None:
    """Bound to every interface, a page loaded from the machine's address drives (its
    WebSocket's Origin is that address); a foreign Origin is still refused."""
    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    own = _own_address() or "127.0.0.1"
    url = f"ws://{own}:{served.port}/ws"
    with connect(url, origin=f"http://{own}:{served.port}", open_timeout=5) as ws:
        assert json.loads(ws.recv(timeout=5))["role"] == "driver"
    with pytest.raises(InvalidStatus), connect(url, origin="http://evil.example", open_timeout=5):
        pass


# ---------------------------------------------------------------- who drives


def _next(ws: Any, kind: str) -> dict[str, Any]:
    """The next message of type ``kind`` (others skipped); fails after 5 s."""
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline:
        m = json.loads(ws.recv(timeout=max(0.01, deadline - time.monotonic())) or "{}")
        if m.get("type") == kind:
            return m
    pytest.fail(f"no {kind} message")


def _input(seq: int, cursor: list[float]) -> str:
    return json.dumps({"type": "input", "seq": seq, "cursor": cursor, "clutch": False,
                       "hidden": False})  # fmt: skip


TAKE = json.dumps({"type": "control", "action": "take"})


@pytest.mark.parametrize("served", ["127.0.0.1"], indirect=True)
def test_a_viewer_takes_control_once_the_driver_left_and_only_then(served: Served) -> None:
    from websockets.sync.client import connect

    url, origin = f"ws://127.0.0.1:{served.port}/ws", f"http://127.0.0.1:{served.port}"
    op = served.session.operator
    with connect(url, origin=origin) as driver, connect(url, origin=origin) as viewer:
        assert _next(driver, "hello")["role"] == "driver"
        assert _next(viewer, "hello")["role"] == "viewer"
        assert _next(viewer, "role") == {"type": "role", "role": "viewer", "driven": True}
        viewer.send(TAKE)  # someone drives: refused
        assert "read-only" in _next(viewer, "error")["error"]
        driver.send(_input(1, [0.02, 0.0, 0.0]))
        time.sleep(0.2)
        assert op.cursor == (0.02, 0.0, 0.0)
        driver.close()  # the driver leaves: the hand lets go, every page is told
        assert _next(viewer, "role") == {"type": "role", "role": "viewer", "driven": False}
        assert op.cursor is None
        viewer.send(TAKE)
        assert _next(viewer, "role") == {"type": "role", "role": "driver", "driven": True}
        viewer.send(_input(1, [0.0, -0.03, 0.0]))
        time.sleep(0.2)
        assert op.cursor == (0.0, -0.03, 0.0)  # the new driver's hand
        with connect(url, origin=origin) as late:
            assert _next(late, "hello")["role"] == "viewer"
            late.send(TAKE)
            assert "read-only" in _next(late, "error")["error"]
            late.send(_input(5, [0.05, 0.05, 0.0]))
            assert "read-only" in _next(late, "error")["error"]
        assert op.cursor == (0.0, -0.03, 0.0)
