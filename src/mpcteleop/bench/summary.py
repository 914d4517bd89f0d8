"""Aggregation of closed-loop records per method, with 95 % confidence intervals.

- Rates (a run collided at least once; the goal was reached) get the Wilson score interval
  (Wilson, 1927, JASA 22(158)), which stays inside [0, 1] and behaves at 0 and n.
- Means get Student's t interval ``mean +- t_{0.975, n-1} s / sqrt(n)`` over runs.
- ``paired`` compares each method with ``none`` and ``force-field`` on the cases both ran
  (the sweep is a paired design): the mean difference per case with its t interval, so a
  difference whose interval excludes 0 is significant at about the 5 % level.

``time_to_goal_s`` is averaged over the runs that reached the goal, ``cos_nu_mean_active``
over the runs in which |f_c| exceeded the metrics threshold at all.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

__all__ = ["MEANS", "RATES", "summarize", "t_interval", "wilson_interval", "write_summary"]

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
_PAIRED = ("collisions", "contact_time_s", "min_clearance_m", "f_c_mean_n", "goal_reached")
_REFERENCES = ("none", "force-field")


def wilson_interval(k: int, n: int, z: float = 1.959963984540054) -> dict[str, float | None]:
    """Share k / n with its Wilson score interval (95 % by default)."""
    if n == 0:
        return {"value": None, "lo": None, "hi": None}
    p = k / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    # The interval contains p; clamping keeps rounding at p = 0 or 1 from breaking that.
    return {
        "value": p,
        "lo": min(p, max(0.0, centre - half)),
        "hi": max(p, min(1.0, centre + half)),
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


def summarize(records: Sequence[dict[str, Any]], methods: Sequence[str]) -> dict[str, Any]:
    """Per-method aggregates, per-kind rates and paired differences; see the module notes."""
    by_method: dict[str, list[dict[str, Any]]] = {m: [] for m in methods}
    for r in records:
        by_method.setdefault(r["method"], []).append(r)
    out: dict[str, Any] = {"methods": {}, "by_kind": {}, "paired": {}}
    for m, recs in by_method.items():
        entry: dict[str, Any] = {"runs": len(recs)}
        for key in RATES:
            k = sum(1 for r in recs if _value(r, key))
            entry[key] = wilson_interval(k, len(recs))
        for key in MEANS:
            entry[key] = t_interval([v for r in recs if (v := _value(r, key)) is not None])
        out["methods"][m] = entry
        per_kind: dict[str, Any] = {}
        for kind in sorted({str(r.get("kind")) for r in recs}):
            sub = [r for r in recs if str(r.get("kind")) == kind]
            per_kind[kind] = {
                "runs": len(sub),
                "collided": wilson_interval(sum(r["collisions"] > 0 for r in sub), len(sub)),
                "goal_reached": wilson_interval(
                    sum(bool(r["goal_reached"]) for r in sub), len(sub)
                ),
            }
        out["by_kind"][m] = per_kind
    for ref in _REFERENCES:
        if ref not in by_method:
            continue
        base = {r["case_seed"]: r for r in by_method[ref]}
        out["paired"][ref] = {}
        for m, recs in by_method.items():
            if m == ref:
                continue
            pairs = [(r, base[r["case_seed"]]) for r in recs if r["case_seed"] in base]
            out["paired"][ref][m] = {
                key: t_interval(
                    [
                        a - b
                        for r, s in pairs
                        if (a := _value(r, key)) is not None and (b := _value(s, key)) is not None
                    ]
                )
                for key in _PAIRED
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


def summary_markdown(summary: dict[str, Any], title: str = "Closed-loop benchmark") -> str:
    """The tables of ``summary`` as Markdown (values with [95 % CI])."""
    methods = summary["methods"]
    head = ["method", "runs", *RATES.values(), *MEANS.values()]
    lines = [f"# {title}", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for m, e in methods.items():
        cells = [m, str(e["runs"])]
        cells += [_fmt(e[k], 0, pct=True) for k in RATES]
        cells += [_fmt(e[k], 3 if k.endswith("_m") else 2) for k in MEANS]
        lines.append("| " + " | ".join(cells) + " |")
    kinds = sorted({k for v in summary["by_kind"].values() for k in v})
    if kinds:
        lines += ["", "## Collision rate by world kind", ""]
        lines += ["| method | " + " | ".join(kinds) + " |", "|" + "---|" * (len(kinds) + 1)]
        for m, per in summary["by_kind"].items():
            row = [_fmt(per[k]["collided"], 0, pct=True) if k in per else "-" for k in kinds]
            lines.append(f"| {m} | " + " | ".join(row) + " |")
    for ref, per in summary["paired"].items():
        lines += ["", f"## Paired difference per case, method - {ref}", ""]
        lines += ["| method | " + " | ".join(_PAIRED) + " |", "|" + "---|" * (len(_PAIRED) + 1)]
        for m, d in per.items():
            lines.append(f"| {m} | " + " | ".join(_fmt(d[k], 3) for k in _PAIRED) + " |")
    return "\n".join(lines) + "\n"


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
    """Write ``summary.json``, ``summary.md`` and ``summary.png`` into ``out``; return it."""
    out_dir = Path(out)
    summary = summarize(records, methods)
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    (out_dir / "summary.md").write_text(summary_markdown(summary), encoding="utf-8")
    _plot(summary, out_dir / "summary.png")
    return summary
