"""No run is ever lost or mixed: outputs are checked before the work, written whole or not
at all, hold strict JSON, and a sweep survives bad runs, interruptions and a killed parent."""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import mpcteleop.cli.lines as lines_cli
import mpcteleop.report.run_folder as run_folder
from mpcteleop._signature import SCHEMA, SIGNATURE
from mpcteleop.bench.closed_loop import RESULTS, RunTask, SweepConfig, read_results, run_sweep
from mpcteleop.bench.executors import InlineExecutor
from mpcteleop.bench.summary import write_summary
from mpcteleop.cli import main as cli_main
from mpcteleop.errors import ConfigError, FormatError
from mpcteleop.outputs import json_text, output_dir, output_file

SIMULATE = ["simulate", "--scenario", "wall", "--operator", "careless", "--duration", "1",
            "--quiet"]  # fmt: skip


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "mpcteleop.cli", *args], capture_output=True, text=True, timeout=300
    )


def _snapshot(folder: Path) -> dict[str, bytes]:
    """Every file under ``folder`` (and its siblings' names, to catch temporary leftovers)."""
    files = {str(p.relative_to(folder)): p.read_bytes() for p in folder.rglob("*") if p.is_file()}
    files["<siblings>"] = "\n".join(sorted(p.name for p in folder.parent.iterdir())).encode()
    return files


def _strict(text: str) -> Any:
    """Parse JSON that must not hold NaN or Infinity."""

    def reject(token: str) -> None:
        raise AssertionError(f"non-standard JSON constant {token}")

    return json.loads(text, parse_constant=reject)


# -- the helper module ---------------------------------------------------------------------


def test_json_text_writes_null_for_non_finite_and_plain_numpy() -> None:
    value = {"a": math.nan, "b": [np.float64(np.inf), np.int64(3)], "c": (1.5, -math.inf)}
    assert _strict(json_text(value)) == {"a": None, "b": [None, 3], "c": [1.5, None]}
    with pytest.raises(TypeError):
        json_text({"a": {1, 2}})


