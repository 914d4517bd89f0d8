"""Cockpit latency: an input message to the first state frame that reflects it, on localhost.

Starts ``mpcteleop drive`` (arena, mpc-lines by default) on a free port, connects as the
driver and sends a new cursor every 20 ms (50 Hz, as a page does); each frame echoes the
last input the loop used (``ack``), so the latency of message ``seq`` is the time from its
send to the first frame with ``ack >= seq``. Meanwhile the 1 kHz loop must keep real time:
the frames carry the real-time factor and the p99 lateness of its ticks.

Then the longest gap between two frames around a reset and around "Stop & save" of a
recording (``--record`` s long), with a page watching in Chromium beside (unless
``--no-page``): the save must not stall the loop or the frames.

Then, with Chromium at /usr/bin/chromium and Playwright installed, the page itself drives
(W and S held in turn): its input rate, its animation frames, and the same latency measured
inside the page (``window.cockpitStats``): ``page`` when the page's main thread has the
frame to draw, ``link`` when the page's link worker (which owns the WebSocket) receives it.
The machine's load (1-minute average) is printed beside the figures.

    python benchmarks/bench_drive.py [--scenario arena] [--assist mpc-lines] [--seconds 10]
                                     [--record 10] [--no-page]

Targets: the raw WebSocket p95 at most 20 ms; in the page p95 at most 50 ms, 50 inputs/s.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

TARGET_P95_MS = 20.0
TARGET_PAGE_P95_MS = 50.0


def _start(scenario: str, assist: str, out: Path) -> tuple[subprocess.Popen[str], str]:
    cmd = [sys.executable, "-m", "mpcteleop.cli", "drive", "--scenario", scenario]
    cmd += ["--assist", assist, "--port", "0", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    for line in proc.stdout:
        if "cockpit at " in line:
            return proc, line.split("cockpit at ")[1].split()[0]
    raise SystemExit("mpcteleop drive did not start")


async def _measure(url: str, seconds: float) -> tuple[list[float], list[dict[str, object]]]:
    import websockets

    host = url.removeprefix("http://").rstrip("/")
    sent: dict[int, float] = {}
    latencies: list[float] = []
    frames: list[dict[str, object]] = []
    async with websockets.connect(f"ws://{host}/ws", origin=f"http://{host}") as ws:
        hello = json.loads(await ws.recv())
        if hello["role"] != "driver":
            raise SystemExit("another page drives this cockpit")
        done = asyncio.Event()

        async def send() -> None:
            seq, t0 = 0, time.perf_counter()
            while time.perf_counter() - t0 < seconds:
                seq += 1
                phase = 2 * math.pi * (time.perf_counter() - t0) / 4.0
                cursor = [0.03 * math.sin(phase), 0.03 * math.cos(phase), 0.0]
                sent[seq] = time.perf_counter()
                msg = {"type": "input", "seq": seq, "cursor": cursor}
                await ws.send(json.dumps({**msg, "clutch": False, "hidden": False}))
                await asyncio.sleep(0.02)
            done.set()

        async def receive() -> None:
            acked = 0
            while not done.is_set():
                m = json.loads(await ws.recv())
                if m["type"] != "frame":
                    continue
                now = time.perf_counter()
                frames.append(m)
                ack = int(m["ack"])
                for seq in range(acked + 1, ack + 1):
                    if seq in sent and seq == ack:  # superseded inputs are never shown
                        latencies.append(now - sent[seq])
                acked = max(acked, ack)

        await asyncio.gather(send(), receive())
    return latencies, frames


async def _gaps(url: str, record_s: float, watch: bool) -> dict[str, float]:
    """The longest gap between frames [ms] from 1 s before to 3 s after a reset, and after
    stopping a recording of ``record_s`` seconds (the save), as the driver sees them; with
    ``watch``, a page in Chromium watches meanwhile."""
    import websockets

    host = url.removeprefix("http://").rstrip("/")
    stamps: list[float] = []
    out: dict[str, float] = {}
    for _ in range(20):  # the previous driver's seat frees a moment after it left
        ws = await websockets.connect(f"ws://{host}/ws", origin=f"http://{host}")
        if json.loads(await ws.recv())["role"] == "driver":
            break
        await ws.close()
        await asyncio.sleep(0.2)
    else:
        raise SystemExit("another page drives this cockpit")
    async with ws:

        async def receive() -> None:
            async for text in ws:
                if str(text).startswith('{"type": "frame"'):
                    stamps.append(time.perf_counter())

        async def control(action: str) -> float:
            await ws.send(json.dumps({"type": "control", "action": action}))
            return time.perf_counter()

        reader = asyncio.create_task(receive())
        watcher = await asyncio.to_thread(_Watcher, url) if watch else None
        await asyncio.sleep(1.5)
        for label, before, action in (("reset", None, "reset"), ("stop & save", "record", "stop")):
            if before is not None:
                await control(before)
                await asyncio.sleep(record_s)
            t = await control(action)
            await asyncio.sleep(3.0)
            window = [s for s in stamps if t - 1.0 <= s <= t + 3.0]
            out[label] = max(np.diff(window)) * 1e3 if len(window) > 1 else math.inf
        reader.cancel()
        if watcher is not None:
            await asyncio.to_thread(watcher.close)
    return out


def _browser_ok() -> bool:
    """Playwright installed and Chromium at /usr/bin/chromium."""
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return False
    return Path("/usr/bin/chromium").exists()


class _Watcher:
    """A page in headless Chromium watching the drive (a viewer) from its own thread, as the
    page a person clicks "Stop & save" in would be: the gaps are measured beside it."""

    def __init__(self, url: str) -> None:
        import threading

        self._ready, self._done = threading.Event(), threading.Event()
        self._thread = threading.Thread(target=self._run, args=(url,), daemon=True)
        self._thread.start()
        self._ready.wait(timeout=60)

    def _run(self, url: str) -> None:
        from playwright.sync_api import sync_playwright

        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path="/usr/bin/chromium")
            page = browser.new_page(viewport={"width": 1280, "height": 760})
            page.goto(url)
            page.wait_for_function("window.cockpit && cockpit.frame")
            self._ready.set()
            self._done.wait()
            browser.close()

    def close(self) -> None:
        self._done.set()
        self._thread.join(timeout=30)


def _page(url: str, seconds: float) -> dict[str, float] | None:
    """The page driving for ``seconds``: inputs/s, animation frames/s, in-page latencies."""
    if not _browser_ok():
        return None
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path="/usr/bin/chromium")
        page = browser.new_page(viewport={"width": 1280, "height": 760})
        page.goto(url)
        page.wait_for_function("window.cockpit && cockpit.role !== null && cockpit.frame")
        if page.evaluate("cockpit.role") != "driver":
            page.click("#take")  # enabled once the previous driver's seat is free
            page.wait_for_function("cockpit.role === 'driver'")
        page.evaluate("cockpitStats.reset()")
        t0 = time.perf_counter()
        keys = ("w", "s")
        while time.perf_counter() - t0 < seconds:
            key = keys[int((time.perf_counter() - t0) / 0.5) % 2]
            page.keyboard.down(key)
            time.sleep(0.5)
            page.keyboard.up(key)
        s = page.evaluate(
            """() => ({sent: cockpitStats.sent, draws: cockpitStats.draws,
                frames: cockpitStats.frames, page: cockpitStats.latency_ms,
                link: cockpitStats.link_ms, s: (performance.now() - cockpitStats.t0) / 1000})"""
        )
        browser.close()
    page_ms, link_ms = np.array(s["page"]), np.array(s["link"])
    return {
        "inputs_per_s": s["sent"] / s["s"],
        "fps": s["draws"] / s["s"],
        "frames_per_s": s["frames"] / s["s"],
        "page_p50": float(np.percentile(page_ms, 50)),
        "page_p95": float(np.percentile(page_ms, 95)),
        "link_p50": float(np.percentile(link_ms, 50)),
        "link_p95": float(np.percentile(link_ms, 95)),
        "n": float(page_ms.size),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="arena")
    ap.add_argument("--assist", default="mpc-lines")
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--record", type=float, default=10.0, help="recording before the save [s]")
    ap.add_argument("--no-page", action="store_true", help="no page in Chromium")
    ap.add_argument("--watch-only", action="store_true", help="a page watches; none drives")
    args = ap.parse_args()
    out = Path("out") / "bench-drive"
    load0 = os.getloadavg()[0]
    proc, url = _start(args.scenario, args.assist, out)
    try:
        time.sleep(1.0)
        latencies, frames = asyncio.run(_measure(url, args.seconds))
        gaps = asyncio.run(_gaps(url, args.record, watch=not args.no_page and _browser_ok()))
        page = None if args.no_page or args.watch_only else _page(url, args.seconds)
    finally:
        proc.terminate()
        proc.wait(timeout=10)
    load = f"load average {load0:.2f} at the start, {os.getloadavg()[0]:.2f} at the end"
    ms = np.array(latencies) * 1e3
    p50, p95 = np.percentile(ms, [50, 95])
    rtf = [float(f["rtf"]) for f in frames if f.get("rtf") is not None]  # type: ignore[arg-type]
    late = [f["late_p99_ms"] for f in frames if f.get("late_p99_ms") is not None]
    print(f"{args.scenario} / {args.assist}, {len(ms)} inputs over {args.seconds:g} s, localhost")
    print(f"machine: {os.cpu_count()} cores, {load}")
    print(f"input -> frame latency: p50 {p50:.1f} ms, p95 {p95:.1f} ms "
          f"(target p95 <= {TARGET_P95_MS:g} ms: {p95 / TARGET_P95_MS:.2f} of it)")  # fmt: skip
    if rtf:
        print(f"real-time factor: min {min(rtf):.3f}, median {np.median(rtf):.3f}")
    if late:
        print(f"tick lateness p99 (last 20 s of ticks): {late[-1]} ms")
    for label, gap in gaps.items():
        print(f"longest frame gap around {label}: {gap:.0f} ms (frames every 10 ms)")
    if page is not None:
        print(
            f"page in headless Chromium: {page['inputs_per_s']:.1f} inputs/s (nominal 50), "
            f"{page['fps']:.0f} animation frames/s, {page['frames_per_s']:.0f} frames/s in"
        )
        print(f"in-page input -> frame latency ({page['n']:.0f} inputs): page p50 "
              f"{page['page_p50']:.1f} ms, p95 {page['page_p95']:.1f} ms; link p50 "
              f"{page['link_p50']:.1f} ms, p95 {page['link_p95']:.1f} ms "
              f"(target p95 <= {TARGET_PAGE_P95_MS:g} ms)")  # fmt: skip


if __name__ == "__main__":
    main()
