"""The cockpit's simulation thread: the loop paced to the wall clock, its controls, its frames.

One :class:`DriveSession` owns the :class:`~mpcteleop.sim.loop.Simulation` and is the only
thread that touches it. The server hands it the driver's input (through the coupling
operator, read at the next tick) and controls (a queue, drained between ticks); it hands
the server JSON texts to broadcast: a frame every :data:`FRAME_TICKS` ticks (100 Hz), the
world after a reset or a switch, and the outcome of a recording.

Nothing slow runs on the loop's thread: a reset, a switch or a new recording builds its
simulation in a thread beside it (the old one drives on until it is ready), and a stopped
recording is written by a worker process (:mod:`.recording`); only the trace's assembly is
done here, with the pacer paused, so it is not owed as lateness.

A recording starts from a reset (the world's start pose, the run's seed), so that the
hand-force CSV it writes replays to the same trajectory through ``mpcteleop simulate
--operator replay:FILE`` (the CSV carries every tick's hand force and clutch, written to
read back exactly).
"""

from __future__ import annotations

import json
import math
import queue
import shlex
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from ..avoidance.registry import ASSISTS, make_assist
from ..errors import MpcteleopError
from ..geometry import FloatArray
from ..outputs import json_text
from ..params import SystemParams
from ..sim.loop import RunInfo, Simulation
from ..sim.session import RunSpec, resolve_world, world_manifest
from ..sim.snapshot import Snapshot
from ..sim.world import World
from .coupling import CouplingGains, CouplingOperator
from .frames import frame, world_message
from .pacing import Pacer, paced_timing
from .recording import RecordingWriter
from .schema import ConfigMessage, ControlMessage

__all__ = ["FRAME_TICKS", "MAX_RECORDING_S", "DriveSession", "DriveSetup", "WorldChoice"]

FRAME_TICKS = 10  # a frame every 10 ms: input-to-frame latency stays within the 20 ms target
LIVE_TICKS = 20  # the Foxglove view's rate, as for ``simulate --foxglove``
MAX_RECORDING_S = 600.0  # a recording stops and is written after 10 min (memory)
_KEEP_S = 10.0  # without a recording, the simulation keeps only this much history
_MAX_BATCH = 200  # ticks run between two looks at the controls, when catching up
_BEHIND_RTF = 0.95  # below this real-time factor the terminal is told
_BEHIND_EVERY_S = 5.0


@dataclass(frozen=True, slots=True)
class WorldChoice:
    """A world the page may choose: a built-in scenario or the ``--world`` file."""

    scenario: str | None = None
    world_file: str | None = None
    # x [m], y [m], theta [deg] as given: a replay converts the same degrees the same way
    start_deg: tuple[float, float, float] | None = None

    def spec(self) -> RunSpec:
        """The run spec of this world, its start pose converted to radians."""
        start = None
        if self.start_deg is not None:
            x, y, th = self.start_deg
            start = (x, y, math.radians(th))
        return RunSpec(scenario=self.scenario, world_file=self.world_file, start=start)

    def cli_args(self) -> list[str]:
        """The ``simulate`` options that select this world."""
        args = ["--scenario", self.scenario] if self.scenario else ["--world", str(self.world_file)]
        if self.start_deg is not None:
            # one word with '=': argparse takes a separate "-0.2,..." for an option
            args.append("--start=" + ",".join(repr(v) for v in self.start_deg))
        return args


@dataclass(frozen=True, slots=True)
class DriveSetup:
    """What ``mpcteleop drive`` was asked: the worlds on offer, the first choice, the rest."""

    params: SystemParams
    worlds: dict[str, WorldChoice]
    world: str
    assist: str
    out_dir: Path
    preset_args: list[str] = field(default_factory=list)  # --preset/--params, for replays
    seed: int = 0
    live: LiveSink | None = None  # drive --foxglove: shown the world and a snapshot at 50 Hz


@dataclass(frozen=True, slots=True)
class _Built:
    """A simulation built for the session, and what it was built of."""

    sim: Simulation
    world: World
    world_name: str
    assist_name: str
    recording: bool
    world_text: str  # the world message for the pages


class LiveSink(Protocol):
    """A second viewer of the drive (the Foxglove view of ``drive --foxglove``)."""

    def show_world(self, walls: FloatArray) -> None:
        """A new run in the world of ``walls`` (M, 4) [m]: after a reset or a world switch."""

    def observe(self, frame: Snapshot) -> None:
        """Show one snapshot of the run (every :data:`LIVE_TICKS` ticks: 50 Hz)."""


