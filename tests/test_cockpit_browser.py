"""The cockpit driven through its own page in Chromium (Playwright, Debian's /usr/bin/chromium).

One ``mpcteleop drive`` server for the module; each test starts from a reset of the world it
needs. Set ``MPCTELEOP_SCREENSHOT=1`` to refresh ``docs/cockpit.png`` from the mid-drive shot.
"""

from __future__ import annotations

import os
import shlex
import shutil
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mpcteleop.sim.trace import Trace

pytestmark = pytest.mark.browser

CHROMIUM = "/usr/bin/chromium"
ROOT = Path(__file__).resolve().parents[1]


def _require_browser() -> Any:
    """Playwright's sync API, or a skip (a failure in CI, which must run these tests)."""
    problem = None
    if not Path(CHROMIUM).exists():
        problem = f"{CHROMIUM} is missing (apt-get install chromium)"
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        problem = "playwright is not installed (pip install -e '.[dev]')"
    if problem is not None:
        if os.environ.get("CI"):
            pytest.fail(f"browser tests cannot run in CI: {problem}")
        pytest.skip(problem)
    return sync_playwright


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, Path]]:
    _require_browser()
    out = tmp_path_factory.mktemp("drive")
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    # Facing the corridor's left wall (+y), 0.45 m of travel from contact: on the pad, up is
    # +y, so pushing up drives the robot forward into that wall.
    cmd = [sys.executable, "-m", "mpcteleop.cli", "drive", "--scenario", "corridor"]
    cmd += ["--start", "1.5,0,90"]
    cmd += ["--assist", "mpc-lines", "--port", "0", "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        url = None
        deadline = time.monotonic() + 300  # a cold kernel cache compiles first
        assert proc.stdout is not None
        while url is None and time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            if "cockpit at " in line:
                url = line.split("cockpit at ")[1].split()[0]
        if url is None:
            proc.kill()
            pytest.fail(f"drive did not start: {proc.communicate()[1]}")
        yield url, out
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    sync_playwright = _require_browser()
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, headless=True)
        yield b
        b.close()


def _open(browser: Any, url: str, want: str = "driver") -> Any:
    """A page connected in the role ``want`` (a closed driver's slot frees a moment later)."""
    page = browser.new_page(viewport={"width": 1280, "height": 760})
    for _ in range(30):
        page.goto(url)
        page.wait_for_function("window.cockpit && window.cockpit.role !== null && cockpit.frame")
        if page.evaluate("cockpit.role") == want:
            page.bring_to_front()  # the keyboard goes to the focused page
            return page
        time.sleep(0.2)
    pytest.fail(f"no {want} role")


@pytest.fixture
def page(server: tuple[str, Path], browser: Any) -> Iterator[Any]:
    p = _open(browser, server[0])
    yield p
    if not p.is_closed():
        p.close()


def _fresh(page: Any, assist: str) -> None:
    """Reset the corridor under ``assist`` and wait for its first frames."""
    page.evaluate("cockpit.world = null; cockpit.frame = null")
    if page.eval_on_selector("#assist", "e => e.value") != assist:
        page.select_option("#assist", assist)
    else:
        page.click("#reset")
    # A frame of the previous simulation can still arrive after the reset; its clock is
    # further on, so a frame between 0.2 s and 1.5 s is the new simulation's.
    page.wait_for_function(
        f"cockpit.world && cockpit.world.assist === '{assist}'"
        " && cockpit.frame && cockpit.frame.t > 0.2 && cockpit.frame.t < 1.5"
    )


def _frame(page: Any) -> dict[str, Any]:
    f: dict[str, Any] = page.evaluate("cockpit.frame")
    return f


def _drag(page: Any, du: float, dv: float) -> None:
    """Press on the pad's centre and drag by (du, dv) shares of its half size; keep pressing."""
    box = page.locator("#pad").bounding_box()
    cx, cy = box["x"] + box["width"] / 2, box["y"] + box["height"] / 2
    page.mouse.move(cx, cy)
    page.mouse.down()
    page.mouse.move(cx + du * box["width"] / 2, cy - dv * box["height"] / 2, steps=8)


def test_dragging_toward_a_wall_collides_unassisted(page: Any) -> None:
    _fresh(page, "none")
    y0 = _frame(page)["x_s"][1]
    _drag(page, 0.0, 0.95)  # toward the corridor's left wall (+y)
    page.wait_for_function("cockpit.frame.contacts > 0", timeout=15000)
    page.mouse.up()
    assert _frame(page)["x_s"][1] > y0 + 0.1


def test_dragging_toward_a_wall_under_mpc_lines_stops_short_and_pushes_back(
    page: Any, tmp_path: Path
) -> None:
    _fresh(page, "mpc-lines")
    _drag(page, 0.0, 0.95)
    page.wait_for_function("cockpit.feltArrowPx > 5", timeout=10000)  # f_c drawn
    time.sleep(2.0)  # keep pushing at the wall
    page.screenshot(path=str(tmp_path / "cockpit.png"))
    if os.environ.get("MPCTELEOP_SCREENSHOT"):
        shutil.copy(tmp_path / "cockpit.png", ROOT / "docs" / "cockpit.png")
    time.sleep(3.0)
    f = _frame(page)
    page.mouse.up()
    # It moved from the start (y = 0) toward the wall at y = 0.7, and kept r = 0.3 from it.
    assert 0.2 < f["x_s"][1] < 0.7 - 0.25
    assert f["contacts"] == 0 and not f["contact"]


def test_the_keyboard_alone_drives(page: Any) -> None:
    _fresh(page, "none")
    y0 = _frame(page)["x_s"][1]
    page.keyboard.down("w")
    time.sleep(1.0)
    page.keyboard.up("w")
    page.wait_for_function(f"cockpit.frame.x_s[1] > {y0 + 0.1}", timeout=5000)


