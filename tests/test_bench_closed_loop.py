"""The closed-loop benchmark: pure tasks, resume, statistics, executors and the CLI."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from scipy import stats

from mpcteleop.bench.closed_loop import (
    RESULTS,
    TIMING_KEYS,
    RunTask,
    SweepConfig,
    read_results,
    run_sweep,
    run_task,
)
from mpcteleop.bench.executors import DaskExecutor, InlineExecutor, ProcessPoolExecutor
from mpcteleop.bench.summary import summarize, t_interval, wilson_interval
from mpcteleop.errors import ConfigError


def _config(runs: int, methods: tuple[str, ...], duration_s: float = 3.0) -> SweepConfig:
    """A small sweep on the training split: short runs in corridors and L-turns."""
    return SweepConfig(
        runs=runs,
        methods=methods,
        split="train",
        duration_s=duration_s,
        kinds=("corridor", "lturn"),
    )


def _strip(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Records without wall-clock fields, sorted by key."""
    return sorted(
        ({k: v for k, v in r.items() if k not in TIMING_KEYS} for r in records),
        key=lambda r: r["key"],
    )


def test_run_task_is_pure_and_complete() -> None:
    task = _config(1, ("cbf",)).tasks()[0]
    a, b = run_task(task), run_task(task)
    assert _strip([a]) == _strip([b])
    for key in ("collisions", "min_clearance_m", "f_c_mean_n", "f_c_p95_n", "cos_nu_mean_active",
                "operator_effort_n", "goal_reached", "time_to_goal_s", "kind"):  # fmt: skip
        assert key in a
    assert a["key"] == "0:cbf" and a["assist"] == "cbf" and a["duration_s"] == 3.0


def test_wilson_and_t_intervals() -> None:
    ci = wilson_interval(0, 10)
    assert ci["value"] == 0.0 and ci["lo"] == 0.0 and ci["hi"] == pytest.approx(0.2775, abs=1e-4)
    for n in (1, 3, 7, 50, 173):  # the interval contains the share even at 0 and 1
        for k in (0, n):
            ci = wilson_interval(k, n)
            assert ci["lo"] <= ci["value"] <= ci["hi"]  # type: ignore[operator]
    ci = wilson_interval(5, 10)
    assert ci["lo"] == pytest.approx(0.2366, abs=1e-4) and ci["hi"] == pytest.approx(0.7634, 1e-4)
    x = [1.0, 2.0, 4.0, 7.0]
    lo, hi = stats.t.interval(0.95, 3, loc=3.5, scale=stats.sem(x))
    ci2 = t_interval(x)
    assert ci2["lo"] == pytest.approx(lo) and ci2["hi"] == pytest.approx(hi)
    assert t_interval([2.0])["lo"] is None and t_interval([])["value"] is None


def test_summary_pairs_cases() -> None:
    recs = [
        {"key": f"{i}:{m}", "case_seed": i, "method": m, "kind": "corridor",
         "collisions": c, "goal_reached": c == 0, "f_c_mean_n": f}
        for i in range(4)
        for m, c, f in (("none", 1, 0.0), ("cbf", 0, 2.0))
    ]  # fmt: skip
    s = summarize(recs, ["none", "cbf"])
    assert s["methods"]["none"]["collided"]["value"] == 1.0
    assert s["methods"]["cbf"]["goal_reached"]["value"] == 1.0
    assert s["paired"]["none"]["cbf"]["collisions"]["value"] == -1.0
    assert s["paired"]["none"]["cbf"]["f_c_mean_n"]["value"] == 2.0


def _boom(task: RunTask) -> dict[str, Any]:
    raise AssertionError(f"{task.key} should have been skipped")


