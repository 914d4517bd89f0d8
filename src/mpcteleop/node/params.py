"""The live node's own parameters: the ``[node]`` group of a ``--params`` file.

The node runs the blocks of the simulation on a robot; what only a live process needs (its
clock's periods, the freshness of its inputs, the plausibility bounds of what arrives, the
frames of its sensors) lives here rather than in :class:`~mpcteleop.params.SystemParams`,
so that the ``thesis`` and ``default`` runs, their manifests and signatures stay exactly as
they are. :func:`load_node_params` reads one file for both: ``[node]`` into
:class:`NodeParams`, every other group as :func:`mpcteleop.config.load_params` does, with
the same errors (file, dotted key, value).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .._input import read_text
from ..config import _build, _parse, check_across_groups, params_from_mapping
from ..errors import ConfigError
from ..params import SystemParams

__all__ = ["NodeParams", "StaticFrame", "load_node_params"]

# (parent, child, x [m], y [m], yaw [rad]): ``child`` placed in ``parent``.
StaticFrame = tuple[str, str, float, float, float]


def _positive(name: str, value: float) -> None:
    if isinstance(value, bool) or not (isinstance(value, int | float) and value > 0.0):
        raise ConfigError(f"{name} must be a positive number, got {value!r}")
    if not math.isfinite(value):
        raise ConfigError(f"{name} must be finite, got {value!r}")


@dataclass(frozen=True, slots=True, kw_only=True)
class NodeParams:
    """What the live node needs beyond the run's parameters (no thesis values: a live robot).

    control_period_s : the node's command period [s]: ``cmd_vel`` and the felt force go out
        this often (50 Hz; RosAria's P3-DX takes commands at its 10 Hz SIP cycle or faster)
    operator_timeout_s : operator input older than this gives zero velocity [s]
    odom_timeout_s : odometry older than this gives zero velocity [s] (a P3-DX reports at
        10 Hz: 5 periods)
    sensor_period_s : the assumed period of an obstacle stream until it has shown its own
        (the median of its last intervals) [s]; a stream silent for
        ``watchdog.sonar_timeout_periods`` of its periods stops translation
    max_operator_speed_m_s, max_operator_turn_rad_s : an operator twist beyond these is
        implausible (a corrupt message, not a hand) and rejected; within them it is clipped
        to the robot's limits
    max_odom_speed_m_s : odometry that jumps faster than this from the previous message is
        rejected [m/s]
    max_sensor_range_m : obstacle points farther than this from their sensor are dropped [m]
    voxel_m : laser and cloud points are thinned to one per square of this side [m]
    odom_frame, base_frame : REP 105's world and robot frames
    static_frames : sensor frames placed by hand, each ``[parent, child, x_m, y_m,
        yaw_rad]``; TF (``/tf_static``, ``/tf``) adds to and overrides them
    warn_interval_s : a kind of rejected message is warned about at most this often [s]
    """

    control_period_s: float = 0.02
    operator_timeout_s: float = 0.25
    odom_timeout_s: float = 0.5
    sensor_period_s: float = 0.2
    max_operator_speed_m_s: float = 5.0
    max_operator_turn_rad_s: float = 20.0
    max_odom_speed_m_s: float = 10.0
    max_sensor_range_m: float = 30.0
    voxel_m: float = 0.05
    odom_frame: str = "odom"
    base_frame: str = "base_link"
    static_frames: tuple[StaticFrame, ...] = ()
    warn_interval_s: float = 5.0

    def __post_init__(self) -> None:
        for name in (
            "control_period_s", "operator_timeout_s", "odom_timeout_s", "sensor_period_s",
            "max_operator_speed_m_s", "max_operator_turn_rad_s", "max_odom_speed_m_s",
            "max_sensor_range_m", "voxel_m", "warn_interval_s",
        ):  # fmt: skip
            _positive(name, getattr(self, name))
        for name in ("odom_frame", "base_frame"):
            if not getattr(self, name):
                raise ConfigError(f"{name} must be a frame name, got {getattr(self, name)!r}")
        for i, (parent, child, *xyz) in enumerate(self.static_frames):
            if not parent or not child or parent == child:
                raise ConfigError(
                    f"static_frames[{i}]: parent and child must be two frame names, "
                    f"got {parent!r}, {child!r}"
                )
            if not all(math.isfinite(v) for v in xyz):
                raise ConfigError(f"static_frames[{i}]: x, y, yaw must be finite, got {xyz}")


def load_node_params(
    path: str | Path | None, base: SystemParams
) -> tuple[SystemParams, NodeParams]:
    """The run's parameters (``base`` overridden by the file) and the node's ``[node]``.

    Raises
    ------
    ConfigError
        Naming the file and the dotted key, as :func:`mpcteleop.config.load_params`.
    """
    if path is None:
        return base, NodeParams()
    path = Path(path)
    if path.suffix not in (".toml", ".yaml", ".yml"):
        raise ConfigError(f"{path}: unknown parameter file type (use .toml, .yaml or .yml)")
    data: dict[str, Any] = dict(_parse(path, read_text(path)))
    node_data = data.pop("node", {})
    try:
        if not isinstance(node_data, dict):
            raise ConfigError(f"node: expected a table, got {type(node_data).__name__}")
        node = _build(NodeParams, node_data, "node")
        params = params_from_mapping(data, base)
        check_across_groups(params)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    return params, node
