"""The cockpit without a browser: message schema, the virtual coupling, the pacing, the server's
gatekeeping, and the hand-force CSV a recording writes."""

from __future__ import annotations

import json
import math
import shlex
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mpcteleop.cli import build_parser
from mpcteleop.cockpit.coupling import CouplingGains, CouplingOperator, coupling_force
from mpcteleop.cockpit.pacing import Pacer
from mpcteleop.cockpit.schema import (
    MAX_MESSAGE_BYTES,
    ConfigMessage,
    ControlMessage,
    InputMessage,
    RateLimiter,
    parse_message,
)
from mpcteleop.cockpit.session import WorldChoice
from mpcteleop.errors import ProtocolError
from mpcteleop.params import SystemParams
from mpcteleop.sim.operators import OperatorView, read_hand_csv, write_hand_csv

WS = (0.1, 0.1, 1.0)
WORLDS, ASSISTS = ("corridor", "arena"), ("none", "mpc-lines")


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def _parse(obj: object) -> object:
    return parse_message(json.dumps(obj), WS, WORLDS, ASSISTS)


def _input(**change: object) -> dict[str, object]:
    msg: dict[str, object] = {
        "type": "input", "seq": 3, "cursor": [0.05, -0.02, 0.3], "clutch": False, "hidden": False
    }  # fmt: skip
    msg.update(change)
    return msg


# ---------------------------------------------------------------- schema


def test_valid_messages_parse_to_their_types() -> None:
    assert _parse(_input()) == InputMessage(3, (0.05, -0.02, 0.3), False, False)
    assert _parse({"type": "control", "action": "pause"}) == ControlMessage("pause")
    assert _parse({"type": "config", "assist": "none"}) == ConfigMessage(None, "none")


@pytest.mark.parametrize("seq", [0, 2**53 - 1])
def test_message_numbers_span_what_javascript_counts_exactly(seq: int) -> None:
    """A driver counts from 0, and its numbers stay exact up to 2^53 - 1."""
    message = _parse(_input(seq=seq))
    assert isinstance(message, InputMessage) and message.seq == seq


@pytest.mark.parametrize(
    ("text", "says"),
    [
        ("{bad", "not JSON"),
        ("[1, 2]", "JSON object"),
        ('{"type": "input", "seq": 1, "cursor": [NaN, 0, 0], "clutch": false, "hidden": false}',
         "NaN"),
        ('{"type": "input", "seq": 1, "cursor": [Infinity, 0, 0], "clutch": false, '
         '"hidden": false}', "Infinity"),
        (json.dumps(_input(cursor=[0.2, 0, 0])), "outside the workspace"),
        (json.dumps(_input(cursor=[0, 0])), "list of 3"),
        (json.dumps(_input(cursor=[True, 0, 0])), "finite number"),
        (json.dumps(_input(seq=-1)), "seq"),
        (json.dumps(_input(seq=1.5)), "seq"),
        (json.dumps(_input(seq=True)), "seq"),  # JSON true is no message number
        (json.dumps(_input(seq=2**53)), "seq"),
        (json.dumps(_input(clutch=1)), "clutch"),
        (json.dumps(_input(hidden=1)), "hidden"),
        (json.dumps(_input(hidden="no")), "hidden"),
        (json.dumps(_input(extra=1)), "unknown field"),
        (json.dumps({"type": "input", "seq": 1}), "missing field"),
        (json.dumps({"type": "control", "action": "explode"}), "action"),
        (json.dumps({"type": "control"}), "missing field 'action'"),
        (json.dumps({"type": "config", "world": "/etc/passwd"}), "world"),
        (json.dumps({"type": "config"}), "give world"),
        (json.dumps({"type": "teleport"}), "type"),
        (" " * (MAX_MESSAGE_BYTES + 1), "larger than"),
    ],
)  # fmt: skip
def test_bad_messages_are_refused_naming_the_problem(text: str, says: str) -> None:
    with pytest.raises(ProtocolError, match=says):
        parse_message(text, WS, WORLDS, ASSISTS)


@pytest.mark.parametrize("axis", range(3))
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_the_workspace_bounds_every_axis_on_both_sides(axis: int, sign: float) -> None:
    """The handle's workspace is symmetric about its centre: a cursor just inside the bound
    on either side of any axis is a pose, one just beyond it is refused."""
    inside, beyond = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
    inside[axis], beyond[axis] = sign * WS[axis] * 0.999, sign * WS[axis] * 1.001
    assert _parse(_input(cursor=inside)) == InputMessage(3, tuple(inside), False, False)
    with pytest.raises(ProtocolError, match="outside the workspace"):
        _parse(_input(cursor=beyond))