def test_sweep_resumes_and_retries_failures(tmp_path: Path) -> None:
    config = _config(2, ("none",))
    first = run_sweep(config, InlineExecutor(), tmp_path, progress=False)
    assert (first.ran, first.skipped, first.failed) == (2, 0, 0)
    again = run_sweep(config, InlineExecutor(), tmp_path, progress=False, task_fn=_boom)
    assert (again.ran, again.skipped) == (0, 2) and _strip(again.records) == _strip(first.records)
    # An interruption tears the last line: it is ignored, and the next record starts afresh.
    with (tmp_path / RESULTS).open("a") as fh:
        fh.write('{"key": "torn')
    assert len(read_results(tmp_path / RESULTS)) == 2
    # More cases later: only the new one runs; a failure is recorded and retried next time.
    bigger = _config(3, ("none",))
    failing = run_sweep(bigger, InlineExecutor(), tmp_path, progress=False, task_fn=_boom)
    assert (failing.ran, failing.failed, len(failing.records)) == (1, 1, 2)
    assert "error" in read_results(tmp_path / RESULTS)["2:none"]
    fixed = run_sweep(bigger, InlineExecutor(), tmp_path, progress=False)
    assert (fixed.ran, fixed.failed, len(fixed.records)) == (1, 0, 3)
    lines = (tmp_path / RESULTS).read_text().splitlines()
    assert sum(1 for line in lines if line.startswith("{")) == len(lines)  # every line whole
    # Another sweep in the same folder is refused.
    other = _config(2, ("none",), duration_s=4.0)
    with pytest.raises(ConfigError, match="duration_s"):
        run_sweep(other, InlineExecutor(), tmp_path, progress=False)


def test_dask_local_cluster_equals_the_process_pool(tmp_path: Path) -> None:
    distributed = pytest.importorskip("dask.distributed")
    config = _config(2, ("none", "stop-zones"))
    with ProcessPoolExecutor(2) as pool:
        local = run_sweep(config, pool, tmp_path / "pool", progress=False)
    cluster = distributed.LocalCluster(
        n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None
    )
    try:
        with DaskExecutor(cluster) as dask_exec:
            remote = run_sweep(config, dask_exec, tmp_path / "dask", progress=False)
    finally:
        cluster.close()
    assert local.failed == remote.failed == 0 and len(local.records) == 4
    assert _strip(local.records) == _strip(remote.records)


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "mpcteleop.cli", "bench", "closed-loop", *args],
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_cli_runs_a_tiny_sweep(tmp_path: Path) -> None:
    out = tmp_path / "bench"
    common = ["--runs", "2", "--duration", "3", "--kinds", "doorway", "--out", str(out)]
    done = _cli(*common, "--methods", "none,force-field", "--workers", "0", "--quiet")
    assert done.returncode == 0, done.stderr
    assert "| force-field | 2 |" in done.stdout
    for name in ("results.jsonl", "summary.json", "summary.md", "summary.png", "sweep.json"):
        assert (out / name).is_file()
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["methods"]) == {"none", "force-field"}
    assert _cli(*common, "--methods", "none,force-field", "--workers", "0").returncode == 0
    bad = _cli(*common, "--methods", "none,teleport", "--workers", "0")
    assert bad.returncode == 2 and "unknown method 'teleport'" in bad.stderr


def test_summary_ablation_pairs_each_lever_with_the_default() -> None:
    recs = [
        {"key": f"{i}:{m}", "case_seed": i, "method": m, "kind": "corridor",
         "collisions": 0, "goal_reached": g, "f_c_mean_n": f, "fault": "none"}
        for i in range(6)
        for m, g, f in (
            ("mpc-lines", True, 0.5),
            ("mpc-lines@default~turn-weight", i % 2 == 0, 0.2),
        )
    ]  # fmt: skip
    s = summarize(recs, ["mpc-lines", "mpc-lines@default~turn-weight"])
    row = s["ablation"]["mpc-lines@default~turn-weight"]
    assert row["lever"] == "turn-weight" and row["assist"] == "mpc-lines"
    assert row["goal_reached"]["value"] == pytest.approx(-0.5)
    assert row["f_c_mean_n"]["value"] == pytest.approx(-0.3)
    assert "mpc-lines" not in s["ablation"]


def test_methods_at_presets_run_with_their_own_parameters() -> None:
    from dataclasses import replace

    from mpcteleop.bench.closed_loop import split_method
    from mpcteleop.config import preset

    thesis, default = preset("thesis"), preset("default")
    config = replace(
        _config(2, ("mpc-lines",)),
        methods=("mpc-lines@thesis", "mpc-lines"),
        params=default,
        method_params={"mpc-lines@thesis": thesis},
    )
    tasks = config.tasks()
    assert [t.method for t in tasks[:2]] == ["mpc-lines@thesis", "mpc-lines"]
    assert tasks[0].params == thesis and tasks[1].params == default
    assert tasks[0].case == tasks[1].case  # paired: same world, operator and fault
    assert split_method("mpc-lines@default~fast-resolve") == ("mpc-lines", "default~fast-resolve")
    with pytest.raises(ConfigError, match="names a preset"):
        replace(config, method_params={})


