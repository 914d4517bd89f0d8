"""Real-time factor of the 1 kHz loop, unassisted, against the same loop uncompiled.

Runs a 60 s unassisted simulation at 1 kHz twice per case: the loop as shipped (compiled
per-tick kernels) and, as the baseline measured in the same run, the same loop with numba
disabled in a subprocess (pure Python/numpy kernels, a shorter run scaled per tick).

    python benchmarks/bench_loop.py [--duration 60] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from mpcteleop.data_paths import shared_data_dir
from mpcteleop.params import SystemParams
from mpcteleop.sim.session import RunSpec, simulate

SHARED_MAP = shared_data_dir() / "maps" / "office.map"


def cases() -> list[tuple[str, RunSpec]]:
    out = [
        ("corner / path operator", RunSpec(scenario="corner", operator="path")),
        ("arena / path operator", RunSpec(scenario="arena", operator="path")),
    ]
    if SHARED_MAP.is_file():
        out.append(
            ("office.map / careless", RunSpec(world_file=str(SHARED_MAP), operator="careless"))
        )
    return out


def measure(spec: RunSpec, duration_s: float) -> float:
    """Simulated seconds per wall-clock second of one run (the loop only)."""
    params = SystemParams()
    simulate(RunSpec(**{**spec.__dict__, "duration_s": 0.5}), params)  # load compiled code
    t0 = time.perf_counter()
    trace = simulate(RunSpec(**{**spec.__dict__, "duration_s": duration_s}), params)
    wall = time.perf_counter() - t0
    return float(trace.manifest["realtime_factor"]) if wall > 0 else float("inf")


def _baseline(label: str, duration_s: float) -> float:
    """The same case with NUMBA_DISABLE_JIT=1, in a subprocess."""
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1"}
    code = (
        f"import sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); "
        "from bench_loop import cases, measure; "
        f"spec = dict(cases())[{label!r}]; print(measure(spec, {duration_s!r}))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    )
    return float(out.stdout.strip().splitlines()[-1])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--baseline-duration", type=float, default=5.0)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    rows = []
    print(f"{'case':28s} {'RTF':>8s} {'RTF uncompiled':>15s} {'ratio':>7s}  target RTF >= 20")
    for label, spec in cases():
        rtf = measure(spec, args.duration)
        base = _baseline(label, args.baseline_duration)
        rows.append(
            {
                "case": label,
                "duration_s": args.duration,
                "realtime_factor": rtf,
                "baseline_uncompiled_realtime_factor": base,
                "ratio": rtf / base,
            }
        )
        print(
            f"{label:28s} {rtf:8.1f} {base:15.2f} {rtf / base:7.1f}  "
            f"{'ok' if rtf >= 20 else 'BELOW TARGET'}"
        )
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
