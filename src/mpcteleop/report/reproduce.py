"""Reproduce the experiments of chapter 6 in simulation: runs, figures and the report.

Each experiment runs its scenario twice with the same operator and seed, once with the
thesis's assistance and once without, and writes per run the files of ``mpcteleop
simulate``; then the figure analogues, and ``report.md`` / ``report.html`` whose numbers
are read back from the ``metrics.json`` files (so report and files cannot disagree).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..params import SystemParams
from ..sim.session import RunSpec, simulate
from ..sim.trace import Trace
from .events import EVENT_KINDS, Episode, ThesisEvent, detect, match
from .figures import (
    cos_nu_figure,
    forces_figure,
    prediction_figure,
    prediction_pairs,
    tracking_figure,
    trajectory_figure,
)
from .html import write_html
from .metrics import FORCE_ACTIVE_N, cos_nu
from .run_folder import write_run

__all__ = ["EXPERIMENTS", "Experiment", "reproduce"]


@dataclass(frozen=True)
class Experiment:
    """One experiment of chapter 6 and the events the thesis reports for it."""

    scenario: str
    section: str
    figures: str
    events: tuple[ThesisEvent, ...]
    quick_duration_s: float


EXPERIMENTS: tuple[Experiment, ...] = (
    Experiment(
        "corridor",
        "6.1 (points)",
        "6.2-6.5",
        (ThesisEvent("push-back", 14.5, "Figs 6.3-6.5"),),
        17.0,
    ),
    Experiment(
        "corner",
        "6.2, first experiment (segments)",
        "6.7-6.11",
        (
            ThesisEvent("push-back", 13.5, "Fig 6.8"),
            ThesisEvent("negative torque", 13.5, "Fig 6.8"),
        ),
        16.0,
    ),
    Experiment(
        "arena",
        "6.2, second experiment (segments)",
        "6.12-6.15",
        (
            ThesisEvent("push-back", 11.0, "Fig 6.13"),
            ThesisEvent("negative torque", 16.0, "Fig 6.13"),
            ThesisEvent("push-back", 38.0, "Fig 6.13"),
            ThesisEvent("negative torque", 42.0, "Fig 6.13"),
        ),
        18.0,
    ),
)


def _intervention_stats(trace: Trace) -> dict[str, float | None]:
    f_c = trace["f_c"]
    norm = np.linalg.norm(f_c, axis=1)
    active = norm > FORCE_ACTIVE_N
    c = cos_nu(f_c, trace["f_m"])
    return {
        "f_c_mean_active_n": float(norm[active].mean()) if active.any() else None,
        "cos_nu_mean_active": float(np.nanmean(c[active])) if active.any() else None,
    }


def prediction_rms(trace: Trace) -> float | None:
    """RMS planar error of the k-step prediction against the pose k T_s later (Fig 6.11) [m]."""
    _, predicted, actual = prediction_pairs(trace)
    if predicted.shape[0] == 0:
        return None
    err = np.hypot(*(predicted[:, :2] - actual[:, :2]).T)
    return float(np.sqrt(np.mean(err**2)))


def _run_experiment(
    exp: Experiment,
    out: Path,
    params: SystemParams,
    seed: int,
    quick: bool,
    progress: Callable[[str, float], None] | None,
) -> dict[str, Any]:
    from ..sim.scenarios import get_scenario

    sc = get_scenario(exp.scenario)
    duration = exp.quick_duration_s if quick else sc.duration_s
    runs: dict[str, dict[str, Any]] = {}
    traces: dict[str, Trace] = {}
    for assist in (sc.assist, "none"):
        label = f"{exp.scenario} / {assist}"
        spec = RunSpec(
            scenario=exp.scenario, assist=assist, operator="path", duration_s=duration, seed=seed
        )

        def tick(share: float, label: str = label) -> None:
            if progress is not None:
                progress(label, share)

        trace = simulate(spec, params, progress=tick)
        run_dir = out / exp.scenario / assist
        write_run(trace, run_dir)
        traces[assist] = trace
        runs[assist] = json.loads((run_dir / "metrics.json").read_text())
    assisted = traces[sc.assist]
    figs = _figures(exp, sc.assist, assisted, traces["none"], out / exp.scenario, quick)
    episodes = detect(assisted)
    visible = [ev for ev in exp.events if ev.t_s <= duration]
    return {
        "experiment": exp,
        "assist": sc.assist,
        "duration_s": duration,
        "runs": runs,
        "extra": {**_intervention_stats(assisted), "prediction_rms_m": prediction_rms(assisted)},
        "episodes": episodes,
        "matches": match(visible, episodes),
        "figures": figs,
    }


def _figures(
    exp: Experiment, assist: str, assisted: Trace, unassisted: Trace, folder: Path, quick: bool
) -> dict[str, Path]:
    events = [ev.t_s for ev in exp.events]
    name = f"{exp.scenario}, {assist}"
    figs = {
        "trajectory": trajectory_figure(
            assisted,
            unassisted,
            folder / "trajectory.png",
            f"{name}: trajectory (cf. Fig {exp.figures.split('-')[0]})",
        ),
        "forces": forces_figure(
            assisted, folder / "forces.png", f"{name}: operator and virtual forces", events
        ),
        "cos_nu": cos_nu_figure(assisted, folder / "cos_nu.png", f"{name}: interference", events),
        "tracking": tracking_figure(
            assisted, folder / "tracking.png", f"{name}: master/slave tracking", events
        ),
    }
    if assisted["mpc_predicted"].size:
        figs["prediction"] = prediction_figure(
            assisted, folder / "prediction.png", f"{name}: 5-step prediction (cf. Fig 6.11)"
        )
    return figs


def reproduce(
    out: str | Path,
    params: SystemParams,
    *,
    quick: bool = False,
    seed: int = 1,
    progress: Callable[[str, float], None] | None = None,
) -> Path:
    """Run every experiment and write the report; returns the path of ``report.md``."""
    out_dir = Path(out)
    out_dir.mkdir(parents=True, exist_ok=True)
    results = [_run_experiment(e, out_dir, params, seed, quick, progress) for e in EXPERIMENTS]
    md = _markdown(results, quick, seed, out_dir)
    (out_dir / "report.md").write_text(md)
    write_html(md, out_dir / "report.html")
    return out_dir / "report.md"


def _fmt(v: Any, digits: int = 3) -> str:
    if v is None:
        return "n/a"
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v)


def _episode_text(ep: Episode | None) -> str:
    if ep is None:
        return "not seen within 3 s"
    unit = "N" if ep.kind == "push-back" else "N m"
    return f"at {ep.start_s:.1f} s (to {ep.end_s:.1f} s, peak {ep.peak:.2f} {unit})"


def _markdown(results: list[dict[str, Any]], quick: bool, seed: int, out: Path) -> str:
    lines = [
        "# Reproduction of the experiments of chapter 6",
        "",
        f"Simulated with `mpcteleop reproduce{' --quick' if quick else ''}` (seed {seed}). "
        "Each scenario is run with the thesis's assistance and without it, by the same "
        "simulated operator; every number below is read from the runs' `metrics.json`.",
        "",
        "Event detection: " + "; ".join(f"**{k}**: {v}" for k, v in EVENT_KINDS.items()) + ".",
        "",
        "Reading the event tables: the thesis does not publish the geometry of its experiments "
        "nor its operator's speed, so event times depend on the worlds designed here "
        "(`mpcteleop scenarios`) and on the simulated operator. With the weights of Table 6.1 "
        "(Q[2,2] = 0.1, a[2,2] = 10) a corrective turn is much cheaper than braking (E20), so "
        "the MPC mostly steers (negative torques) and pushes back only where no turn clears "
        "the obstacle in time, as at the corner.",
        "",
    ]
    for r in results:
        exp: Experiment = r["experiment"]
        a, n = r["runs"][r["assist"]], r["runs"]["none"]
        lines += [
            f"## {exp.scenario}: section {exp.section}, Figs {exp.figures}",
            "",
            f"Duration {r['duration_s']:.1f} s, assistance `{r['assist']}`.",
            "",
            f"| metric | {r['assist']} | none |",
            "| --- | --- | --- |",
            f"| collisions (contact events) | {a['collisions']} | {n['collisions']} |",
            f"| contact time [s] | {_fmt(a['contact_time_s'])} | {_fmt(n['contact_time_s'])} |",
            f"| minimum clearance [m] | {_fmt(a['min_clearance_m'])} | "
            f"{_fmt(n['min_clearance_m'])} |",
            f"| tracking RMS [m] | {_fmt(a['tracking_rms_m'], 4)} | "
            f"{_fmt(n['tracking_rms_m'], 4)} |",
            f"| mean \\|f_c\\| during interventions [N] | {_fmt(r['extra']['f_c_mean_active_n'])} "
            "| - |",
            f"| mean cos nu during interventions | {_fmt(r['extra']['cos_nu_mean_active'])} | - |",
            f"| 5-step prediction RMS [m] | {_fmt(r['extra']['prediction_rms_m'])} | - |",
            f"| MPC solve p50 / p99 [ms] | {_fmt(a['mpc_solve_ms_p50'], 2)} / "
            f"{_fmt(a['mpc_solve_ms_p99'], 2)} | - |",
            f"| obstacle constraints per solve (mean) | "
            f"{_fmt(a['mpc_active_constraints_mean'], 1)} | - |",
            f"| infeasible / failed solves | {a['mpc_infeasible']} / {a['mpc_failed']} | - |",
            f"| real-time factor | {_fmt(a['realtime_factor'], 1)} | "
            f"{_fmt(n['realtime_factor'], 1)} |",
            "",
            "| thesis event | thesis time | simulated |",
            "| --- | --- | --- |",
        ]
        for ev, ep in r["matches"]:
            lines.append(f"| {ev.kind} ({ev.figure}) | {ev.t_s:.1f} s | {_episode_text(ep)} |")
        others = [e for e in r["episodes"] if all(e is not m for _, m in r["matches"])]
        if others:
            lines += [
                "",
                "Other episodes: "
                + ", ".join(f"{e.kind} at {e.start_s:.1f} s" for e in others)
                + ".",
            ]
        lines.append("")
        for key, path in r["figures"].items():
            lines.append(f"![{exp.scenario} {key}]({Path(path).relative_to(out).as_posix()})")
        lines.append("")
    return "\n".join(lines) + "\n"
