"""Aggregation of closed-loop records per method, with 95 % confidence intervals.

- Rates (a run collided at least once; the goal was reached) get the Wilson score interval
  (Wilson, 1927, JASA 22(158)), which stays inside [0, 1] and behaves at 0 and n.
- Means get Student's t interval ``mean +- t_{0.975, n-1} s / sqrt(n)`` over runs.
- ``paired`` compares each method with ``none`` and ``force-field`` on the cases both ran
  (the sweep is a paired design): the mean difference per case with its t interval, so a
  difference whose interval excludes 0 is significant at about the 5 % level.

``time_to_goal_s`` is averaged over the runs that reached the goal, ``cos_nu_mean_active``
over the runs in which |f_c| exceeded the metrics threshold at all.

``held`` covers the runs in which the robot was held at an obstacle
(:mod:`mpcteleop.report.held`), per method and per world kind: how many, the mean of the
yaw rate p95 and of the yaw rate reversals per s while no turn was asked, the worst case of
each and how many cases exceed :data:`HELD_TARGETS` (a held robot should keep its heading).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from ..outputs import json_text, require_signature, write_text_atomic

__all__ = [
    "HELD_TARGETS",
    "MEANS",
    "RATES",
    "summarize",
    "t_interval",
    "wilson_interval",
    "write_summary",
]

RATES: dict[str, str] = {"collided": "collision rate", "goal_reached": "goal reached"}
MEANS: dict[str, str] = {
    "collisions": "collisions / run",
    "contact_time_s": "contact [s]",
    "time_to_goal_s": "time to goal [s]",
    "min_clearance_m": "min clearance [m]",
    "f_c_mean_n": "mean f_c [N]",
    "f_c_p95_n": "p95 f_c [N]",
    "cos_nu_mean_active": "cos nu (active)",
    "operator_effort_n": "operator effort [N]",
    "intervention_time_s": "intervention [s]",
}
# The no-turn measures of a robot held at an obstacle, and the most a case may show: a
# still robot whose heading wanders by under 0.2 rad/s most of the time, and swings it back
# and forth less than once in 2 s, looks held to its operator.
HELD_TARGETS: dict[str, float] = {
    "held_yaw_rate_p95_rad_s": 0.2,
    "held_yaw_sign_changes_per_s": 0.5,
}
_HELD_LABELS = {
    "held_yaw_rate_p95_rad_s": "yaw rate p95",
    "held_yaw_sign_changes_per_s": "sign changes",
}
_HELD_UNITS = {"held_yaw_rate_p95_rad_s": "rad/s", "held_yaw_sign_changes_per_s": "/s"}
_PAIRED = ("collisions", "contact_time_s", "min_clearance_m", "f_c_mean_n", "goal_reached")
_REFERENCES = ("none", "force-field")


def wilson_interval(k: int, n: int, z: float = 1.959963984540054) -> dict[str, float | None]:
    """Share k / n with its Wilson score interval (95 % by default)."""
    if n == 0:
        return {"value": None, "lo": None, "hi": None, "k": 0, "n": 0}
    p = k / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    # The interval contains p; clamping keeps rounding at p = 0 or 1 from breaking that.
    return {
        "value": p,
        "lo": min(p, max(0.0, centre - half)),
        "hi": max(p, min(1.0, centre + half)),
        "k": k,
        "n": n,
    }


def t_interval(values: Sequence[float], level: float = 0.95) -> dict[str, float | None]:
    """Mean of ``values`` with Student's t interval; None where undefined (n < 2 for bounds)."""
    x = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if x.size == 0:
        return {"value": None, "lo": None, "hi": None, "n": 0}
    mean = float(x.mean())
    if x.size < 2:
        return {"value": mean, "lo": None, "hi": None, "n": 1}
    half = float(stats.t.ppf(0.5 + level / 2, x.size - 1) * x.std(ddof=1) / math.sqrt(x.size))
    return {"value": mean, "lo": mean - half, "hi": mean + half, "n": int(x.size)}


def _value(rec: dict[str, Any], key: str) -> float | None:
    if key == "collided":
        return float(rec["collisions"] > 0)
    v = rec.get(key)
    if isinstance(v, bool):
        return float(v)
    return None if v is None else float(v)


