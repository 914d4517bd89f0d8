"""The closed-loop benchmark: many seeded runs of every assistance method, resumable.

A sweep is N cases (:mod:`.cases`) times the listed methods. Each run is a
:class:`RunTask`, and :func:`run_task` is a pure function of it: it rebuilds the world and
the operator from the seeds, simulates (:func:`mpcteleop.sim.loop.run`), and returns the
run's ``metrics.json`` (:func:`mpcteleop.report.metrics.run_metrics`) plus the goal and the
case description. The sweep submits the tasks to an :class:`~.executors.Executor` and
appends every finished record as one JSON line to ``results.jsonl``; started again on the
same folder it skips the runs already there, so an interrupted sweep resumes. The folder's
``sweep.json`` holds the sweep's fixed settings; a different sweep in the same folder is an
error, and so is a non-empty folder without a sweep's signature (:mod:`mpcteleop._signature`:
the sweep writes into it, and must not overwrite a user's ``summary.md``). At the end
:mod:`.summary` writes ``summary.json``, ``summary.md`` and ``summary.png``.

Wall-clock quantities (:data:`TIMING_KEYS`) are the only fields that depend on the machine.
"""

from __future__ import annotations

import json
import os
import sys
import time
import traceback
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from .._signature import SIGNATURE, clean_leftovers
from ..avoidance.registry import make_assist
from ..config import params_to_dict
from ..errors import ConfigError, FormatError, ScenarioError
from ..outputs import json_text, require_signature, write_signature, write_text_atomic
from ..params import FaultParams, SystemParams
from ..report.metrics import run_metrics
from ..sim.generator import KINDS, SPLIT_OFFSETS, GeneratorParams
from ..sim.loop import RunInfo, run
from ..sim.trace import Trace
from .cases import CARELESS_SHARE, Case, build_operator, draw_case
from .executors import Executor, ResultFuture

__all__ = [
    "TIMING_KEYS",
    "RunTask",
    "SweepConfig",
    "auto_duration_s",
    "check_sweep_folder",
    "goal_metrics",
    "read_results",
    "run_sweep",
    "run_task",
    "split_method",
]

TIMING_KEYS = frozenset({"realtime_factor", "mpc_solve_ms_p50", "mpc_solve_ms_p99", "wall_time_s"})
RESULTS = "results.jsonl"
AUTO_BASE_S = 15.0  # of auto_duration_s [s]
AUTO_SPEED_M_S = 0.2  # of auto_duration_s: below the operators' median speed [m/s]
SWEEP = "sweep.json"
#: Everything a sweep writes into its folder (with :mod:`.summary`), as its signature lists.
SWEEP_FILES = [SWEEP, RESULTS, "summary.json", "summary.md", "summary.png"]


@dataclass(frozen=True)
class RunTask:
    """One run: a case, a method, and the fixed settings of the sweep.

    Attributes
    ----------
    case : world, operator, fault and seeds
    method : ``ASSIST`` or ``ASSIST@PRESET``, ASSIST a name of
        :data:`~mpcteleop.avoidance.registry.ASSISTS` (see :func:`split_method`)
    duration_s : simulated time [s], or None for :func:`auto_duration_s` of the case; a run
        ends early once the goal is reached
    params : every parameter of the system (the method's preset; the case's faults are
        applied on top)
    generator : ranges of the random worlds
    goal_tol_m : the goal counts as reached within this distance of the robot centre [m]
    """

    case: Case
    method: str
    duration_s: float | None
    params: SystemParams
    generator: GeneratorParams
    goal_tol_m: float

    @property
    def key(self) -> str:
        """Identifies the run within a sweep folder: ``<case seed>:<method>``."""
        return f"{self.case.seed}:{self.method}"


def with_drawn_fault(base: FaultParams, drawn: FaultParams) -> FaultParams:
    """The faults of a run: ``base`` (the sweep's parameters) with every field the case's
    drawn fault sets (differs from no fault) set on top."""
    none = FaultParams()
    changes = {
        f.name: getattr(drawn, f.name)
        for f in fields(FaultParams)
        if getattr(drawn, f.name) != getattr(none, f.name)
    }
    return replace(base, **changes)


