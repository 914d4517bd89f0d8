"""Real-time factor of the 1 kHz loop, unassisted and assisted, against the loop uncompiled.

Each case is a 60 s simulation at 1 kHz under the ``thesis`` preset (its rates: sonar and
solves every 0.2 s; ``--preset default`` runs the recommended one), run twice: the loop as
shipped (compiled kernels, loaded before the clock starts, so compile time is excluded)
and, as the baseline measured in the same run, the same case with numba disabled in a
subprocess (pure Python/numpy kernels; a shorter run, the factor being per simulated second).

Worlds: the built-in ``corner`` and ``arena`` scenarios with the path operator, and a
building of :data:`FLOORS` copies of the shared ``office.map`` side by side (505 walls) with
the careless operator. Targets: unassisted >= 20x real time; ``mpc-points`` and
``mpc-lines`` >= 50x.

    python benchmarks/bench_loop.py [--duration 60] [--baseline-duration 3] [--preset NAME]
        [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from mpcteleop.config import preset
from mpcteleop.data_paths import shared_data_dir
from mpcteleop.io.mobilesim import read_map, write_map
from mpcteleop.sim.session import RunSpec, simulate

SHARED_MAP = shared_data_dir() / "maps" / "office.map"
FLOORS = 5
ASSISTS = ("none", "mpc-points", "mpc-lines")
TARGET = {"none": 20.0, "mpc-points": 50.0, "mpc-lines": 50.0}


def building(path: Path) -> Path:
    """Write :data:`FLOORS` copies of office.map side by side, 1 m apart, to ``path``; the
    robot starts at the first copy's home."""
    office = read_map(SHARED_MAP)
    width = float(np.ptp(office.lines[:, [0, 2]])) + 1.0
    lines = np.vstack(
        [office.lines + np.array([k * width, 0.0, k * width, 0.0]) for k in range(FLOORS)]
    )
    write_map(replace(office, lines=lines, points=np.zeros((0, 2))), path)
    return path


def cases(tmp: Path) -> list[tuple[str, RunSpec]]:
    """(label, run) of every world; the building only if the shared map is there."""
    out = [
        ("corner / path", RunSpec(scenario="corner", operator="path")),
        ("arena / path", RunSpec(scenario="arena", operator="path")),
    ]
    if SHARED_MAP.is_file():
        world = str(building(tmp / "building.map"))
        out.append(
            (f"{FLOORS} x office.map / careless", RunSpec(world_file=world, operator="careless"))
        )
    return out


def measure(spec: RunSpec, duration_s: float, preset_name: str = "thesis") -> float:
    """Simulated seconds per wall-clock second of one run (the loop only)."""
    params = preset(preset_name)
    simulate(replace(spec, duration_s=0.5), params)  # load the compiled code
    t0 = time.perf_counter()
    trace = simulate(replace(spec, duration_s=duration_s), params)
    wall = time.perf_counter() - t0
    return float(trace.manifest["realtime_factor"]) if wall > 0 else float("inf")


def _baseline(spec: RunSpec, duration_s: float, preset_name: str) -> float:
    """The same run with NUMBA_DISABLE_JIT=1, in a subprocess."""
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1"}
    code = (
        f"import sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); "
        "from bench_loop import measure; from mpcteleop.sim.session import RunSpec; "
        f"print(measure(RunSpec(**{spec.__dict__!r}), {duration_s!r}, {preset_name!r}))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    )
    return float(out.stdout.strip().splitlines()[-1])


def _load() -> str:
    one, five, _ = os.getloadavg()
    return f"load average {one:.2f} (1 min), {five:.2f} (5 min) on {os.cpu_count()} cores"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--baseline-duration", type=float, default=3.0)
    ap.add_argument("--json", type=Path)
    ap.add_argument(
        "--preset", default="thesis", help="parameter preset (default: thesis, its rates)"
    )
    args = ap.parse_args()
    rows = []
    print(_load())
    print(f"{'case':28s} {'assist':11s} {'RTF':>8s} {'uncompiled':>11s} {'ratio':>7s}  target")
    with tempfile.TemporaryDirectory() as tmp:
        for label, world in cases(Path(tmp)):
            for assist in ASSISTS:
                spec = replace(world, assist=assist)
                rtf = measure(spec, args.duration, args.preset)
                base = _baseline(spec, args.baseline_duration, args.preset)
                target = TARGET[assist]
                rows.append(
                    {
                        "case": label,
                        "assist": assist,
                        "preset": args.preset,
                        "duration_s": args.duration,
                        "realtime_factor": rtf,
                        "baseline_uncompiled_realtime_factor": base,
                        "ratio": rtf / base,
                        "target_realtime_factor": target,
                    }
                )
                verdict = "ok" if rtf >= target else "BELOW TARGET"
                print(
                    f"{label:28s} {assist:11s} {rtf:8.1f} {base:11.2f} {rtf / base:7.1f}  "
                    f">= {target:.0f}: {verdict}"
                )
    print(_load())
    if args.json:
        args.json.write_text(json.dumps({"load": _load(), "rows": rows}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
