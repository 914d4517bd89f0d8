"""A recording's timing: the pace a paced run achieved (simulated over wall time), apart from
the loop's compute speed; recordings written beside the drive, each to its own folder; and a
reset built beside the loop, which drives on meanwhile."""

from __future__ import annotations

import itertools
import json
import queue
import time
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest

from mpcteleop.cockpit.pacing import PaceMeter, Pacer
from mpcteleop.cockpit.schema import ControlMessage
from mpcteleop.cockpit.session import DriveSession, DriveSetup, WorldChoice
from mpcteleop.params import SystemParams


class Clock:
    def __init__(self) -> None:
        self.t = 50.0

    def __call__(self) -> float:
        return self.t


def test_the_paced_time_leaves_out_the_pauses() -> None:
    clock = Clock()
    pacer = Pacer(0.001, clock=clock)
    clock.t += 5.0
    pacer.pause()
    clock.t += 3.0
    assert pacer.running_s() == pytest.approx(5.0)  # a pause in progress counts neither
    pacer.resume()
    clock.t += 2.0
    assert pacer.running_s() == pytest.approx(7.0)


def test_a_live_view_that_paces_at_half_real_time_reports_half() -> None:
    """The observer (a live view) lets 40 ms of wall time pass per 20 ms of simulated time:
    the pace achieved is 0.5, whatever the loop's compute speed (moved to its own key)."""
    clock = Clock()

    def slow_view(snap: Any) -> None:
        clock.t += 0.04

    meter = PaceMeter(slow_view, clock=clock)
    for k in range(51):  # snapshots every 20 ms of simulated time, 0 ... 1 s
        meter(SimpleNamespace(t_s=0.02 * k))  # type: ignore[arg-type]
    timing = meter.timing({"realtime_factor": 7.31})
    assert timing["realtime_factor"] == pytest.approx(0.5)
    assert timing["paced_wall_time_s"] == pytest.approx(2.0)
    assert timing["compute_realtime_factor"] == 7.31


def _messages(session_out: queue.Queue[dict[str, Any]], kind: str, n: int) -> list[dict[str, Any]]:
    got: list[dict[str, Any]] = []
    deadline = time.monotonic() + 60  # a cold writer imports matplotlib first
    while len(got) < n and time.monotonic() < deadline:
        try:
            m = session_out.get(timeout=0.5)
        except queue.Empty:
            continue
        if m.get("type") == kind:
            got.append(m)
        assert m.get("type") != "error", m
    assert len(got) == n, f"{len(got)} of {n} {kind} messages"
    return got


def test_a_paced_recording_reports_the_pace_it_kept_and_each_gets_its_folder(
    tmp_path: Path,
) -> None:
    """Two recordings stopped back to back (the first still being written) land in run-001
    and run-002; each manifest's realtime_factor is the pace of the drive, about 1, while
    compute_realtime_factor is simulated time over the time spent computing ticks."""
    out: queue.Queue[dict[str, Any]] = queue.Queue()

    def send(text: str) -> None:
        if not text.startswith('{"type": "frame"'):
            out.put(json.loads(text))

    setup = DriveSetup(
        params=SystemParams(),
        worlds={"arena": WorldChoice(scenario="arena")},
        world="arena",
        assist="none",
        out_dir=tmp_path,
    )
    session = DriveSession(setup, send)
    session.start()
    try:
        for _ in range(2):
            session.submit(ControlMessage("record"))
            time.sleep(1.5)
            session.submit(ControlMessage("stop"))
        recorded = _messages(out, "recorded", 2)
    finally:
        session.stop()
    assert sorted(Path(m["path"]).name for m in recorded) == ["run-001", "run-002"]
    for m in recorded:
        manifest = json.loads((Path(m["path"]) / "manifest.json").read_text())
        metrics = json.loads((Path(m["path"]) / "metrics.json").read_text())
        simulated, paced = manifest["duration_s"], manifest["paced_wall_time_s"]
        assert manifest["realtime_factor"] == pytest.approx(simulated / paced)
        assert 0.85 < manifest["realtime_factor"] <= 1.01  # paced: never ahead of real time
        compute = simulated / manifest["wall_time_s"]
        assert manifest["compute_realtime_factor"] == pytest.approx(compute)
        assert metrics["realtime_factor"] == pytest.approx(manifest["realtime_factor"])


def test_a_reset_is_built_beside_the_loop_and_the_frames_go_on(tmp_path: Path) -> None:
    """A new simulation that takes 0.6 s to build (a cold assistance compiles) does not
    stall the frames: the old run drives on at 100 frames/s until the new one takes over,
    whose clock starts again from zero."""
    stamps: list[tuple[float, float]] = []  # (wall [s], the frame's simulated time [s])
    worlds: list[float] = []

    def send(text: str) -> None:
        m = json.loads(text)
        if m["type"] == "frame":
            stamps.append((time.perf_counter(), m["t"]))
        elif m["type"] == "world":
            worlds.append(time.perf_counter())

    setup = DriveSetup(
        params=SystemParams(),
        worlds={"arena": WorldChoice(scenario="arena")},
        world="arena",
        assist="none",
        out_dir=tmp_path,
    )
    session = DriveSession(setup, send)
    session.start()
    make = session._make

    def slow_make(*args: Any) -> Any:
        time.sleep(0.6)
        return make(*args)

    session._make = slow_make  # type: ignore[method-assign]
    try:
        time.sleep(1.0)
        asked = time.perf_counter()
        session.submit(ControlMessage("reset"))
        time.sleep(1.5)
    finally:
        session.stop()
    assert len(worlds) == 2 and worlds[1] - asked >= 0.6  # put in place once built
    around = [w for w, _ in stamps if asked - 0.5 <= w <= asked + 1.5]
    gaps = [b - a for a, b in itertools.pairwise(around)]
    assert max(gaps) < 0.3  # frames every 10 ms meanwhile: no 0.6 s freeze
    after = [t for w, t in stamps if w > worlds[1]]
    assert after and after[0] < 0.1  # the new run's clock


def test_simulate_paced_by_its_live_view_reports_the_pace_it_kept(tmp_path: Path) -> None:
    """``simulate --foxglove`` paces the run to the wall clock: its realtime_factor is the
    simulated over the wall time of the paced loop (no more than real time, give or take
    the pacing's start), the compute speed apart and faster."""
    pytest.importorskip("foxglove")
    import subprocess
    import sys

    run = subprocess.run(
        [sys.executable, "-m", "mpcteleop.cli", "simulate", "--scenario", "wall", "--duration",
         "2", "--out", str(tmp_path / "run"), "--foxglove", "127.0.0.1:0", "--quiet"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    manifest = json.loads((tmp_path / "run" / "manifest.json").read_text())
    metrics = json.loads((tmp_path / "run" / "metrics.json").read_text())
    paced = manifest["paced_wall_time_s"]
    assert 1.0 < paced < 2.5  # about the 2 s simulated, less the snapshot before the first
    assert metrics["realtime_factor"] == pytest.approx(manifest["realtime_factor"])
    assert manifest["realtime_factor"] < 2.0  # the pace, not the compute speed
    assert manifest["compute_realtime_factor"] > manifest["realtime_factor"]