def test_output_dir_keeps_the_previous_output_when_the_work_fails(tmp_path: Path) -> None:
    target = tmp_path / "run"
    with output_dir(target, option="--out", force=False, kind="run") as tmp:
        (tmp / "m").write_text("first")
    before = _snapshot(target)
    with (
        pytest.raises(RuntimeError),
        output_dir(target, option="--out", force=True, kind="run") as tmp,
    ):
        (tmp / "m").write_text("second, half written")
        raise RuntimeError("the disk filled up")
    assert _snapshot(target) == before
    with output_dir(target, option="--out", force=True, kind="run") as tmp:
        (tmp / "m").write_text("second")
    assert (target / "m").read_text() == "second"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_output_dir_refuses_files_foreign_folders_and_existing_runs(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("x")
    (tmp_path / "home").mkdir()
    (tmp_path / "home" / "thesis.pdf").write_text("precious")
    with output_dir(tmp_path / "run", option="--out", force=False, kind="run") as tmp:
        (tmp / "m").write_text("old")
    cases = [("file", True, "is a file"), ("home", True, "not replaced, even with --force"),
             ("run", False, "use --force")]  # fmt: skip
    for name, force, message in cases:
        with (
            pytest.raises(ConfigError, match=message),
            output_dir(tmp_path / name, option="--out", force=force, kind="run"),
        ):
            raise AssertionError("the work must not start")
    assert (tmp_path / "home" / "thesis.pdf").read_text() == "precious"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file", "home", "run"]


# -- signatures: --force replaces only what the command wrote ------------------------------


def _extension(folder: Path) -> dict[str, bytes]:
    """A browser extension's folder: it holds a manifest.json, and is no run."""
    (folder / "icons").mkdir(parents=True)
    (folder / "manifest.json").write_text('{"manifest_version": 3, "name": "tabs"}')
    (folder / "background.js").write_text("chrome.tabs.onCreated.addListener(() => {});")
    (folder / "icons" / "16.png").write_bytes(b"\x89PNG")
    return _snapshot(folder)


def test_simulate_force_leaves_a_folder_it_did_not_write(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ext = tmp_path / "ext"
    before = _extension(ext)
    assert cli_main([*SIMULATE, "--out", str(ext), "--force"]) == 2
    err = capsys.readouterr().err
    assert f"--out {ext}: not a run" in err and "it holds background.js" in err
    assert "move it away" in err and "wall:" not in capsys.readouterr().out
    assert _snapshot(ext) == before


def test_simulate_bag_into_a_foreign_folder_is_refused_before_the_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("rosbags")
    ext = tmp_path / "ext"
    before = _extension(ext)
    out = tmp_path / "run"
    assert cli_main([*SIMULATE, "--out", str(out), "--bag", str(ext), "--force"]) == 2
    assert f"--bag {ext}: not a bag" in capsys.readouterr().err
    assert not out.exists() and _snapshot(ext) == before  # refused before the run


def test_a_run_with_a_foreign_file_is_refused_and_a_clean_one_replaced(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    assert cli_main([*SIMULATE, "--out", str(out)]) == 0
    (out / "notes.txt").write_text("the run where the robot stopped short")
    before = _snapshot(out)
    capsys.readouterr()
    assert cli_main([*SIMULATE, "--seed", "3", "--out", str(out), "--force"]) == 2
    err = capsys.readouterr().err
    assert f"--out {out}: holds notes.txt, which mpcteleop simulate did not write" in err
    assert _snapshot(out) == before
    (out / "notes.txt").unlink()
    assert cli_main([*SIMULATE, "--seed", "3", "--out", str(out), "--force"]) == 0
    assert json.loads((out / "metrics.json").read_text())["seed"] == 3
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def _refused(target: Path, kind: str, message: str) -> None:
    with (
        pytest.raises(ConfigError, match=re.escape(message)),
        output_dir(target, option="--out", force=True, kind=kind),
    ):
        raise AssertionError("the work must not start")


def test_force_refuses_a_nested_foreign_entry_another_kind_and_a_bad_signature(
    tmp_path: Path,
) -> None:
    target = tmp_path / "report"
    with output_dir(target, option="--out", force=False, kind="report") as tmp:
        (tmp / "corridor").mkdir()
        (tmp / "corridor" / "trace.npz").write_bytes(b"npz")
        (tmp / "report.md").write_text("# report")
    (target / "corridor" / "notes.md").write_text("mine")
    _refused(target, "report", "holds corridor/notes.md, which mpcteleop reproduce did not")
    (target / "corridor" / "notes.md").unlink()
    with output_dir(target, option="--out", force=True, kind="report") as tmp:
        (tmp / "report.md").write_text("# the report again")  # all its own: replaced
    assert sorted(p.name for p in target.iterdir()) == [SIGNATURE, "report.md"]
    _refused(target, "run", "holds a report (of mpcteleop reproduce), not a run")
    signature = target / SIGNATURE
    signature.write_text(signature.read_text().replace(SCHEMA, "mpcteleop.output/9"))
    _refused(target, "report", "has the schema 'mpcteleop.output/9'")
    signature.write_text('{"tool": "mpcteleop", "schema"')
    _refused(target, "report", f"its {SIGNATURE} cannot be read")
    assert (target / "report.md").read_text() == "# the report again"


def test_a_file_added_while_the_command_runs_keeps_the_old_output(tmp_path: Path) -> None:
    target = tmp_path / "run"
    with output_dir(target, option="--out", force=False, kind="run") as tmp:
        (tmp / "m").write_text("old")
    with (
        pytest.raises(ConfigError, match="changed while this command ran"),
        output_dir(target, option="--out", force=True, kind="run") as tmp,
    ):
        (tmp / "m").write_text("new")
        (target / "notes.txt").write_text("written by the user meanwhile")
    assert (target / "m").read_text() == "old" and (target / "notes.txt").is_file()
    with output_dir(tmp_path / "gone", option="--out", force=False, kind="run") as tmp:
        (tmp / "m").write_text("old")
    with output_dir(tmp_path / "gone", option="--out", force=True, kind="run") as tmp:
        (tmp / "m").write_text("new")
        shutil.rmtree(tmp_path / "gone")  # deleted by the user meanwhile: nothing to keep
    assert (tmp_path / "gone" / "m").read_text() == "new"


# -- leftovers of killed commands ----------------------------------------------------------


@pytest.fixture
def pids() -> Iterator[tuple[int, int]]:
    """A process that has ended and one that still runs (ended at the end of the test)."""
    done = subprocess.run([sys.executable, "-c", "pass"], check=True)
    assert done.returncode == 0
    ended = subprocess.Popen([sys.executable, "-c", "pass"])
    ended.wait()
    running = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
    try:
        yield ended.pid, running.pid
    finally:
        running.kill()
        running.wait()


def test_leftovers_of_an_ended_process_are_removed_a_running_ones_kept(
    tmp_path: Path, pids: tuple[int, int]
) -> None:
    ended, running = pids
    target = tmp_path / "run"
    dead = tmp_path / f".run.tmp-{ended}-0123abcd"
    live = tmp_path / f".run.tmp-{running}-0123abcd"
    dead_file = tmp_path / f".run.tmp-{ended}-89abcdef"
    other = tmp_path / f".runs.tmp-{ended}-0123abcd"  # another target's: not this one
    for folder in (dead, live, other):
        folder.mkdir()
        (folder / "trace.npz").write_bytes(b"half written")
    dead_file.write_text("half")
    with output_dir(target, option="--out", force=False, kind="run") as tmp:
        (tmp / "m").write_text("new")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["run", live.name, other.name])


def test_a_previous_output_moved_aside_by_an_ended_process_is_put_back(
    tmp_path: Path, pids: tuple[int, int]
) -> None:
    ended, _ = pids
    target = tmp_path / "run"
    with output_dir(target, option="--out", force=False, kind="run") as tmp:
        (tmp / "m").write_text("old")
    aside = tmp_path / f".run.old-{ended}-0123abcd"
    aside.mkdir()
    target.rename(aside / "run")  # killed between moving it aside and the final rename
    (tmp_path / f".run.tmp-{ended}-0123abcd").mkdir()
    with (
        pytest.raises(ConfigError, match="already holds a run"),
        output_dir(target, option="--out", force=False, kind="run"),
    ):
        raise AssertionError("the work must not start")
    assert (target / "m").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_output_file_is_replaced_whole(tmp_path: Path) -> None:
    target = tmp_path / "b.json"
    target.write_text("old")
    with (
        pytest.raises(ConfigError, match="use --force"),
        output_file(target, option="--json", force=False),
    ):
        raise AssertionError("the work must not start")
    with pytest.raises(RuntimeError), output_file(target, option="--json", force=True) as tmp:
        tmp.write_text("half")
        raise RuntimeError("interrupted")
    assert target.read_text() == "old"
    with output_file(target, option="--json", force=True) as tmp:
        tmp.write_text("new")
    assert target.read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.json"]


# -- simulate, lines, bench solver, reproduce ----------------------------------------------


def test_simulate_refuses_to_overwrite_without_force(tmp_path: Path) -> None:
    out = tmp_path / "run"
    assert _cli(*SIMULATE, "--out", str(out)).returncode == 0
    before = _snapshot(out)
    res = _cli(*SIMULATE, "--seed", "3", "--out", str(out))
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert f"--out {out}: already holds a run; use --force" in res.stderr
    assert _snapshot(out) == before
    res = _cli(*SIMULATE, "--seed", "3", "--out", str(out), "--force")
    assert res.returncode == 0, res.stderr
    assert json.loads((out / "metrics.json").read_text())["seed"] == 3
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_simulate_out_is_checked_before_the_run(tmp_path: Path) -> None:
    (tmp_path / "f").write_text("not a folder")
    for out, message in ((tmp_path / "f", "is a file"), (tmp_path / "f" / "run", "cannot create")):
        res = _cli(*SIMULATE, "--out", str(out))
        assert res.returncode == 2 and "Traceback" not in res.stderr
        assert f"--out {out}" in res.stderr and message in res.stderr
        assert "wall:" not in res.stdout  # no run was simulated
    assert (tmp_path / "f").read_text() == "not a folder"


def _break(monkeypatch: pytest.MonkeyPatch, module: Any, name: str) -> None:
    def fail(*args: Any, **kwargs: Any) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(module, name, fail)


@pytest.mark.parametrize("fails", ["run_metrics", "plot_run"])
def test_a_failed_write_leaves_the_previous_run_intact(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, fails: str
) -> None:
    out = tmp_path / "run"
    assert cli_main([*SIMULATE, "--out", str(out)]) == 0
    before = _snapshot(out)
    # The trace is already written when metrics.json (or run.png) cannot be.
    _break(monkeypatch, run_folder, fails)
    assert cli_main([*SIMULATE, "--seed", "5", "--out", str(out), "--force"]) == 1
    assert _snapshot(out) == before
    fresh = tmp_path / "fresh"
    assert cli_main([*SIMULATE, "--out", str(fresh)]) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_lines_output_is_whole_or_untouched(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    room = tmp_path / "room.map"
    room.write_text("2D-Map\nLINES\n0 0 3000 0\n3000 0 3000 3000\n3000 3000 0 3000\n")
    out = tmp_path / "segs"
    assert cli_main(["lines", str(room), "--out", str(out)]) == 0
    before = _snapshot(out)
    assert cli_main(["lines", str(room), "--out", str(out), "--no-plot"]) == 2
    _break(monkeypatch, lines_cli, "_plot")
    assert cli_main(["lines", str(room), "--out", str(out), "--force"]) == 1
    assert _snapshot(out) == before


def test_bench_solver_json_is_checked_before_the_work(tmp_path: Path) -> None:
    target = tmp_path / "b.json"
    target.write_text("{}\n")
    (tmp_path / "f").write_text("x")
    for path, message in ((target, "already exists; use --force"), (tmp_path, "is a folder"),
                          (tmp_path / "f" / "b.json", "cannot create")):  # fmt: skip
        # rec-points first records closed-loop runs (it once took 57 s to find out).
        res = _cli("bench", "solver", "--sets", "rec-points", "--json", str(path))
        assert res.returncode == 2 and "Traceback" not in res.stderr, res.stderr
        assert f"--json {path}" in res.stderr and message in res.stderr
        assert "recording" not in res.stderr  # refused before any work
    assert target.read_text() == "{}\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.json", "f"]


def test_bench_solver_json_survives_a_failed_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import mpcteleop.bench.solver as bench

    target = tmp_path / "b.json"
    target.write_text("{}\n")
    _break(monkeypatch, bench, "run_solver_bench")
    assert cli_main(["bench", "solver", "--sets", "seg10", "--json", str(target), "--force"]) == 1
    assert target.read_text() == "{}\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.json"]


def test_reproduce_out_is_checked_before_the_work(tmp_path: Path) -> None:
    report = tmp_path / "rep"
    with output_dir(report, option="--out", force=False, kind="report") as tmp:
        (tmp / "report.md").write_text("an earlier report")
    res = _cli("reproduce", "--quick", "--quiet", "--out", str(report))
    assert res.returncode == 2 and "already holds a report; use --force" in res.stderr
    assert sorted(p.name for p in report.iterdir()) == [SIGNATURE, "report.md"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rep"]


def test_metrics_of_a_world_without_walls_are_strict_json(tmp_path: Path) -> None:
    out = tmp_path / "run"
    res = _cli("simulate", "--scenario", "empty", "--operator", "careless", "--duration", "1",
               "--quiet", "--out", str(out))  # fmt: skip
    assert res.returncode == 0, res.stderr
    metrics = _strict((out / "metrics.json").read_text())
    assert metrics["min_clearance_m"] is None  # no wall in the world
    assert "min_clearance=n/a" in res.stdout
    _strict((out / "manifest.json").read_text())


# -- closed-loop sweeps --------------------------------------------------------------------


def _config(runs: int) -> SweepConfig:
    return SweepConfig(runs=runs, methods=("none",), split="train", duration_s=1.0,
                       kinds=("corridor",))  # fmt: skip


def _fake(task: RunTask) -> dict[str, Any]:
    """A record that depends only on the task, with a metric that has no finite value."""
    return {"key": task.key, "case_seed": task.case.seed, "method": task.method,
            "value": 0.5 * task.case.seed, "min_clearance_m": math.inf}  # fmt: skip


def _failing_on(seed: int, exc: BaseException) -> Callable[[RunTask], dict[str, Any]]:
    def fn(task: RunTask) -> dict[str, Any]:
        if task.case.seed == seed:
            raise exc
        return _fake(task)

    return fn


def _unwritable_on(seed: int) -> Callable[[RunTask], dict[str, Any]]:
    def fn(task: RunTask) -> dict[str, Any]:
        record = _fake(task)
        if task.case.seed == seed:
            record["operator_params"] = {"gains": {1.0, 2.0}}  # a set: JSON cannot hold it
        return record

    return fn


def _boom(task: RunTask) -> dict[str, Any]:
    raise AssertionError(f"{task.key} should have been skipped")


def _lines(folder: Path) -> list[str]:
    return (folder / RESULTS).read_text().splitlines()


def test_a_non_finite_metric_is_written_as_null(tmp_path: Path) -> None:
    result = run_sweep(_config(2), InlineExecutor(), tmp_path, progress=False, task_fn=_fake)
    assert (result.ran, result.failed) == (2, 0)
    assert all(_strict(line)["min_clearance_m"] is None for line in _lines(tmp_path))
    again = run_sweep(_config(2), InlineExecutor(), tmp_path, progress=False, task_fn=_boom)
    assert (again.ran, again.skipped) == (0, 2) and again.records == result.records


def test_a_record_that_cannot_be_written_fails_that_run_only(tmp_path: Path) -> None:
    config = _config(3)
    first = run_sweep(config, InlineExecutor(), tmp_path, progress=False, task_fn=_unwritable_on(1))
    assert (first.ran, first.failed, len(first.records)) == (3, 1, 2)
    assert "TypeError" in read_results(tmp_path / RESULTS)["1:none"]["error"]
    # The next resume retries only the failed run, and the sweep completes.
    fixed = run_sweep(config, InlineExecutor(), tmp_path, progress=False, task_fn=_fake)
    assert (fixed.ran, fixed.failed, len(fixed.records)) == (1, 0, 3)


def test_interrupted_sweep_resumes_to_the_same_records(tmp_path: Path) -> None:
    config = _config(4)
    straight = run_sweep(config, InlineExecutor(), tmp_path / "a", progress=False, task_fn=_fake)
    folder = tmp_path / "b"
    with pytest.raises(KeyboardInterrupt):
        run_sweep(config, InlineExecutor(), folder, progress=False,
                  task_fn=_failing_on(2, KeyboardInterrupt()))  # fmt: skip
    assert len(_lines(folder)) == 2
    with (folder / RESULTS).open("a") as fh:
        fh.write('{"key": "2:none", "case_se')  # a record torn by the interruption
    resumed = run_sweep(config, InlineExecutor(), folder, progress=False, task_fn=_fake)
    assert (resumed.ran, resumed.skipped, resumed.failed) == (2, 2, 0)
    assert resumed.records == straight.records
    assert [_strict(line) for line in _lines(folder)] == straight.records  # rewritten clean
    repeated = run_sweep(config, InlineExecutor(), folder, progress=False, task_fn=_boom)
    assert repeated.records == straight.records and repeated.ran == 0
    assert [_strict(line) for line in _lines(folder)] == straight.records


@pytest.mark.parametrize("what", ["a user's summary", "an earlier run"])
def test_a_sweep_refuses_a_folder_that_is_not_a_sweeps(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], what: str
) -> None:
    folder = tmp_path / "out"
    if what == "an earlier run":
        assert cli_main([*SIMULATE, "--out", str(folder)]) == 0
    else:
        folder.mkdir()
        (folder / "summary.md").write_text("# my notes on the sweep")
    before = _snapshot(folder)
    with pytest.raises(ConfigError, match=f"--out {re.escape(str(folder))}: .*not a sweep"):
        run_sweep(_config(1), InlineExecutor(), folder, progress=False, task_fn=_boom)
    with pytest.raises(ConfigError, match="not a sweep"):
        write_summary([], ["none"], folder)
    capsys.readouterr()
    args = ["bench", "closed-loop", "--methods", "none", "--kinds", "corridor", "--runs", "1",
            "--workers", "0", "--duration", "1", "--quiet", "--out", str(folder)]  # fmt: skip
    assert cli_main(args) == 2 and "not a sweep" in capsys.readouterr().err
    assert _snapshot(folder) == before


def test_corrupt_sweep_manifest_is_a_format_error(tmp_path: Path) -> None:
    run_sweep(_config(1), InlineExecutor(), tmp_path, progress=False, task_fn=_fake)
    (tmp_path / "sweep.json").write_text("[1, 2")
    with pytest.raises(FormatError, match=r"sweep\.json:1"):
        run_sweep(_config(1), InlineExecutor(), tmp_path, progress=False, task_fn=_boom)
    (tmp_path / "sweep.json").write_text("[1, 2]")
    with pytest.raises(FormatError, match="expected a JSON object"):
        run_sweep(_config(1), InlineExecutor(), tmp_path, progress=False, task_fn=_boom)


def _children(pid: int) -> list[int]:
    """Every descendant of ``pid`` (psutil when installed, else /proc)."""
    try:
        import psutil
    except ImportError:
        parents: dict[int, int] = {}
        for stat in Path("/proc").glob("[0-9]*/stat"):
            try:
                fields = stat.read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            parents[int(stat.parent.name)] = int(fields[1])
        found, frontier = [], [pid]
        while frontier:
            p = frontier.pop()
            kids = [c for c, pp in parents.items() if pp == p]
            found += kids
            frontier += kids
        return found
    return [c.pid for c in psutil.Process(pid).children(recursive=True)]


def _alive(pid: int) -> bool:
    """Running and not a zombie (an orphan's zombie waits for a reaper, it runs nothing)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state not in ("Z", "X")


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM], ids=["SIGKILL", "SIGTERM"])
def test_killing_the_sweep_ends_its_workers(tmp_path: Path, sig: signal.Signals) -> None:
    log = (tmp_path / "log").open("w")
    proc = subprocess.Popen(
        # Enough runs that the sweep is still busy when it is killed (runs end at the goal).
        [sys.executable, "-m", "mpcteleop.cli", "bench", "closed-loop", "--runs", "200",
         "--methods", "none", "--kinds", "corridor", "--workers", "2", "--duration", "60",
         "--quiet", "--out", str(tmp_path / "sweep")],
        stdout=log, stderr=subprocess.STDOUT,
    )  # fmt: skip
    kids: list[int] = []
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and len(kids) < 3:  # the tracker and two workers
            time.sleep(0.2)
            kids = _children(proc.pid)
        assert len(kids) >= 3, kids
        time.sleep(4.0)  # let the workers start their runs
        kids = _children(proc.pid)
        os.kill(proc.pid, sig)
        code = proc.wait(timeout=30)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and any(_alive(k) for k in kids):
            time.sleep(0.1)
        assert not [k for k in kids if _alive(k)], (tmp_path / "log").read_text()
        if sig == signal.SIGTERM:
            assert code == 128 + signal.SIGTERM  # the parent shut its pool down itself
    finally:
        if proc.poll() is None:
            proc.kill()
        for k in kids:  # what survived a failed check: started here, not to be left running
            if _alive(k):
                os.kill(k, signal.SIGKILL)
        log.close()