def test_a_rare_collision_reads_as_a_count_not_a_rounded_zero() -> None:
    """One collided run in 200 is shown as 1/200 and 0.5 %, with its Wilson interval, whose
    lower end is above 0: the table must not round it to a 0 % that reads as none."""
    from mpcteleop.bench.summary import summary_markdown

    recs = [
        {"method": "m", "case_seed": i, "collisions": int(i == 7), "goal_reached": i < 100}
        for i in range(200)
    ]
    table = summary_markdown(summarize(recs, ["m"]))
    row = next(line for line in table.splitlines() if line.startswith("| m | 200 |"))
    lo = wilson_interval(1, 200)["lo"]
    assert lo is not None and lo > 0.0
    assert f"1/200, 0.5 [{100 * lo:.1f}," in row
    assert "100/200, 50.0 [" in row


def test_a_push_range_draws_hard_pushes_and_leaves_the_rest_of_each_case() -> None:
    from mpcteleop.bench.cases import draw_case
    from mpcteleop.params import OperatorParams

    kinds, base, pushes = ("corridor", "lturn"), OperatorParams(), []
    for seed in range(120):
        plain = draw_case(seed, kinds, (), base)
        hard = draw_case(seed, kinds, (), base, push_n=(5.0, 100.0))
        assert (plain.kind, plain.operator.kind) == (hard.kind, hard.operator.kind)
        if plain.operator.kind == "path":
            assert plain == hard
            continue
        assert 2.4 <= plain.operator.params.push[0] <= 6.4  # the default draw, unchanged
        pushes.append(hard.operator.params.push[0])
    assert len(pushes) > 15 and min(pushes) >= 5.0 and max(pushes) <= 100.0
    assert max(pushes) - min(pushes) > 50.0  # spread over the range
    fixed = SweepConfig(runs=1, methods=("none",), push_n=(5.0, 100.0)).fixed()
    assert fixed["push_n"] == [5.0, 100.0]  # a resume checks it
    assert "push_n" not in SweepConfig(runs=1, methods=("none",)).fixed()


def test_a_parameter_files_faults_hold_in_every_case_and_a_drawn_one_adds_to_them(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """``--params`` with a ``[faults]`` group injects its faults into every run of a sweep
    (a dead sonar ring for all cases, say); a case's drawn fault is set on top of them."""
    from dataclasses import replace

    import numpy as np

    import mpcteleop.bench.closed_loop as cl
    from mpcteleop.bench.cases import draw_faults
    from mpcteleop.params import FaultParams, SystemParams

    dead = FaultParams(sonar_dropout_prob=1.0)
    assert cl.with_drawn_fault(dead, FaultParams()) == dead
    for seed in range(20):
        name, drawn = draw_faults(np.random.default_rng([seed, 2]))
        both = cl.with_drawn_fault(dead, drawn)
        assert both.sonar_dropout_prob == (0.1 if name == "sonar_dropout" else 1.0)
        for f in ("sonar_stop_s", "operator_nan_s", "operator_silent_s", "solver_fail_prob"):
            assert getattr(both, f) == getattr(drawn, f)
    seen: list[FaultParams] = []
    real_run = cl.run

    def spy(world: Any, params: SystemParams, *args: Any, **kwargs: Any) -> Any:
        seen.append(params.faults)
        return real_run(world, params, *args, **kwargs)

    monkeypatch.setattr(cl, "run", spy)
    config = replace(_config(3, ("none",), 0.5), params=replace(SystemParams(), faults=dead))
    for task in config.tasks():
        cl.run_task(task)
    assert len(seen) == 3 and all(f.sonar_dropout_prob == 1.0 for f in seen)


def test_a_careless_share_of_one_makes_every_operator_careless() -> None:
    config = SweepConfig(runs=30, methods=("none",), careless_share=1.0)
    assert {t.case.operator.kind for t in config.tasks()} == {"careless"}
    assert config.fixed()["careless_share"] == 1.0  # a resume checks it
    assert "careless_share" not in SweepConfig(runs=1, methods=("none",)).fixed()
    kinds = [t.case.operator.kind for t in SweepConfig(runs=200, methods=("none",)).tasks()]
    assert 0.15 < kinds.count("careless") / 200 < 0.35  # the default share, 0.25
