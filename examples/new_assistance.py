"""A new assistance method, plugged in beside the built-in ones.

    python examples/new_assistance.py

Any object with the ``mpcteleop.Assistance`` protocol can assist: the loop hands it an
``Observation`` (pose, velocity, recent hand forces, the obstacle points or segments it asked
for) at every solve instant and holds the ``c_d`` it returns (3.6) until the next; the
operator feels that command as a force (3.24). ``register_assist`` gives it a name, so
``make_assist``, ``simulate`` and the sweeps build it like ``mpc-points``.

This one is the plainest repulsion: within ``reach_m`` of the nearest echo it commands a
velocity straight away from it, growing linearly to ``gain_m_s`` at the collision radius.
"""

from __future__ import annotations

from typing import Any

import numpy as np

import mpcteleop


class NearestEchoRepulsion:
    """Pushes the robot away from the nearest echo in reach (module notes)."""

    name = "repel-nearest"
    obstacles = "points"  # the loop feeds the sonar point memory (4.17)

    def __init__(self, radius_m: float, reach_m: float = 0.8, gain_m_s: float = 1.0) -> None:
        self.radius_m, self.reach_m, self.gain_m_s = radius_m, reach_m, gain_m_s

    def reset(self) -> None:
        """Nothing carries over between runs."""

    def warmup(self) -> None:
        """Nothing to compile."""

    def step(self, obs: mpcteleop.Observation) -> mpcteleop.AssistCommand:
        """c_d [m/s] away from the nearest echo: 0 beyond ``reach_m``, ``gain_m_s`` at the
        collision radius and closer."""
        rel = obs.points - obs.x_s[:2]
        if rel.shape[0] == 0:
            return mpcteleop.AssistCommand(c_d=np.zeros(3))  # status INACTIVE
        dist = np.hypot(rel[:, 0], rel[:, 1])
        i = int(np.argmin(dist))
        share = float(np.clip((self.reach_m - dist[i]) / (self.reach_m - self.radius_m), 0, 1))
        away = -rel[i] / dist[i]
        c_d = np.array([*(self.gain_m_s * share * away), 0.0])
        return mpcteleop.AssistCommand(c_d=c_d, status=0 if share > 0.0 else 1)


def main(duration_s: float = 14.0) -> dict[str, dict[str, Any]]:
    """The wall scenario under a careless push, without assistance and with the repulsion."""
    mpcteleop.register_assist(
        "repel-nearest",
        lambda params: NearestEchoRepulsion(radius_m=params.robot.radius_m + 0.05),
        replace=True,
    )
    params = mpcteleop.preset("default")
    out = {}
    for assist in ("none", "repel-nearest"):
        spec = mpcteleop.RunSpec(
            scenario="wall", assist=assist, operator="careless", duration_s=duration_s, seed=3
        )
        out[assist] = mpcteleop.run_metrics(mpcteleop.simulate(spec, params))
    return out


if __name__ == "__main__":
    for name, m in main().items():
        print(
            f"{name:>16}: {m['collisions']} collision(s), closest {m['min_clearance_m']:.3f} m, "
            f"mean felt force {m['f_c_mean_n']:.2f} N"
        )