def test_the_size_limit_counts_the_bytes_on_the_wire() -> None:
    """A frame is limited in UTF-8 bytes, not in characters: a message of two-byte characters
    within the limit in characters but over it in bytes is refused; a short one is read."""
    over = json.dumps({"type": "config", "world": "é" * 600}, ensure_ascii=False)
    assert len(over) < MAX_MESSAGE_BYTES < len(over.encode("utf-8"))
    with pytest.raises(ProtocolError, match="larger than"):
        parse_message(over, WS, WORLDS, ASSISTS)
    fits = json.dumps({"type": "config", "world": "é" * 100}, ensure_ascii=False)
    with pytest.raises(ProtocolError, match="world"):  # read, and refused for its content
        parse_message(fits, WS, WORLDS, ASSISTS)


def test_binary_messages_are_refused() -> None:
    with pytest.raises(ProtocolError, match="binary"):
        parse_message(b"{}", WS, WORLDS, ASSISTS)


def test_the_rate_limiter_passes_a_burst_then_the_rate() -> None:
    clock = Clock()
    limiter = RateLimiter(rate_hz=100.0, burst=10, clock=clock)
    assert sum(limiter.allow() for _ in range(50)) == 10  # the burst, then nothing
    clock.t += 0.1001  # 10 more tokens
    assert sum(limiter.allow() for _ in range(50)) == 10


def test_an_idle_page_saves_up_no_more_than_one_burst() -> None:
    """Tokens accrue at the rate up to the burst and no further: however long the page was
    quiet, a flood then gets one burst through."""
    clock = Clock()
    limiter = RateLimiter(rate_hz=100.0, burst=10, clock=clock)
    clock.t += 3600.0
    assert sum(limiter.allow() for _ in range(1000)) == 10


# ---------------------------------------------------------------- the coupling


def _gains() -> CouplingGains:
    return CouplingGains.from_params(SystemParams())


def test_gains_follow_the_device_rating_and_workspace() -> None:
    g = _gains()
    assert g.limit == (5.0, 5.0, 1.0)
    assert g.stiffness[0] == pytest.approx(100.0)  # 5 N at half the 0.1 m workspace
    assert g.stiffness[2] == pytest.approx(1.0 / (0.5 * math.radians(60.0)))
    assert all(b == pytest.approx(0.02 * k) for b, k in zip(g.damping, g.stiffness, strict=True))


def test_the_spring_pulls_the_handle_toward_the_cursor() -> None:
    g = _gains()
    f = coupling_force(g, np.array([0.01, -0.02, 0.1]), np.zeros(3), np.zeros(3))
    np.testing.assert_allclose(f, [1.0, -2.0, 0.1 * g.stiffness[2]])


def test_the_damper_opposes_the_handle_velocity() -> None:
    g = _gains()
    f = coupling_force(g, np.zeros(3), np.zeros(3), np.array([0.5, -0.5, 1.0]))
    np.testing.assert_allclose(f, [-0.5 * g.damping[0], 0.5 * g.damping[1], -g.damping[2]])


def test_the_force_is_clipped_at_the_rating_and_never_nan() -> None:
    g = _gains()
    f = coupling_force(g, np.array([0.1, -0.1, 1.0]), np.array([-0.1, 0.1, -1.0]), np.zeros(3))
    np.testing.assert_array_equal(f, [5.0, -5.0, 1.0])
    bad = coupling_force(g, np.array([np.nan, 0.0, 0.0]), np.zeros(3), np.zeros(3))
    np.testing.assert_array_equal(bad, np.zeros(3))


def _view() -> OperatorView:
    z = np.zeros(3)
    return OperatorView(0.0, z, z, z, z, np.ones(3), np.array(WS), lambda: True)


