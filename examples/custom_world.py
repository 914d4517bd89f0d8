"""A world of your own: a YAML file of walls, a start and a goal, driven by the path operator.

    python examples/custom_world.py [OUT.yaml]

The file is what ``mpcteleop simulate --world FILE`` reads (``mpcteleop.sim.world`` documents
every key): walls as ``[x1, y1, x2, y2]`` in metres, the start as ``[x, y, theta_deg]``, and a
path of waypoints for the ``path`` operator to follow.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path
from typing import Any

import mpcteleop

# A dog-leg corridor 1.4 m wide: east for 3 m, then north.
WORLD = """\
name: dog-leg
description: a corridor that turns left after 3 m
start: [0.5, 0.0, 0]
goal: [3.0, 2.5]
path: [[0.5, 0.0], [3.0, 0.0], [3.0, 2.5]]
walls:
  - [0.0, -0.7, 3.7, -0.7]
  - [3.7, -0.7, 3.7, 3.0]
  - [0.0, 0.7, 2.3, 0.7]
  - [2.3, 0.7, 2.3, 3.0]
  - [0.0, -0.7, 0.0, 0.7]
"""


def main(out: Path | None = None, duration_s: float = 25.0) -> dict[str, Any]:
    """Write the world to ``out`` (a temporary file by default), drive it under the default
    MPC on segments, and return the run's metrics and its distance to the goal [m]."""
    with tempfile.TemporaryDirectory() as tmp:
        path = out or Path(tmp) / "dog-leg.yaml"
        path.write_text(WORLD, encoding="utf-8")
        world = mpcteleop.load_world(path)
        spec = mpcteleop.RunSpec(world_file=str(path), assist="mpc-lines", duration_s=duration_s)
        trace = mpcteleop.simulate(spec, mpcteleop.preset("default"))
    metrics = mpcteleop.run_metrics(trace)
    end = trace["x_s"][-1, :2]
    assert world.goal is not None
    metrics["goal_distance_m"] = float(((end - world.goal) ** 2).sum() ** 0.5)
    return metrics


if __name__ == "__main__":
    m = main(Path(sys.argv[1]) if len(sys.argv) > 1 else None)
    print(
        f"dog-leg: {m['collisions']} collision(s), closest {m['min_clearance_m']:.3f} m, "
        f"{m['goal_distance_m']:.2f} m from the goal after {m['duration_s']:.0f} s"
    )
