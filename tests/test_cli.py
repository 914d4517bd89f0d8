"""Every CLI command in a subprocess, headless."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "mpcteleop.cli", *args], capture_output=True, text=True, timeout=600
    )


def test_scenarios_lists_the_builtins() -> None:
    out = _cli("scenarios")
    assert out.returncode == 0
    for name in ("corridor", "corner", "arena", "wall"):
        assert name in out.stdout


def test_simulate_writes_trace_metrics_and_figure(tmp_path: Path) -> None:
    out = _cli(
        "simulate",
        "--scenario",
        "wall",
        "--assist",
        "none",
        "--operator",
        "careless",
        "--duration",
        "14",
        "--seed",
        "2",
        "--out",
        str(tmp_path),
        "--quiet",
    )
    assert out.returncode == 0, out.stderr
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    for key in (
        "scenario",
        "assist",
        "operator",
        "seed",
        "collisions",
        "contact_time_s",
        "min_clearance_m",
        "path_length_m",
        "duration_s",
        "tracking_rms_m",
        "realtime_factor",
    ):
        assert key in metrics
    assert metrics["collisions"] >= 1 and metrics["seed"] == 2
    assert (tmp_path / "run.png").stat().st_size > 10_000
    with np.load(tmp_path / "trace.npz") as tr:
        assert tr["x_s"].shape == (14000, 3)


def test_simulate_on_an_unseen_map_with_start(tmp_path: Path) -> None:
    f = tmp_path / "room.map"
    f.write_text(
        "2D-Map\nNumLines: 4\nLINES\n0 0 3000 0\n3000 0 3000 3000\n"
        "3000 3000 0 3000\n0 3000 0 0\nDATA\n"
    )
    out = _cli(
        "simulate",
        "--world",
        str(f),
        "--start",
        "1,1.5,0",
        "--operator",
        "careless",
        "--duration",
        "14",
        "--out",
        str(tmp_path / "o"),
        "--quiet",
    )
    assert out.returncode == 0, out.stderr
    m = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert m["collisions"] >= 1 and m["min_clearance_m"] >= -1e-12
    assert m["max_lateral_velocity_m_s"] < 1e-6


def test_map_without_home_needs_start(tmp_path: Path) -> None:
    f = tmp_path / "room.map"
    f.write_text("2D-Map\nLINES\n0 0 3000 0\nDATA\n")
    out = _cli(
        "simulate",
        "--world",
        str(f),
        "--operator",
        "careless",
        "--out",
        str(tmp_path / "o"),
        "--quiet",
    )
    assert out.returncode == 2 and "--start" in out.stderr


@pytest.mark.parametrize("args", [["--world", "missing.yaml"], ["--scenario", "nowhere"]])
def test_bad_input_exits_2_with_a_message(tmp_path: Path, args: list[str]) -> None:
    out = _cli("simulate", *args, "--out", str(tmp_path), "--quiet")
    assert out.returncode == 2 and "error" in out.stderr


def test_simulate_real_map_careless(shared_data: Path, tmp_path: Path) -> None:
    out = _cli(
        "simulate",
        "--world",
        str(shared_data / "maps" / "office.map"),
        "--operator",
        "careless",
        "--duration",
        "20",
        "--out",
        str(tmp_path),
        "--quiet",
    )
    assert out.returncode == 0, out.stderr
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["min_clearance_m"] >= -1e-12 and m["max_lateral_velocity_m_s"] < 1e-6


def test_bench_solver_small_set(tmp_path: Path) -> None:
    out = _cli(
        "bench",
        "solver",
        "--sets",
        "seg10",
        "--episodes",
        "2",
        "--steps",
        "2",
        "--json",
        str(tmp_path / "b.json"),
    )
    assert out.returncode == 0, out.stderr
    res = json.loads((tmp_path / "b.json").read_text())["seg10"]
    for solver in ("sqp", "slsqp"):
        for key in ("p50_ms", "p99_ms", "success_rate", "speedup_vs_reference", "cost_gap"):
            assert np.isfinite(res[solver][key])
    assert res["slsqp"]["speedup_vs_reference"] == 1.0


@pytest.mark.parametrize("sub", [["lines"], ["bench", "closed-loop"], ["reproduce"]])
def test_every_subcommand_has_help(sub: list[str]) -> None:
    out = _cli(*sub, "--help")
    assert out.returncode == 0 and "usage: mpcteleop" in out.stdout