def test_closing_the_tab_stops_the_robot(page: Any, server: tuple[str, Path], browser: Any) -> None:
    _fresh(page, "none")
    page.keyboard.down("w")
    page.wait_for_function("cockpit.frame.xd_s[1] > 0.05", timeout=5000)
    viewer = _open(browser, server[0], want="viewer")
    try:
        page.close()
        closed = time.monotonic()
        viewer.wait_for_function("cockpit.frame.stale === true", timeout=2000)
        viewer.wait_for_function(
            "Math.hypot(cockpit.frame.xd_s[0], cockpit.frame.xd_s[1]) < 0.005", timeout=3000
        )
        stopped_after = time.monotonic() - closed
        # 0.25 s to notice, then the robot's own loop brakes; plus the frame path.
        assert stopped_after < 1.5
    finally:
        viewer.close()


def test_bad_messages_are_refused_and_the_drive_goes_on(page: Any) -> None:
    _fresh(page, "none")
    page.evaluate(
        """() => {
        cockpit.ws.send('{bad json');
        cockpit.ws.send('x'.repeat(5000));
        cockpit.ws.send(JSON.stringify({type: 'input', seq: 1, cursor: [1e9, 0, 0],
                                        clutch: false, hidden: false}));
        cockpit.ws.send(JSON.stringify({type: 'control', action: 'explode'}));
    }"""
    )
    page.wait_for_function("cockpit.errors >= 4", timeout=3000)
    assert (
        "larger than" in page.evaluate("cockpit.lastError") or page.evaluate("cockpit.errors") >= 4
    )
    f0 = _frame(page)
    assert abs(f0["x_h"][0]) <= 0.1  # the huge cursor never reached the handle
    page.keyboard.down("w")
    time.sleep(1.0)
    page.keyboard.up("w")
    page.wait_for_function(f"cockpit.frame.x_s[1] > {f0['x_s'][1] + 0.1}", timeout=5000)


def test_a_recorded_drive_replays_to_the_same_trajectory(
    page: Any, server: tuple[str, Path], tmp_path: Path
) -> None:
    _fresh(page, "mpc-lines")
    page.click("#record")
    page.wait_for_function("cockpit.frame.recording !== null && cockpit.frame.recording > 0.2")
    for key, hold_s in (("w", 0.8), ("q", 0.4), (" ", 0.4), ("s", 0.5)):
        page.keyboard.down(key)
        time.sleep(hold_s)
        page.keyboard.up(key)
    page.click("#record")  # stop & save
    page.wait_for_function("document.getElementById('msg').textContent.startsWith('recorded')")
    runs = sorted(server[1].glob("run-*/replay.txt"))
    assert runs, "no recording written"
    run_dir = runs[-1].parent
    args = shlex.split(runs[-1].read_text())
    assert args[:2] == ["mpcteleop", "simulate"]
    out = tmp_path / "replay"
    args[args.index("--out") + 1] = str(out)
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    res = subprocess.run(
        [sys.executable, "-m", "mpcteleop.cli", *args[1:], "--quiet"],
        capture_output=True, text=True, env=env, timeout=300,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    drove, replayed = Trace.load(run_dir), Trace.load(out)
    assert drove["clutch"].any()  # the Space press is in the recording
    for name in ("x_s", "f_m", "f_c", "clutch", "collision"):
        np.testing.assert_array_equal(replayed[name], drove[name], err_msg=name)


def _force_after_release(page: Any, key: str, after_s: float) -> list[float]:
    """Hold ``key`` (or the mouse on the pad, for "mouse") 1 s, let go; |f_m| [N] of the
    frames between ``after_s`` and ``after_s`` + 0.1 s of simulated time after the release
    (from the page's strip)."""
    if key == "mouse":
        _drag(page, 0.0, 0.95)
    else:
        page.keyboard.down(key)
    time.sleep(1.0)
    pushed = page.evaluate("Math.hypot(cockpit.frame.f_m[0], cockpit.frame.f_m[1])")
    assert pushed > 4.0  # the push is on: 5 N at the rating
    if key == "mouse":
        page.mouse.up()
    else:
        page.keyboard.up(key)
    t_up = page.evaluate("cockpit.frame.t")  # the page's latest frame: at most the release
    page.wait_for_function(f"cockpit.frame.t > {t_up + after_s + 0.1}", timeout=5000)
    lo, hi = t_up + after_s, t_up + after_s + 0.1
    strip = page.evaluate(f"cockpit.strip.filter((s) => s[0] >= {lo} && s[0] <= {hi})")
    assert strip
    return [s[1] for s in strip]


def test_letting_go_springs_the_handle_back_unless_latched(page: Any) -> None:
    """Latch off (the default): released, the cursor returns to the handle's rest and the
    hand force is near zero within 0.5 s. Latch on (checkbox, or L; remembered): it stays."""
    _fresh(page, "none")
    assert page.evaluate("cockpit.latch") is False
    assert max(_force_after_release(page, "w", 0.5)) < 0.5
    assert max(_force_after_release(page, "mouse", 0.5)) < 0.5
    page.check("#latch")
    assert min(_force_after_release(page, "w", 0.5)) > 3.0  # latched: the push stays on
    page.reload()
    page.wait_for_function("window.cockpit && cockpit.role === 'driver' && cockpit.frame")
    assert page.evaluate("cockpit.latch") is True and page.is_checked("#latch")
    page.keyboard.press("l")  # the key toggles it back
    assert page.evaluate("cockpit.latch") is False and not page.is_checked("#latch")