def test_stale_hidden_or_released_input_lets_go_and_holds_the_clutch() -> None:
    clock = Clock()
    op = CouplingOperator(_gains(), clock=clock)
    assert op.step(_view()).clutch  # no driver yet
    op.set_input((0.01, 0.0, 0.0), clutch=False, hidden=False, seq=7)
    live = op.step(_view())
    assert not live.clutch and live.force[0] == pytest.approx(1.0) and op.applied_seq == 7
    clock.t += 0.24
    assert not op.step(_view()).clutch  # still fresh
    clock.t += 0.02  # 0.26 s without a message
    stale = op.step(_view())
    assert stale.clutch and not stale.force.any() and op.stale
    op.set_input((0.01, 0.0, 0.0), clutch=False, hidden=True, seq=8)
    assert op.step(_view()).clutch  # the tab is hidden
    op.set_input((0.01, 0.0, 0.0), clutch=True, hidden=False, seq=9)
    held = op.step(_view())
    assert held.clutch and not held.force.any() and not op.stale  # Space: indexing
    op.set_input((0.01, 0.0, 0.0), clutch=False, hidden=False, seq=10)
    op.step(_view())
    op.release()
    assert op.step(_view()).clutch  # the driver left
    assert op.applied_seq == -1  # its inputs are acknowledged no more: the next counts from 1


# ---------------------------------------------------------------- pacing


def _run_due(pacer: Pacer) -> int:
    n = pacer.due()
    for _ in range(n):
        pacer.ticked()
    return n


def test_simulated_time_never_runs_ahead_of_the_wall_clock() -> None:
    clock = Clock()
    pacer = Pacer(0.001, clock=clock)
    assert _run_due(pacer) == 1  # tick 0 is due at once
    assert _run_due(pacer) == 0  # tick 1 not before 1 ms
    total = 1
    for _ in range(1000):
        clock.t += 0.0007
        total += _run_due(pacer)
        wall = clock.t - 100.0
        assert (total - 1) * 0.001 <= wall + 1e-12  # the last tick run was due
        assert total * 0.001 > wall - 0.001 - 1e-12  # and no due tick is left
    assert pacer.realtime_factor() == pytest.approx(1.0, abs=0.01)
    assert pacer.seconds_to_next() <= 0.001


def test_a_pacer_that_falls_behind_writes_off_the_debt_and_says_so() -> None:
    clock = Clock()
    pacer = Pacer(0.001, clock=clock, max_lag_s=0.1)
    _run_due(pacer)
    for _ in range(1500):  # every tick takes 2 ms of wall time: half real time
        if pacer.due():
            clock.t += 0.002
            pacer.ticked()
        else:
            clock.t += 0.0005
    assert pacer.realtime_factor() == pytest.approx(0.5, abs=0.05)
    assert pacer.written_off_s > 0.0
    assert pacer.due() <= 101  # at most max_lag_s of catching up at once
    assert pacer.lateness_p99_ms() <= 100.0 + 2.0 + 1e-9


def test_a_pause_is_not_owed() -> None:
    clock = Clock()
    pacer = Pacer(0.001, clock=clock)
    _run_due(pacer)
    pacer.pause()
    clock.t += 5.0
    assert pacer.due() == 0
    pacer.resume()
    clock.t += 0.0105
    assert _run_due(pacer) == 10


# ---------------------------------------------------------------- the recording's CSV


