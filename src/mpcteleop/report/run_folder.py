"""A run folder: the files ``simulate`` writes for one trace."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ..outputs import json_text
from ..sim.trace import Trace
from .metrics import run_metrics
from .plots import plot_run

__all__ = ["write_run"]


def write_run(trace: Trace, out: str | Path) -> dict[str, Any]:
    """Write trace.npz, manifest.json, metrics.json and run.png into ``out``; return metrics.

    The files are written in place: to replace a run whole or not at all, write into the
    folder :func:`mpcteleop.outputs.output_dir` yields.
    """
    out_dir = trace.save(out)
    metrics = run_metrics(trace)
    (out_dir / "metrics.json").write_text(json_text(metrics), encoding="utf-8")
    plot_run(trace, out_dir / "run.png")
    return metrics