class DriveSession:
    """The simulation thread (module notes); ``send`` broadcasts one JSON text to the pages."""

    def __init__(self, setup: DriveSetup, send: Callable[[str], None]) -> None:
        self.setup = setup
        self._send = send
        self.operator = CouplingOperator(CouplingGains.from_params(setup.params))
        self._commands: queue.Queue[ControlMessage | ConfigMessage] = queue.Queue()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.world_name, self.assist_name = setup.world, setup.assist
        self._world: World | None = None
        self._sim: Simulation | None = None
        self._pacer = Pacer(setup.params.sim.tick_s)
        self._recording = False
        self._world_text = ""
        self._last_sweep = self._last_solve = -1
        self._behind_told = 0.0
        self._late_p99_ms = float("nan")  # refreshed once a second (a percentile is not free)
        self._writer = RecordingWriter()
        self._builds = 0  # simulations asked of builder threads
        self._asked = (setup.world, setup.assist)  # the last asked for, a build in flight too
        self._ready: queue.Queue[tuple[int, _Built]] = queue.Queue()

    # ------------------------------------------------------------------ from other threads

    def start(self) -> None:
        """Build the first simulation here (its errors reach the caller), then run the loop."""
        self._build()
        self._thread = threading.Thread(target=self._loop, name="mpcteleop-sim", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """End the simulation thread (waits up to 5 s) and finish writing the recordings
        stopped before; a recording in progress is not written."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        self._writer.close()

    def submit(self, message: ControlMessage | ConfigMessage) -> None:
        """A control or a switch, carried out by the loop between two ticks."""
        self._commands.put(message)

    @property
    def world_text(self) -> str:
        """The current world message (for a page that just connected)."""
        return self._world_text

    def hello(self, role: str) -> dict[str, Any]:
        """The ``hello`` message for a page that connected as ``role`` ('driver' or 'viewer'):
        the worlds and assistances it may choose, and the coupling's gains."""
        g = self.operator.gains
        return {
            "type": "hello",
            "role": role,
            "worlds": list(self.setup.worlds),
            "assists": sorted(ASSISTS),
            "gains": {"stiffness": g.stiffness, "damping": g.damping, "limit": g.limit},
            "stale_after_s": self.operator.stale_after_s,
        }

    # ------------------------------------------------------------------ the loop's thread

    def _build(self) -> None:
        """A fresh simulation of the chosen world and assistance, built here (at the start)."""
        self._install(self._make(self.world_name, self.assist_name, self._recording))

    def _make(self, world_name: str, assist_name: str, recording: bool) -> _Built:
        """A fresh simulation of ``world_name`` under ``assist_name``, at the start pose;
        pure of the session's state, so a builder thread may run it beside the loop."""
        setup = self.setup
        world, _, label = resolve_world(setup.worlds[world_name].spec(), setup.params)
        assist = make_assist(assist_name, setup.params)
        info = RunInfo(scenario=label, assist=assist_name, operator="cockpit", seed=setup.seed)
        keep = None if recording else round(_KEEP_S / setup.params.sim.tick_s)
        sim = Simulation(
            world, setup.params, assist, self.operator, setup.seed, info, keep_ticks=keep
        )
        text = json.dumps(world_message(world, world_name, assist_name, setup.params))
        return _Built(sim, world, world_name, assist_name, recording, text)

    def _build_beside(self, world_name: str, assist_name: str, recording: bool) -> None:
        """Build the next simulation in a thread while the loop drives on; the loop puts it
        in place when it is ready (a reset does not stall the frames). The latest asked wins."""
        self._builds += 1
        number = self._builds
        self._asked = (world_name, assist_name)

        def run() -> None:
            try:
                built = self._make(world_name, assist_name, recording)
            except MpcteleopError as exc:  # a world file gone bad, a parameter refused
                self._send(json.dumps({"type": "error", "error": str(exc)}))
                return
            self._ready.put((number, built))

        threading.Thread(target=run, name="mpcteleop-build", daemon=True).start()

    def _install(self, built: _Built) -> None:
        """Drive ``built`` from now on: a new pacer, the world to every viewer."""
        setup = self.setup
        self._sim, self._world = built.sim, built.world
        self.world_name, self.assist_name = built.world_name, built.assist_name
        self._recording = built.recording
        self._pacer = Pacer(setup.params.sim.tick_s)
        self._last_sweep = self._last_solve = -1
        self._world_text = built.world_text
        self._send(self._world_text)
        if setup.live is not None:
            setup.live.show_world(built.world.walls)

    def _loop(self) -> None:
        while not self._stop.is_set():
            self._drain()
            sim, pacer = self._sim, self._pacer
            assert sim is not None  # built in start()
            for _ in range(min(pacer.due(), _MAX_BATCH)):
                sim.step()
                pacer.ticked()
                if sim.n % FRAME_TICKS == 0:
                    if sim.n % 1000 == 0:
                        self._late_p99_ms = pacer.lateness_p99_ms()
                    self._publish(sim)
                if self._recording and sim.t_s >= MAX_RECORDING_S:
                    self._finish_recording()
            if pacer.paused:
                self._publish(sim)
                self._stop.wait(0.05)
            else:
                self._tell_if_behind()
                time.sleep(pacer.seconds_to_next())

    def _drain(self) -> None:
        while True:  # a simulation built beside: put the latest asked for in place
            try:
                number, built = self._ready.get_nowait()
            except queue.Empty:
                break
            if number == self._builds:
                self._install(built)
        while True:
            try:
                msg = self._commands.get_nowait()
            except queue.Empty:
                return
            try:
                self._apply(msg)
            except MpcteleopError as exc:  # a world file gone bad, a parameter refused
                self._send(json.dumps({"type": "error", "error": str(exc)}))

    def _apply(self, msg: ControlMessage | ConfigMessage) -> None:
        if isinstance(msg, ConfigMessage):
            self._recording = False  # a recording in progress is dropped, as by a reset
            self._build_beside(
                msg.world or self._asked[0], msg.assist or self._asked[1], recording=False
            )
        elif msg.action == "reset":
            self._recording = False
            self._build_beside(*self._asked, recording=False)
        elif msg.action == "pause":
            self._pacer.pause()
        elif msg.action == "resume":
            self._pacer.resume()
        elif msg.action == "record":
            self._recording = False
            self._build_beside(*self._asked, recording=True)
        elif msg.action == "stop" and self._recording:
            self._finish_recording()

    def _publish(self, sim: Simulation) -> None:
        snap = sim.snapshot()
        pacer, op = self._pacer, self.operator
        rtf = pacer.realtime_factor()
        cursor = op.cursor
        state = {
            "rtf": round(rtf, 3) if math.isfinite(rtf) else None,
            "late_p99_ms": (
                round(self._late_p99_ms, 2) if math.isfinite(self._late_p99_ms) else None
            ),
            "paused": pacer.paused,
            "recording": round(sim.t_s, 1) if self._recording else None,
            "stale": op.stale,
            "ack": op.applied_seq,
            "cursor": None if cursor is None else [round(v, 5) for v in cursor],
        }
        self._send(json.dumps(frame(snap, state, self._last_sweep, self._last_solve)))
        self._last_sweep, self._last_solve = snap.sweep, snap.solves
        if self.setup.live is not None and sim.n % LIVE_TICKS == 0:
            self.setup.live.observe(snap)

    def _tell_if_behind(self) -> None:
        rtf = self._pacer.realtime_factor()
        now = time.monotonic()
        if rtf < _BEHIND_RTF and now - self._behind_told > _BEHIND_EVERY_S:
            self._behind_told = now
            print(
                f"mpcteleop drive: behind real time, real-time factor {rtf:.2f}",
                file=sys.stderr,
                flush=True,
            )

    def _finish_recording(self) -> None:
        """Hand the recorded trace to the writer process; the loop drives on.

        Assembling the trace is the one part done here (the simulation is this thread's):
        the pacer is paused meanwhile, so it is not owed as lateness.
        """
        sim, pacer = self._sim, self._pacer
        assert sim is not None
        running_s = pacer.running_s()
        paused = pacer.paused
        pacer.pause()
        trace = sim.trace()
        trace.manifest.update(world_manifest(sim.world))
        trace.manifest.update(paced_timing(trace.manifest, sim.t_s, running_s))
        sim.keep_last(round(_KEEP_S / self.setup.params.sim.tick_s))
        if not paused:
            pacer.resume()
        self._recording = False
        choice = self.setup.worlds[self.world_name]
        target = self._writer.next_target(self.setup.out_dir)
        replay = self._replay_command(target, choice, self.assist_name, trace)

        def done(error: str | None) -> None:
            if error is not None:
                self._send(
                    json.dumps({"type": "error", "error": f"recording not written: {error}"})
                )
                return
            print(f"mpcteleop drive: recorded {target}\n  replay: {replay}", flush=True)
            self._send(json_text({"type": "recorded", "path": str(target), "replay": replay}, None))

        self._writer.submit(trace, target, replay, done)

    def _replay_command(self, target: Path, choice: WorldChoice, assist: str, trace: Any) -> str:
        n = trace["t"].shape[0]
        args = [
            "mpcteleop", "simulate", *choice.cli_args(), "--assist", assist,
            *self.setup.preset_args, "--operator", f"replay:{target / 'hand_force.csv'}",
            "--duration", f"{n * self.setup.params.sim.tick_s:.3f}",
            "--seed", str(self.setup.seed), "--out", str(target.parent / (target.name + "-replay")),
        ]  # fmt: skip
        return shlex.join(args)