def test_the_hand_force_csv_reads_back_bit_for_bit(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    t = np.arange(500) * 0.001
    force = rng.uniform(-5, 5, (500, 3))
    clutch = rng.random(500) < 0.2
    write_hand_csv(tmp_path / "f.csv", t, force, clutch)
    t2, f2, c2 = read_hand_csv(tmp_path / "f.csv")
    np.testing.assert_array_equal(t2, t)
    np.testing.assert_array_equal(f2, force)
    np.testing.assert_array_equal(c2, clutch)


def test_a_clutch_column_must_hold_zero_or_one(tmp_path: Path) -> None:
    from mpcteleop.errors import FormatError

    (tmp_path / "f.csv").write_text("t,f_x,f_y,tau,clutch\n0,0,0,0,0.5\n")
    with pytest.raises(FormatError, match=r"f\.csv:2: clutch is 0 or 1"):
        read_hand_csv(tmp_path / "f.csv")


# ---------------------------------------------------------------- the server's gatekeeping


@pytest.fixture
def client() -> tuple[Any, Any]:
    pytest.importorskip("starlette")
    pytest.importorskip("httpx")
    from starlette.testclient import TestClient

    from mpcteleop.cockpit.server import Hub, build_app
    from mpcteleop.cockpit.session import DriveSession, DriveSetup, WorldChoice

    setup = DriveSetup(
        params=SystemParams(),
        worlds={"corridor": WorldChoice(scenario="corridor")},
        world="corridor",
        assist="none",
        out_dir=Path("unused"),
    )
    session = DriveSession(setup, lambda text: None)  # not started: no simulation needed
    return TestClient(build_app(session, Hub(), "testserver", 80)), session


ORIGIN = {"origin": "http://testserver:80"}


def test_pages_need_this_host_and_no_foreign_origin(client: tuple[Any, Any]) -> None:
    tc, _ = client
    assert tc.get("/").status_code == 200
    assert tc.get("/", headers=ORIGIN).status_code == 200
    assert tc.get("/", headers={"origin": "http://evil.example"}).status_code == 403
    assert tc.get("/", headers={"host": "evil.example"}).status_code == 400
    assert tc.get("/static/cockpit.js").status_code == 200


def test_a_websocket_needs_this_origin(client: tuple[Any, Any]) -> None:
    from starlette.websockets import WebSocketDisconnect

    tc, _ = client
    for headers in ({}, {"origin": "http://evil.example"}):
        with pytest.raises(WebSocketDisconnect), tc.websocket_connect("/ws", headers=headers):
            pass


def test_a_bad_message_gets_an_error_and_changes_nothing(client: tuple[Any, Any]) -> None:
    tc, session = client
    with tc.websocket_connect("/ws", headers=ORIGIN) as ws:
        assert json.loads(ws.receive_text())["role"] == "driver"
        ws.receive_text()  # the world
        assert json.loads(ws.receive_text())["type"] == "role"
        ws.send_text(json.dumps(_input(cursor=[1e9, 0, 0])))
        assert "outside the workspace" in json.loads(ws.receive_text())["error"]
        assert session.operator.cursor is None
        ws.send_text(json.dumps(_input()))
        ws.send_text("{")
        assert "not JSON" in json.loads(ws.receive_text())["error"]
        assert session.operator.cursor == (0.05, -0.02, 0.3)
        with tc.websocket_connect("/ws", headers=ORIGIN) as viewer:
            assert json.loads(viewer.receive_text())["role"] == "viewer"
            viewer.receive_text()  # the world
            assert json.loads(viewer.receive_text())["type"] == "role"
            viewer.send_text(json.dumps(_input(cursor=[0.0, 0.0, 0.0])))
            assert "read-only" in json.loads(viewer.receive_text())["error"]
        assert session.operator.cursor == (0.05, -0.02, 0.3)
    assert session.operator.cursor is None  # the driver left


def test_drive_shows_a_live_view_each_world_and_snapshots_at_50_hz() -> None:
    """``drive --foxglove``: the session hands its second viewer the walls of each world it
    builds and a snapshot every 20 ticks, the same ones the page gets."""
    from mpcteleop.cockpit.session import LIVE_TICKS, DriveSession, DriveSetup, WorldChoice
    from mpcteleop.sim.scenarios import get_scenario

    class Sink:
        def __init__(self) -> None:
            self.walls: list[np.ndarray] = []
            self.ticks: list[int] = []

        def show_world(self, walls: np.ndarray) -> None:
            self.walls.append(walls)

        def observe(self, frame: Any) -> None:
            self.ticks.append(frame.tick)

    sink = Sink()
    setup = DriveSetup(
        params=SystemParams(),
        worlds={"corridor": WorldChoice(scenario="corridor"), "wall": WorldChoice(scenario="wall")},
        world="corridor",
        assist="none",
        out_dir=Path("unused"),
        live=sink,
    )
    session = DriveSession(setup, lambda text: None)
    session.start()
    try:
        time.sleep(0.5)
    finally:
        session.stop()
    assert len(sink.walls) == 1
    np.testing.assert_array_equal(sink.walls[0], get_scenario("corridor").world.walls)
    assert len(sink.ticks) >= 10  # about 25 in 0.5 s of real time
    assert all(t % LIVE_TICKS == 0 for t in sink.ticks)
    assert np.all(np.diff(sink.ticks) == LIVE_TICKS)


@pytest.mark.parametrize("start", [(-0.182, 0.176, 0.0), (-4.5, -1e-3, -90.0)])
def test_a_recorded_world_with_a_negative_start_reads_back_as_the_same_options(
    start: tuple[float, float, float],
) -> None:
    """The replay command of a recording selects the same world and start: a start whose
    first coordinate is negative must not read as an option of its own."""
    choice = WorldChoice(world_file="site.map", start_deg=start)
    words = shlex.split(shlex.join(["mpcteleop", "simulate", *choice.cli_args()]))
    args = build_parser().parse_args(words[1:])
    x, y, theta_deg = start
    assert args.world == "site.map" and args.start == (x, y, math.radians(theta_deg))