def goal_metrics(trace: Trace, goal: np.ndarray, tol_m: float) -> dict[str, Any]:
    """``goal_reached`` and ``time_to_goal_s`` (first time within ``tol_m`` of the goal)."""
    d = np.hypot(*(trace["x_s"][:, :2] - np.asarray(goal)[:2]).T)
    hit = np.flatnonzero(d <= tol_m)
    reached = bool(hit.size)
    return {
        "goal_reached": reached,
        "time_to_goal_s": float(trace["t"][hit[0]]) if reached else None,
        "final_goal_distance_m": float(d[-1]),
    }


def split_method(spec: str) -> tuple[str, str | None]:
    """``'mpc-lines@thesis'`` -> ``('mpc-lines', 'thesis')``; no ``@`` -> (spec, None)."""
    name, sep, preset_name = spec.partition("@")
    return name, (preset_name if sep else None)


def auto_duration_s(path_length_m: float) -> float:
    """Simulated time granted to a case whose intended path is ``path_length_m`` long [s].

    ``AUTO_BASE_S + L / AUTO_SPEED_M_S``: the operators drive at about 0.26 m/s median on
    their way (indexing included), so a run of this length ends with the operator at the
    goal unless the assistance held it back, and the goal rate measures the assistance.
    """
    return AUTO_BASE_S + path_length_m / AUTO_SPEED_M_S


def run_task(task: RunTask) -> dict[str, Any]:
    """Simulate ``task`` and return its record (pure: the same task gives the same record,
    up to :data:`TIMING_KEYS`)."""
    t0 = time.perf_counter()
    gw = task.case.world(task.generator)
    world = gw.world
    if world.goal is None:
        raise ScenarioError(f"world {world.name!r} has no goal")
    params = replace(task.params, faults=with_drawn_fault(task.params.faults, task.case.faults))
    operator = build_operator(task.case.operator, gw, params)
    assist = make_assist(split_method(task.method)[0], params)
    info = RunInfo(world.name, task.method, task.case.operator.kind, task.case.seed)
    duration = task.duration_s or auto_duration_s(gw.path_length_m)
    goal = np.asarray(world.goal, dtype=float)[:2]

    def at_goal(pose: np.ndarray) -> bool:
        return bool(np.hypot(*(pose[:2] - goal)) <= task.goal_tol_m)

    trace = run(
        world, params, assist, operator, duration, task.case.seed, info=info, stop_when=at_goal
    )
    record: dict[str, Any] = {"key": task.key, "case_seed": task.case.seed, "method": task.method}
    record |= run_metrics(trace)
    record |= goal_metrics(trace, world.goal, task.goal_tol_m)
    record |= {
        "kind": gw.kind,
        "map_file": task.case.map_file,
        "design_clearance_m": gw.design_clearance_m,
        "path_clearance_m": gw.path_clearance_m,
        "intended_path_length_m": gw.path_length_m,
        "operator_params": task.case.operator.describe(),
        "fault": task.case.fault,
        "time_limit_s": duration,
        "wall_time_s": time.perf_counter() - t0,
    }
    return record


