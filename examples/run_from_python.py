"""One run from Python: a careless operator pushes at a wall, with and without the MPC.

    python examples/run_from_python.py

The same runs as ``mpcteleop simulate --scenario wall --operator careless --assist A``,
without the run folder: the trace stays in memory and its metrics are a dict.
"""

from __future__ import annotations

from typing import Any

import mpcteleop


def main(duration_s: float = 14.0) -> dict[str, dict[str, Any]]:
    """The metrics of the wall scenario under each assistance, by assistance name."""
    params = mpcteleop.preset("default")
    results = {}
    for assist in ("none", "mpc-points"):
        spec = mpcteleop.RunSpec(
            scenario="wall", assist=assist, operator="careless", duration_s=duration_s, seed=3
        )
        trace = mpcteleop.simulate(spec, params)
        results[assist] = mpcteleop.run_metrics(trace)
    return results


if __name__ == "__main__":
    for name, m in main().items():
        print(
            f"{name:>10}: {m['collisions']} collision(s), closest {m['min_clearance_m']:.3f} m, "
            f"mean felt force {m['f_c_mean_n']:.2f} N"
        )
