"""Cockpit latency: an input message to the first state frame that reflects it, on localhost.

Starts ``mpcteleop drive`` (arena, mpc-lines by default) on a free port, connects as the
driver and sends a new cursor every 20 ms (50 Hz, as a page does); each frame echoes the
last input the loop used (``ack``), so the latency of message ``seq`` is the time from its
send to the first frame with ``ack >= seq``. Meanwhile the 1 kHz loop must keep real time:
the frames carry the real-time factor and the p99 lateness of its ticks. With Chromium at
/usr/bin/chromium and Playwright installed it also counts the page's animation frames.

    python benchmarks/bench_drive.py [--scenario arena] [--assist mpc-lines] [--seconds 10]

Targets (issue 13): p95 at most 20 ms; the page at 60 fps on the arena.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

TARGET_P95_MS = 20.0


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


def _page_fps(url: str, seconds: float = 3.0) -> float | None:
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        return None
    if not Path("/usr/bin/chromium").exists():
        return None
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path="/usr/bin/chromium")
        page = browser.new_page(viewport={"width": 1280, "height": 760})
        page.goto(url)
        page.wait_for_function("window.cockpit && cockpit.frame")
        count = page.evaluate(
            """(ms) => new Promise((done) => { let n = 0; const t0 = performance.now();
                const f = (t) => { n++; if (t - t0 < ms) requestAnimationFrame(f); else done(n); };
                requestAnimationFrame(f); })""",
            seconds * 1000,
        )
        browser.close()
    return float(count) / seconds


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="arena")
    ap.add_argument("--assist", default="mpc-lines")
    ap.add_argument("--seconds", type=float, default=10.0)
    args = ap.parse_args()
    out = Path("out") / "bench-drive"
    proc, url = _start(args.scenario, args.assist, out)
    try:
        time.sleep(1.0)
        latencies, frames = asyncio.run(_measure(url, args.seconds))
        fps = _page_fps(url)
    finally:
        proc.terminate()
        proc.wait(timeout=10)
    ms = np.array(latencies) * 1e3
    p50, p95 = np.percentile(ms, [50, 95])
    rtf = [float(f["rtf"]) for f in frames if f.get("rtf") is not None]  # type: ignore[arg-type]
    late = [f["late_p99_ms"] for f in frames if f.get("late_p99_ms") is not None]
    print(f"{args.scenario} / {args.assist}, {len(ms)} inputs over {args.seconds:g} s, localhost")
    print(f"input -> frame latency: p50 {p50:.1f} ms, p95 {p95:.1f} ms "
          f"(target p95 <= {TARGET_P95_MS:g} ms: {p95 / TARGET_P95_MS:.2f} of it)")  # fmt: skip
    if rtf:
        print(f"real-time factor: min {min(rtf):.3f}, median {np.median(rtf):.3f}")
    if late:
        print(f"tick lateness p99 (last 20 s of ticks): {late[-1]} ms")
    if fps is not None:
        print(f"page: {fps:.0f} animation frames/s in headless Chromium (target 60)")


if __name__ == "__main__":
    main()