def _rates(recs: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Runs, collision rate and goal rate of a group of records."""
    n = len(recs)
    return {
        "runs": n,
        "collided": wilson_interval(sum(r["collisions"] > 0 for r in recs), n),
        "goal_reached": wilson_interval(sum(bool(r["goal_reached"]) for r in recs), n),
    }


def _held(recs: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The held-at-an-obstacle aggregate of a group of records (see the module notes)."""
    out: dict[str, Any] = {
        "runs": len(recs),
        "held_cases": sum(1 for r in recs if (_value(r, "held_s") or 0.0) > 0.0),
    }
    for key, target in HELD_TARGETS.items():
        vals = [(v, r.get("case_seed")) for r in recs if (v := _value(r, key)) is not None]
        worst = max(vals, key=lambda p: p[0], default=None)  # the first of equal worst
        out[key] = {
            "mean": t_interval([v for v, _ in vals]),
            "worst": None if worst is None else {"value": worst[0], "case_seed": worst[1]},
            "beyond": sum(1 for v, _ in vals if v > target),
            "target": target,
        }
    return out


def summarize(records: Sequence[dict[str, Any]], methods: Sequence[str]) -> dict[str, Any]:
    """Per-method aggregates, per-kind rates and paired differences; see the module notes."""
    by_method: dict[str, list[dict[str, Any]]] = {m: [] for m in methods}
    for r in records:
        by_method.setdefault(r["method"], []).append(r)
    out: dict[str, Any] = {"methods": {}, "by_kind": {}, "by_fault": {}, "paired": {}, "held": {}}
    for m, recs in by_method.items():
        entry: dict[str, Any] = {"runs": len(recs)}
        for key in RATES:
            k = sum(1 for r in recs if _value(r, key))
            entry[key] = wilson_interval(k, len(recs))
        for key in MEANS:
            entry[key] = t_interval([v for r in recs if (v := _value(r, key)) is not None])
        out["methods"][m] = entry
        kinds = sorted({str(r.get("kind")) for r in recs})
        out["by_kind"][m] = {k: _rates([r for r in recs if str(r.get("kind")) == k]) for k in kinds}
        out["held"][m] = _held(recs) | {
            "by_kind": {k: _held([r for r in recs if str(r.get("kind")) == k]) for k in kinds}
        }
        faults = sorted({str(r.get("fault", "none")) for r in recs})
        out["by_fault"][m] = {
            f: _rates([r for r in recs if str(r.get("fault", "none")) == f]) for f in faults
        }
    for name in _REFERENCES:
        # The reference under any preset: ``force-field`` or ``force-field@default``.
        ref = next((m for m in by_method if m.partition("@")[0] == name), None)
        if ref is None:
            continue
        base = {r["case_seed"]: r for r in by_method[ref]}
        out["paired"][ref] = {}
        for m, recs in by_method.items():
            if m == ref:
                continue
            out["paired"][ref][m] = {key: _paired(recs, base, key) for key in _PAIRED}
    out["ablation"] = _ablation(by_method)
    return out


def _paired(
    recs: Sequence[dict[str, Any]], base: dict[int, dict[str, Any]], key: str
) -> dict[str, float | None]:
    """Mean per-case difference ``rec - base`` of ``key`` over the cases both ran."""
    return t_interval(
        [
            a - b
            for r in recs
            if (s := base.get(r["case_seed"])) is not None
            and (a := _value(r, key)) is not None
            and (b := _value(s, key)) is not None
        ]
    )


def _ablation(by_method: dict[str, list[dict[str, Any]]]) -> dict[str, Any]:
    """Each ``ASSIST@default~LEVER`` paired with ``ASSIST`` (or ``ASSIST@default``)."""
    out: dict[str, Any] = {}
    for m, recs in by_method.items():
        assist, _, preset_name = m.partition("@")
        if not preset_name.startswith("default~"):
            continue
        ref = by_method.get(assist) or by_method.get(f"{assist}@default")
        if not ref:
            continue
        base = {r["case_seed"]: r for r in ref}
        out[m] = {
            "assist": assist,
            "lever": preset_name.partition("~")[2],
            "goal_reached": _paired(recs, base, "goal_reached"),
            "collided": _paired(recs, base, "collided"),
            "f_c_mean_n": _paired(recs, base, "f_c_mean_n"),
        }
    return out


def _fmt(ci: dict[str, Any], digits: int = 2, pct: bool = False) -> str:
    v, lo, hi = ci["value"], ci["lo"], ci["hi"]
    if v is None:
        return "-"
    scale, unit = (100.0, " %") if pct else (1.0, "")
    if lo is None or hi is None:
        return f"{v * scale:.{digits}f}{unit}"
    return f"{v * scale:.{digits}f} [{lo * scale:.{digits}f}, {hi * scale:.{digits}f}]{unit}"


def _rate(ci: dict[str, Any]) -> str:
    """A share as ``k/n`` with its percentage and interval: a 1 in 200 reads as such, not
    as a rounded 0 %."""
    if ci["value"] is None:
        return "-"
    lo, hi = 100.0 * ci["lo"], 100.0 * ci["hi"]
    return f"{ci['k']}/{ci['n']}, {100.0 * ci['value']:.1f} [{lo:.1f}, {hi:.1f}] %"


def summary_markdown(summary: dict[str, Any], title: str = "Closed-loop benchmark") -> str:
    """The tables of ``summary`` as Markdown (values with [95 % CI])."""
    methods = summary["methods"]
    head = ["method", "runs", *RATES.values(), *MEANS.values()]
    lines = [f"# {title}", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for m, e in methods.items():
        cells = [m, str(e["runs"])]
        cells += [_rate(e[k]) for k in RATES]
        cells += [_fmt(e[k], 3 if k.endswith("_m") else 2) for k in MEANS]
        lines.append("| " + " | ".join(cells) + " |")
    kinds = sorted({k for v in summary["by_kind"].values() for k in v})
    if kinds:
        lines += ["", "## Collision rate by world kind", ""]
        lines += ["| method | " + " | ".join(kinds) + " |", "|" + "---|" * (len(kinds) + 1)]
        for m, per in summary["by_kind"].items():
            row = [_rate(per[k]["collided"]) if k in per else "-" for k in kinds]
            lines.append(f"| {m} | " + " | ".join(row) + " |")
    lines += _held_lines(summary)
    lines += _ablation_lines(summary)
    lines += _fault_lines(summary)
    for ref, per in summary["paired"].items():
        lines += ["", f"## Paired difference per case, method - {ref}", ""]
        lines += ["| method | " + " | ".join(_PAIRED) + " |", "|" + "---|" * (len(_PAIRED) + 1)]
        for m, d in per.items():
            lines.append(f"| {m} | " + " | ".join(_fmt(d[k], 3) for k in _PAIRED) + " |")
    return "\n".join(lines) + "\n"


def _held_cells(h: dict[str, Any], worst: bool) -> list[str]:
    """Cells of one held aggregate: cases, then per measure its mean [95 % CI], the worst
    case (with ``worst``) and the cases beyond the target."""
    cells = [f"{h['held_cases']}/{h['runs']}"]
    for key in HELD_TARGETS:
        e = h[key]
        cells.append(_fmt(e["mean"], 3))
        if worst:
            w = e["worst"]
            cells.append("-" if w is None else f"{w['value']:.3f} (seed {w['case_seed']})")
        cells.append(f"{e['beyond']}/{e['mean']['n']}")
    return cells


def _held_head(worst: bool) -> list[str]:
    head = ["cases held"]
    for key, target in HELD_TARGETS.items():
        label, unit = _HELD_LABELS[key], _HELD_UNITS[key]
        head.append(f"{label} [{unit}]")
        head += ["worst (case seed)"] if worst else []
        head.append(f"> {target:g} {unit}")
    return head


def _held_lines(summary: dict[str, Any]) -> list[str]:
    """The held-at-an-obstacle tables, per method and per world kind (none if no case was
    held)."""
    per = summary.get("held", {})
    if not any(h["held_cases"] for h in per.values()):
        return []
    head = ["method", *_held_head(worst=True)]
    out = ["", "## Held at an obstacle (no turn asked)", ""]
    out += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    out += [f"| {m} | " + " | ".join(_held_cells(h, worst=True)) + " |" for m, h in per.items()]
    head = ["method", "kind", *_held_head(worst=False)]
    out += ["", "### Held at an obstacle by world kind", ""]
    out += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for m, h in per.items():
        for kind, hk in h["by_kind"].items():
            out.append(f"| {m} | {kind} | " + " | ".join(_held_cells(hk, worst=False)) + " |")
    return out


def _ablation_lines(summary: dict[str, Any]) -> list[str]:
    """The ablation table: each ``ASSIST@default~LEVER`` against ``ASSIST`` at default."""
    rows = summary.get("ablation", {})
    if not rows:
        return []
    head = ["method", "without lever", "collision rate", "goal reached", "mean f_c [N]"]
    head += ["goal - default (paired)", "f_c - default (paired) [N]"]
    out = ["", "## Ablation: the default preset without one lever", ""]
    out += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for key, row in rows.items():
        e = summary["methods"][key]
        cells = [row["assist"], row["lever"], _rate(e["collided"])]
        cells += [_rate(e["goal_reached"]), _fmt(e["f_c_mean_n"])]
        cells += [_fmt(row["goal_reached"], 2), _fmt(row["f_c_mean_n"], 2)]
        out.append("| " + " | ".join(cells) + " |")
    return out


def _fault_lines(summary: dict[str, Any]) -> list[str]:
    """Collision and goal rates per injected fault (cases without one: ``none``)."""
    per = summary.get("by_fault", {})
    faults = sorted({f for v in per.values() for f in v})
    if faults == ["none"] or not faults:
        return []
    out = ["", "## Collision rate / goal reached by injected fault", ""]
    out += ["| method | " + " | ".join(faults) + " |", "|" + "---|" * (len(faults) + 1)]
    for m, by in per.items():
        cells = [
            f"{_rate(by[f]['collided'])} / {_rate(by[f]['goal_reached'])}" if f in by else "-"
            for f in faults
        ]
        out.append(f"| {m} | " + " | ".join(cells) + " |")
    return out


def _plot(summary: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = [
        ("collided", "collision rate"),
        ("goal_reached", "goal reached"),
        ("min_clearance_m", "min clearance [m]"),
        ("f_c_mean_n", "mean |f_c| [N]"),
        ("f_c_p95_n", "p95 |f_c| [N]"),
        ("cos_nu_mean_active", "cos nu (active)"),
    ]
    methods = list(summary["methods"])
    fig, axes = plt.subplots(2, 3, figsize=(13, 7), constrained_layout=True)
    for ax, (key, label) in zip(axes.ravel(), panels, strict=True):
        vals: list[float] = []
        err: list[list[float]] = [[], []]
        for m in methods:
            ci = summary["methods"][m][key]
            v = ci["value"] if ci["value"] is not None else math.nan
            vals.append(v)
            err[0].append(max(0.0, v - ci["lo"]) if ci["lo"] is not None else 0.0)
            err[1].append(max(0.0, ci["hi"] - v) if ci["hi"] is not None else 0.0)
        ax.bar(range(len(methods)), vals, yerr=err, capsize=4, color="tab:blue", alpha=0.8)
        ax.set_xticks(range(len(methods)), methods, rotation=30, ha="right")
        ax.set_title(label)
        ax.grid(axis="y", alpha=0.3)
    fig.suptitle("Closed-loop benchmark per method (bars: mean or rate, whiskers: 95 % CI)")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_summary(
    records: Sequence[dict[str, Any]], methods: Sequence[str], out: str | Path
) -> dict[str, Any]:
    """Write ``summary.json``, ``summary.md`` and ``summary.png`` into ``out``; return it.

    Raises
    ------
    ConfigError
        when ``out`` is not a sweep's folder (its signature): a user's ``summary.md`` there
        is not overwritten
    """
    out_dir = Path(out)
    require_signature(out_dir, "--out", "sweep", exact=False)
    summary = summarize(records, methods)
    write_text_atomic(out_dir / "summary.json", json_text(summary))
    write_text_atomic(out_dir / "summary.md", summary_markdown(summary))
    _plot(summary, out_dir / "summary.png")
    return summary
