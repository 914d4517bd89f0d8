"""Benchmarks that compare assistance methods over many seeded closed-loop runs (issue 6).

- :mod:`.cases`: a case (generated world, random operator, seeds) from one integer;
- :mod:`.executors`: where runs execute (in-process, a process pool, a Dask cluster);
- :mod:`.closed_loop`: the pure run task and the resumable sweep;
- :mod:`.summary`: per-method aggregates with 95 % confidence intervals, tables, plots.
"""

from .closed_loop import RunTask, SweepConfig, run_sweep, run_task
from .executors import DaskExecutor, InlineExecutor, ProcessPoolExecutor, make_executor
from .summary import summarize, write_summary

__all__ = [
    "DaskExecutor",
    "InlineExecutor",
    "ProcessPoolExecutor",
    "RunTask",
    "SweepConfig",
    "make_executor",
    "run_sweep",
    "run_task",
    "summarize",
    "write_summary",
]