@dataclass(frozen=True)
class SweepConfig:
    """A sweep: ``runs`` cases of ``split`` from case seed ``seed``, each run by ``methods``.

    Case i has the seed ``SPLIT_OFFSETS[split] + seed + i``. ``params`` are the parameters
    of a method without ``@PRESET``; ``method_params`` those of each ``ASSIST@PRESET``
    method. ``duration_s`` None grants each case :func:`auto_duration_s`. ``fault_share``
    of the cases carry a fault (:mod:`.cases`); ``push_n`` (LO, HI) [N], when given, is the
    range of the careless operators' push and ``careless_share``, when given, the share of
    careless operators (:func:`~.cases.draw_operator`). The faults of ``params`` (a
    ``[faults]`` group of ``--params``) hold in every case; a drawn fault is set on top.
    """

    runs: int
    methods: tuple[str, ...]
    split: str = "heldout"
    seed: int = 0
    duration_s: float | None = None
    kinds: tuple[str, ...] = KINDS
    maps: tuple[str, ...] = ()
    params: SystemParams = field(default_factory=SystemParams)
    generator: GeneratorParams = field(default_factory=GeneratorParams)
    goal_tol_m: float = 0.35
    method_params: dict[str, SystemParams] = field(default_factory=dict)
    fault_share: float = 0.0
    push_n: tuple[float, float] | None = None
    careless_share: float | None = None

    def __post_init__(self) -> None:
        if self.runs < 1:
            raise ConfigError(f"runs must be >= 1, got {self.runs}")
        if not self.methods or len(set(self.methods)) != len(self.methods):
            raise ConfigError(f"methods must be a non-empty list without repeats: {self.methods}")
        if self.split not in SPLIT_OFFSETS:
            raise ConfigError(f"split must be one of {', '.join(SPLIT_OFFSETS)}, got {self.split}")
        span = min(v for v in SPLIT_OFFSETS.values() if v > 0)
        if not (self.seed >= 0 and self.seed + self.runs <= span):
            raise ConfigError(f"seed + runs must lie in [0, {span}], got {self.seed}+{self.runs}")
        if not ((self.duration_s is None or self.duration_s > 0) and self.goal_tol_m > 0):
            raise ConfigError("duration_s and goal_tol_m must be positive")
        if not (0.0 <= self.fault_share <= 1.0):
            raise ConfigError(f"fault_share must be in [0, 1], got {self.fault_share}")
        if self.push_n is not None and not (0.0 < self.push_n[0] <= self.push_n[1]):
            raise ConfigError(f"push_n must be 0 < LO <= HI [N], got {self.push_n}")
        if self.careless_share is not None and not (0.0 <= self.careless_share <= 1.0):
            raise ConfigError(f"careless_share must be in [0, 1], got {self.careless_share}")
        for m in self.methods:
            if split_method(m)[1] is not None and m not in self.method_params:
                raise ConfigError(f"method {m!r} names a preset but has no parameters")

    def fixed(self) -> dict[str, Any]:
        """The settings a folder's runs share (all but ``runs`` and ``methods``)."""
        return {
            "split": self.split,
            "seed": self.seed,
            "duration_s": self.duration_s,
            "kinds": list(self.kinds),
            "maps": [str(Path(m).resolve()) for m in self.maps],
            "params": params_to_dict(self.params),
            "generator": json.loads(json.dumps(asdict(self.generator))),
            "goal_tol_m": self.goal_tol_m,
            "fault_share": self.fault_share,
            # Only when set: the folders of sweeps with the default draw stay resumable.
            **({"push_n": list(self.push_n)} if self.push_n is not None else {}),
            **({"careless_share": self.careless_share} if self.careless_share is not None else {}),
        }

    def tasks(self) -> list[RunTask]:
        """Every run of the sweep, case by case."""
        offset = SPLIT_OFFSETS[self.split]
        maps = tuple(str(Path(m).resolve()) for m in self.maps)
        out = []
        for i in range(self.runs):
            case = draw_case(
                offset + self.seed + i,
                self.kinds,
                maps,
                self.params.operator,
                self.fault_share,
                self.push_n,
                CARELESS_SHARE if self.careless_share is None else self.careless_share,
            )
            for m in self.methods:
                params = self.method_params.get(m, self.params)
                out.append(
                    RunTask(case, m, self.duration_s, params, self.generator, self.goal_tol_m)
                )
        return out


def read_results(path: Path) -> dict[str, dict[str, Any]]:
    """The records of a results file by key (a later line wins); torn lines are skipped."""
    out: dict[str, dict[str, Any]] = {}
    if not path.is_file():
        return out
    # errors="replace": a line with broken bytes fails to parse and is skipped like a torn one.
    for line in path.read_text(encoding="utf-8", errors="replace").splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue  # a line cut by an interruption
        if not (isinstance(rec, dict) and isinstance(rec.get("key"), str)):
            continue
        earlier = out.get(rec["key"])
        if "error" in rec and earlier is not None and "error" not in earlier:
            continue  # never let a failure hide an earlier success
        out[rec["key"]] = rec
    return out


def _append(path: Path, line: str) -> None:
    """Append one JSON line and make it durable before the next run is counted."""
    with path.open("a+", encoding="utf-8") as fh:
        fh.seek(0, os.SEEK_END)
        if fh.tell() > 0:
            fh.seek(fh.tell() - 1)
            if fh.read(1) != "\n":
                fh.write("\n")  # close a line torn by an interruption
        fh.write(line)
        fh.flush()
        os.fsync(fh.fileno())


def _rewrite_clean(path: Path, records: dict[str, dict[str, Any]]) -> None:
    """Replace the results file by one whole line per record (torn and stale lines gone).

    Done once on resume, in one atomic step, so that the lines appended next never follow
    a torn one and the file stays what :func:`read_results` reads, on any reader.
    """
    if path.is_file():
        write_text_atomic(path, "".join(json_text(r, indent=None) for r in records.values()))


