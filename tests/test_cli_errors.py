"""Bad input at the command line: exit code 2, a message naming the option, key or file,
no traceback, and nothing written."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import pytest
from cli_inproc import CliResult, run_cli

from mpcteleop._signature import SIGNATURE
from mpcteleop.bench.closed_loop import SWEEP_FILES
from mpcteleop.cli import build_parser
from mpcteleop.cli import main as cli_main
from mpcteleop.config import DEFAULT_PRESET, PRESETS
from mpcteleop.outputs import write_signature

SIMULATE = ("simulate", "--scenario", "wall", "--operator", "careless", "--quiet")
SWEEP = ("bench", "closed-loop", "--methods", "none", "--kinds", "corridor", "--workers", "0")
SWEEP_RUN = (*SWEEP, "--runs", "1", "--duration", "1", "--quiet")


def _cli(*args: str) -> CliResult:
    return run_cli(*args)


def _refused(res: CliResult, *fragments: str) -> None:
    """Exit code 2, every fragment in the message, no traceback."""
    assert res.returncode == 2, (res.returncode, res.stderr)
    assert "Traceback" not in res.stderr, res.stderr
    for fragment in fragments:
        assert fragment in res.stderr, (fragment, res.stderr)


def _room_map(folder: Path) -> Path:
    """A MobileSim map of a 3 m square room without DATA points."""
    f = folder / "room.map"
    f.write_text("2D-Map\nLINES\n0 0 3000 0\n3000 0 3000 3000\n3000 3000 0 3000\n0 3000 0 0\n")
    return f


@pytest.mark.parametrize(
    ("args", "fragments"),
    [
        (["--duration", "0"], ["--duration 0:", "one tick", "a day"]),
        (["--duration", "0.0005"], ["--duration 0.0005:", "sim.tick_s = 0.001"]),
        (["--duration", "-1"], ["--duration -1:"]),
        (["--duration", "nan"], ["argument --duration", "'nan'"]),
        (["--duration", "inf"], ["argument --duration", "'inf'"]),
        (["--duration", "1e9"], ["--duration 1e+09:", "86400"]),
        (["--start=nan,2,0"], ["argument --start", "'nan,2,0'"]),
        (["--start=1,2"], ["argument --start", "X,Y,THETA_DEG"]),
        (["--seed", "-1"], ["argument --seed", "non-negative", "'-1'"]),
        (["--preset", "nope"], ["argument --preset", "'nope'"]),
    ],
)
def test_simulate_rejects_bad_arguments(
    tmp_path: Path, args: list[str], fragments: list[str]
) -> None:
    out = tmp_path / "run"
    _refused(_cli(*SIMULATE, *args, "--out", str(out)), *fragments)
    assert list(tmp_path.iterdir()) == []  # no --out, no temporary sibling


def test_latency_longer_than_the_run_is_refused(tmp_path: Path) -> None:
    f = tmp_path / "late.toml"
    f.write_text("[mpc]\nlatency_s = 0.8\n")
    out = tmp_path / "run"
    res = _cli(*SIMULATE, "--assist", "cbf", "--duration", "0.5", "--params", str(f),
               "--out", str(out))  # fmt: skip
    _refused(res, "--duration 0.5:", "mpc.latency_s = 0.8")
    assert not out.exists()


@pytest.mark.parametrize(
    ("args", "fragments"),
    [
        (["--line-step", "0"], ["argument --line-step", "'0'", "0.001"]),
        (["--line-step", "nan"], ["argument --line-step", "'nan'"]),
        (["--line-step", "1e-7"], ["argument --line-step", "'1e-7'"]),
        (["--max-scans", "0"], ["argument --max-scans", "'0'"]),
    ],
)
def test_lines_rejects_bad_arguments(tmp_path: Path, args: list[str], fragments: list[str]) -> None:
    room = _room_map(tmp_path)
    out = tmp_path / "segs"
    _refused(_cli("lines", str(room), *args, "--out", str(out)), *fragments)
    assert not out.exists()


def test_lines_minimum_step_is_accepted(tmp_path: Path) -> None:
    res = _cli("lines", str(_room_map(tmp_path)), "--line-step", "0.001", "--no-plot",
               "--out", str(tmp_path / "segs"))  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "segs" / "segments.json").is_file()


@pytest.mark.parametrize(
    ("args", "fragments"),
    [
        (["--runs", "0"], ["argument --runs", "'0'"]),
        (["--runs", "1", "--workers", "-1"], ["argument --workers", "'-1'"]),
        (["--runs", "1", "--seed", "-1"], ["argument --seed", "'-1'"]),
        (["--runs", "1", "--duration", "nan"], ["argument --duration", "'nan'"]),
        (["--runs", "1", "--duration", "0"], ["--duration 0:"]),
    ],
)
def test_bench_closed_loop_rejects_bad_arguments(
    tmp_path: Path, args: list[str], fragments: list[str]
) -> None:
    out = tmp_path / "sweep"
    _refused(_cli(*SWEEP, *args, "--out", str(out)), *fragments)
    assert not out.exists()


def test_corrupt_sweep_manifest_names_the_file(tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    out.mkdir()
    write_signature(out, "sweep", SWEEP_FILES)  # a sweep's folder, with a torn manifest
    manifest = out / "sweep.json"
    manifest.write_text('{"split": "train", "seed"')  # cut short
    _refused(_cli(*SWEEP_RUN, "--out", str(out)), f"{manifest}:1", "not a sweep manifest")
    assert manifest.read_text() == '{"split": "train", "seed"'
    assert sorted(p.name for p in out.iterdir()) == [SIGNATURE, "sweep.json"]


@pytest.mark.parametrize(
    ("args", "fragments"),
    [
        (["--episodes", "0"], ["argument --episodes", "'0'"]),
        (["--seed", "-1"], ["argument --seed", "'-1'"]),
        (["--solvers", "sqp:x,slsqp"], ["--solvers", "'sqp:x'"]),
        (["--solvers", "sqp-all:0,slsqp"], ["--solvers", "'sqp-all:0'"]),
        (["--sets", "seg11"], ["--sets", "seg11"]),
    ],
)
def test_bench_solver_rejects_bad_arguments(
    tmp_path: Path, args: list[str], fragments: list[str]
) -> None:
    out = tmp_path / "b.json"
    _refused(_cli("bench", "solver", *args, "--json", str(out)), *fragments)
    assert list(tmp_path.iterdir()) == []


def _command(name: str, tmp_path: Path) -> tuple[list[str], Path]:
    """A small invocation of every command that takes --preset, and where it writes."""
    out = tmp_path / "out"
    commands: dict[str, list[str]] = {
        "simulate": [*SIMULATE, "--duration", "1", "--out", str(out)],
        "reproduce": ["reproduce", "--quick", "--quiet", "--out", str(out)],
        "lines": ["lines", str(_room_map(tmp_path)), "--out", str(out)],
        "bench closed-loop": [*SWEEP_RUN, "--out", str(out)],
        "bench solver": ["bench", "solver", "--sets", "seg10", "--json", str(out)],
    }
    return commands[name], out


COMMANDS = ("simulate", "reproduce", "lines", "bench closed-loop", "bench solver")


BAD_PARAMS = {
    "mpc.horizon_steps": "[mpc]\nhorizon_steps = 10000\n",  # MemoryError before the limit
    "mpc.latency_s": "[mpc]\nlatency_s = 1e9\n",  # silently no assistance before
    "sim.tick_s": "[sim]\ntick_s = 1.0\n",
    "sonar.units[0][2]": "[sonar]\nunits = [[0.069, 0.136, nan]]\n",  # a blind robot before
}


def _bad_params(tmp_path: Path, key: str) -> Path:
    f = tmp_path / "bad.toml"
    f.write_text(BAD_PARAMS[key])
    return f


@pytest.mark.parametrize("key", sorted(BAD_PARAMS))
def test_params_limits_name_file_and_dotted_key(tmp_path: Path, key: str) -> None:
    f = _bad_params(tmp_path, key)
    args, out = _command("simulate", tmp_path)
    _refused(_cli(*args, "--params", str(f)), f"{f}: {key}", "must be")
    assert not out.exists()


@pytest.mark.parametrize("command", [c for c in COMMANDS if c != "simulate"])
def test_every_command_reads_params(tmp_path: Path, command: str) -> None:
    f = _bad_params(tmp_path, "mpc.horizon_steps")
    args, out = _command(command, tmp_path)
    _refused(_cli(*args, "--params", str(f)), f"{f}: mpc.horizon_steps must be", "10000")
    assert not out.exists()


@pytest.mark.parametrize("command", COMMANDS)
def test_every_command_offers_the_presets(tmp_path: Path, command: str) -> None:
    args, out = _command(command, tmp_path)
    _refused(_cli(*args, "--preset", "nope"), "argument --preset", "'nope'", *sorted(PRESETS))
    assert not out.exists()


def _parsed(argv: list[str]) -> argparse.Namespace:
    return build_parser().parse_args(argv)


def test_default_preset_everywhere_but_reproduce() -> None:
    assert _parsed(["reproduce"]).preset == "thesis"
    for argv in (["simulate", "--scenario", "wall"], ["lines", "x.map"],
                 ["bench", "closed-loop", "--runs", "1"], ["bench", "solver"]):  # fmt: skip
        assert _parsed(argv).preset == DEFAULT_PRESET, argv


def test_bench_solver_runs_with_the_chosen_parameters(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import mpcteleop.bench.solver as bench

    seen: dict[str, Any] = {}

    def fake(*args: Any, params: Any = None, **kwargs: Any) -> dict[str, Any]:
        seen["params"] = params
        return {}

    monkeypatch.setattr(bench, "run_solver_bench", fake)
    f = tmp_path / "p.toml"
    f.write_text("[mpc]\nradius_m = 0.4\n")
    assert cli_main(["bench", "solver", "--sets", "seg10", "--preset", "thesis"]) == 0
    assert seen["params"].sonar.mode == "thesis"
    assert cli_main(["bench", "solver", "--sets", "seg10", "--params", str(f)]) == 0
    assert seen["params"].mpc.radius_m == 0.4 and seen["params"].sonar.mode == "sensor"