def _failure(task: RunTask, exc: Exception) -> dict[str, Any]:
    return {
        "key": task.key,
        "case_seed": task.case.seed,
        "method": task.method,
        "error": f"{type(exc).__name__}: {exc}",
        "traceback": traceback.format_exc(limit=8),
    }


def _record_line(task: RunTask, future: ResultFuture) -> tuple[dict[str, Any], str]:
    """The record of a finished run and its JSON line; a run that raised, or whose record
    cannot be written as JSON, becomes a failure record (never an exception: one bad run
    must not end the sweep, nor every resume of it)."""
    try:
        record = future.result()
        # Non-finite metrics are written as null (json_text), as in metrics.json.
        return record, json_text(record, indent=None)
    except Exception as exc:
        record = _failure(task, exc)
        return record, json_text(record, indent=None)


def _read_manifest(manifest: Path) -> Any:
    try:
        return json.loads(manifest.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise FormatError(
            manifest,
            exc.lineno,
            f"not a sweep manifest ({exc.msg}); delete it or use another --out",
        ) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise FormatError(manifest, None, f"cannot read the sweep manifest: {exc}") from None


def check_sweep_folder(out: str | Path, config: SweepConfig) -> None:
    """Make ``out`` the folder of ``config``'s sweep, or refuse it, before any work.

    An empty or new folder is signed as a sweep's and gets ``sweep.json``; a non-empty one
    must carry a sweep's signature (other files in it are left alone: the sweep deletes
    nothing) and the same fixed settings.

    Raises
    ------
    ConfigError
        naming ``--out`` and the folder: a file, cannot be created, not a sweep's folder,
        or another sweep's
    FormatError
        when its ``sweep.json`` cannot be parsed
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: is a file, not a folder; choose another --out")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"--out {out}: cannot create the folder: {exc.strerror}") from None
    for name in (SIGNATURE, *SWEEP_FILES):  # a killed sweep's temporary files are no foreign
        clean_leftovers(out / name)
    if any(out.iterdir()):
        require_signature(out, "--out", "sweep", exact=False)
    else:
        write_signature(out, "sweep", SWEEP_FILES)
    manifest = out / SWEEP
    fixed = json.loads(json_text(config.fixed()))
    if manifest.is_file():
        old = _read_manifest(manifest)
        if not isinstance(old, dict):
            raise FormatError(manifest, None, "not a sweep manifest (expected a JSON object)")
        if old != fixed:
            diff = sorted(k for k in fixed.keys() | old.keys() if old.get(k) != fixed.get(k))
            raise ConfigError(
                f"{out} holds another sweep (different {', '.join(diff)}); use another --out"
            )
    else:
        write_text_atomic(manifest, json_text(fixed))


@dataclass(frozen=True)
class SweepResult:
    """What a sweep did: records of the requested runs, and how many ran now or failed."""

    records: list[dict[str, Any]]
    ran: int
    skipped: int
    failed: int


def run_sweep(
    config: SweepConfig,
    executor: Executor,
    out: str | Path,
    progress: bool = True,
    task_fn: Callable[[RunTask], dict[str, Any]] = run_task,
) -> SweepResult:
    """Run the sweep's missing runs on ``executor``, appending to ``out/results.jsonl``.

    Returns the records of all the sweep's runs (previous and new), in task order. A task
    that raises is recorded with an ``error`` field and retried by the next resume.
    """
    out_dir = Path(out)
    check_sweep_folder(out_dir, config)
    results = out_dir / RESULTS
    tasks = config.tasks()
    previous = read_results(results)
    _rewrite_clean(results, previous)
    done = {k: r for k, r in previous.items() if "error" not in r}
    todo = [t for t in tasks if t.key not in done]
    bar = tqdm(
        total=len(tasks),
        initial=len(tasks) - len(todo),
        desc="closed-loop",
        unit="run",
        file=sys.stderr,
        disable=not progress,
    )
    failed = 0
    futures: dict[ResultFuture, RunTask] = {}
    try:
        for t in todo:
            futures[executor.submit(task_fn, t)] = t
        for fut in executor.as_completed(list(futures)):
            task = futures[fut]
            record, line = _record_line(task, fut)
            _append(results, line)
            if "error" in record:
                failed += 1
            else:
                done[task.key] = json.loads(line)  # as a resume will read it back
            bar.update(1)
    finally:
        bar.close()
    records = [done[t.key] for t in tasks if t.key in done]
    return SweepResult(
        records=records, ran=len(todo), skipped=len(tasks) - len(todo), failed=failed
    )
