"""Every parameter of the system, as frozen dataclasses validated on construction.

Defaults are the thesis's (Tables 6.1 and 6.2 and the text of chapter 6) where it gives them,
in SI units (see E6 in docs/ERRATA.md for the torque units); where the thesis is silent the default
is a documented choice of this project. ``SystemParams()`` is the ``thesis`` preset.

Diagonal matrices are stored as 3-tuples of their diagonal, in the order (x, y, theta).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from .errors import ConfigError

__all__ = [
    "MAX_DECELERATION_M_S2",
    "MAX_HORIZON_STEPS",
    "MAX_LATENCY_S",
    "MAX_MONITOR_MARGIN_M",
    "MAX_RUN_DURATION_S",
    "MAX_TICK_S",
    "MIN_TICK_S",
    "RENAMED_CHOICES",
    "CbfParams",
    "FaultParams",
    "ForceFieldParams",
    "MapperParams",
    "MasterParams",
    "MonitorParams",
    "MpcParams",
    "OperatorParams",
    "RobotParams",
    "SimParams",
    "SolverParams",
    "SonarParams",
    "StopZonesParams",
    "SystemParams",
    "TeleopParams",
    "Vec3",
    "WatchdogParams",
    "renamed_choice",
]

Vec3 = tuple[float, float, float]

# The P3-DX front sonar ring, SonarUnit 0..7 of p3dx-sh.p: (x [m], y [m], heading [deg]).
P3DX_FRONT_SONARS: tuple[Vec3, ...] = (
    (0.069, 0.136, 90.0),
    (0.114, 0.119, 50.0),
    (0.148, 0.078, 30.0),
    (0.166, 0.027, 10.0),
    (0.166, -0.027, -10.0),
    (0.148, -0.078, -30.0),
    (0.114, -0.119, -50.0),
    (0.069, -0.136, -90.0),
)


# Physical limits, stated once. A value outside them is not a different experiment but a
# run that cannot be simulated or means nothing, so construction rejects it.

# One day bounds a run: longer than any teleoperation session. The loop preallocates its
# trace at about 200 bytes per tick, so a day at the thesis's 1 kHz is already ~17 GB, and
# 1e9 s asked numpy for 7 TiB before failing.
MAX_RUN_DURATION_S = 86_400.0
# The tick: 10 us is 100 times finer than the thesis's 1 ms, enough to check convergence;
# finer only multiplies the trace's memory. 0.1 s (10 Hz) is the coarsest tick that still
# samples an operator's hand (voluntary motion reaches about 5 Hz) and fits twice in the
# MPC's 0.2 s step; coarser, it is not the 1 kHz haptic loop of (3.13)-(3.21) being simulated.
MIN_TICK_S = 1e-5
MAX_TICK_S = 0.1
# The MPC horizon: the dense QP grows as (2 N)^2 and a solve as N^3; 50 steps of 0.2 s look
# 10 s ahead, far beyond what the 1.7 m sonars show at 1 m/s. 10,000 raised MemoryError.
MAX_HORIZON_STEPS = 50
# Solver latency: the thesis's plan covers its horizon, 5 x 0.2 s = 1 s; a command applied
# later than that acts on a prediction the robot has already driven through, and a latency
# as long as the run never applies any (1e9 s silently turned the assistance off).
MAX_LATENCY_S = 1.0
# The collision monitor: a margin past 0.15 m makes the 0.5 m wide P3-DX wider than a 0.8 m
# doorway; a braking deceleration past 1 g asks more grip than a wheel on a floor has.
MAX_MONITOR_MARGIN_M = 0.15
MAX_DECELERATION_M_S2 = 9.81


def _positive(name: str, value: float) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
        raise ConfigError(f"{name} must be a positive finite number, got {value!r}")


def _non_negative(name: str, value: float) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and value >= 0):
        raise ConfigError(f"{name} must be a non-negative finite number, got {value!r}")


def _vec3(name: str, value: Vec3, *, positive: bool = True) -> None:
    if not (isinstance(value, tuple) and len(value) == 3):
        raise ConfigError(f"{name} must be a list of 3 numbers, got {value!r}")
    for i, v in enumerate(value):
        (_positive if positive else _non_negative)(f"{name}[{i}]", v)


def _in_range(name: str, value: float, lo: float, hi: float, unit: str) -> None:
    if not (isinstance(value, int | float) and math.isfinite(value) and lo <= value <= hi):
        raise ConfigError(f"{name} must be in [{lo:g}, {hi:g}] {unit}, got {value!r}")


def _choice(name: str, value: str, choices: tuple[str, ...]) -> None:
    if value not in choices:
        renamed = renamed_choice(name, value)
        if renamed is not None:
            raise ConfigError(f"{name} {renamed}")
        raise ConfigError(f"{name} must be one of {', '.join(choices)}; got {value!r}")


# Choices that were renamed: (field, old value) -> new value. The old spelling is refused
# with a message naming the new one, never silently accepted.
RENAMED_CHOICES: dict[tuple[str, str], str] = {("extractor", "default"): "explaining"}


def renamed_choice(name: str, value: object) -> str | None:
    """``"'OLD' was renamed 'NEW'"`` if ``value`` is an old spelling of field ``name``'s
    choice, else None."""
    new = RENAMED_CHOICES.get((name, value)) if isinstance(value, str) else None
    return None if new is None else f"{value!r} was renamed {new!r}"


@dataclass(frozen=True, slots=True, kw_only=True)
class TeleopParams:
    """Malysz-Sirouspour teleoperation controller, (3.13)-(3.21); Table 6.1.

    Attributes
    ----------
    admittance : a, force-to-velocity gain [(m/s)/N, (m/s)/N, (rad/s)/(N m)] (E6).
    position_gain_1_s : diagonal of Lambda [1/s].
    scaling : diagonal of k_p, master-to-slave position scaling, X_s ~ k_p X_m.
    omega : diagonal of Omega [-].
    sigma : diagonal of Sigma [-]; 1 uses the filtered master velocity for the slave (E1).
    w_x, w_c : task weights of W_xc (3.19).
    cutoff_rad_s : C of the filter (3.15) [rad/s].
    k_h, k_f : gains of the master and slave force measurements (k_f = 0: no slave sensor).
    """

    admittance: Vec3 = (0.1, 0.1, 10.0)
    position_gain_1_s: Vec3 = (1.0, 1.0, 1.0)
    scaling: Vec3 = (15.0, 15.0, 2.0)
    omega: Vec3 = (0.2, 0.2, 0.2)
    sigma: Vec3 = (1.0, 1.0, 1.0)
    w_x: float = 1.0
    w_c: float = 1.0
    cutoff_rad_s: float = 100.0 * math.pi
    k_h: float = 1.0
    k_f: float = 0.0

    def __post_init__(self) -> None:
        for name in ("admittance", "position_gain_1_s", "scaling", "omega"):
            _vec3(name, getattr(self, name))
        _vec3("sigma", self.sigma, positive=False)
        for name in ("w_x", "w_c", "cutoff_rad_s", "k_h"):
            _positive(name, getattr(self, name))
        _non_negative("k_f", self.k_f)


@dataclass(frozen=True, slots=True, kw_only=True)
class RobotParams:
    """P3-DX differential-drive robot with its onboard velocity controller.

    The footprint is the circle of ``RobotRadius`` in p3dx-sh.p (0.25 m) centred on the
    rotation centre, so turning in place never touches a wall and only translation can be
    blocked. Speed limit 1 m/s (Table 6.1's robot maximum). The acceleration limits are the
    project's choice (the thesis gives none): high enough that the onboard loop is not the
    bottleneck of the closed-loop model (4.4), within what the P3-DX firmware accepts.
    """

    radius_m: float = 0.25
    max_speed_m_s: float = 1.0
    max_turn_rate_rad_s: float = math.radians(300.0)
    accel_m_s2: float = 3.0
    turn_accel_rad_s2: float = 30.0

    def __post_init__(self) -> None:
        for name in (
            "radius_m",
            "max_speed_m_s",
            "max_turn_rate_rad_s",
            "accel_m_s2",
            "turn_accel_rad_s2",
        ):
            _positive(name, getattr(self, name))


@dataclass(frozen=True, slots=True, kw_only=True)
class MasterParams:
    """Planar 3-DOF haptic handle under a low-level velocity (admittance) loop.

    The handle is a mass on (x, y, theta) whose actuators track the controller's velocity
    command with gain ``velocity_gain_1_s`` and cancel the F/T-sensed hand force (so the
    handle behaves as a velocity source, the assumption (3.11) of the framework).
    ``workspace`` is the half-range of each axis around the centre [m, m, rad]; with the
    thesis mapping the robot reaches ``k_p * workspace`` before the operator must index
    (the clutch, which re-centres the handle while the robot holds still).
    """

    mass: Vec3 = (0.5, 0.5, 0.002)  # [kg, kg, kg m^2]
    velocity_gain_1_s: float = 2000.0
    workspace: Vec3 = (0.1, 0.1, math.radians(60.0))
    force_limit: Vec3 = (20.0, 20.0, 4.0)  # actuator saturation [N, N, N m]
    index_return_m_s: float = 0.5  # handle speed scale while re-centring under the clutch

    def __post_init__(self) -> None:
        for name in ("mass", "workspace", "force_limit"):
            _vec3(name, getattr(self, name))
        _positive("velocity_gain_1_s", self.velocity_gain_1_s)
        _positive("index_return_m_s", self.index_return_m_s)


@dataclass(frozen=True, slots=True, kw_only=True)
class SonarParams:
    """The 8 front sonars of the P3-DX, (4.15)-(4.16); E13.

    ``mode`` 'thesis' places an echo at robot centre + range along the beam (4.15); 'sensor'
    places it from the transducer pose. ``schedule`` 'all' fires all 8 every sweep (4.16),
    'sequential' fires one transducer per ``period / 8``.

    ``max_range_m`` is the thesis's (readings beyond are no echo); the rest describes the
    simulated transducers (:mod:`mpcteleop.sonar`), the world the thesis's hardware sensed,
    and is the same under every preset: the cone, the rays cast across it, the incidence
    beyond which a wall reflects the ping away, noise, dropouts, and ``edge_range_m``, the
    range within which a wall end (a door jamb, a corner) echoes by diffraction whatever
    the incidence (Kuc and Siegel, 1987; E27).
    """

    units: tuple[Vec3, ...] = P3DX_FRONT_SONARS
    max_range_m: float = 1.7
    beam_width_deg: float = 30.0
    rays_per_beam: int = 7
    max_incidence_deg: float = 60.0
    noise_std_m: float = 0.01
    dropout_prob: float = 0.02
    edge_range_m: float = 1.0
    mode: Literal["thesis", "sensor"] = "thesis"
    schedule: Literal["all", "sequential"] = "all"

    def __post_init__(self) -> None:
        if not self.units:
            raise ConfigError("units must list at least one transducer")
        for i, unit in enumerate(self.units):
            if not (isinstance(unit, tuple) and len(unit) == 3):
                raise ConfigError(f"units[{i}] must be [x_m, y_m, heading_deg], got {unit!r}")
            # A NaN heading or position casts no ray that can hit a wall: the robot is blind.
            if not all(isinstance(v, int | float) and math.isfinite(v) for v in unit):
                raise ConfigError(f"units[{i}] must be 3 finite numbers, got {unit!r}")
        _positive("max_range_m", self.max_range_m)
        _non_negative("beam_width_deg", self.beam_width_deg)
        if not (isinstance(self.rays_per_beam, int) and self.rays_per_beam >= 1):
            raise ConfigError(f"rays_per_beam must be an integer >= 1, got {self.rays_per_beam!r}")
        _positive("max_incidence_deg", self.max_incidence_deg)
        _non_negative("noise_std_m", self.noise_std_m)
        _non_negative("edge_range_m", self.edge_range_m)
        if not (0.0 <= self.dropout_prob < 1.0):
            raise ConfigError(f"dropout_prob must be in [0, 1), got {self.dropout_prob!r}")
        _choice("mode", self.mode, ("thesis", "sensor"))
        _choice("schedule", self.schedule, ("all", "sequential"))


@dataclass(frozen=True, slots=True, kw_only=True)
class MapperParams:
    """Point memory (4.17) and the incremental Hough segment extractor (Tables 5.2, 5.3, 6.2).

    ``membership_tol_m`` is the distance under which a new point belongs to a stored segment
    (Table 5.3 line 1, E11); the thesis gives no value, the default is Res_rho.

    ``extractor`` selects the segment extractor of the loop: 'thesis' (Table 5.3 as
    printed, E11, E12, E24) or 'explaining' (:mod:`mpcteleop.mapping.segments`: an echo a
    segment explains joins it and never votes again, collinear overlaps merged, gaps split,
    least-squares ends, weighted echoes, a confidence per segment; called 'default' before,
    a name that :data:`RENAMED_CHOICES` refuses with the new one). The loop keeps 'thesis'
    under both presets; ``mpcteleop lines`` uses 'explaining' unless told otherwise. Its
    parameters (unused by 'thesis'):

    * ``fit_tol_m`` (0.05): largest residual of a supporting echo [m];
    * ``max_gap_m`` (0.35): largest gap between consecutive supporting echoes along a
      segment [m] (a doorway is wider, sonar echoes of a wall passed at 1 m/s and 5 Hz are
      0.2 m apart);
    * ``seed_window_m`` (1.0): half-length of the window a new echo seeds a line in [m];
    * ``merge_angle_deg`` (3.0), ``merge_dist_m`` (0.05): collinear overlapping segments
      closer than these merge (the near-duplicate definition of the segment quality);
    * ``range_std_m`` (0.01), ``range_std_per_m`` (0.01), ``bearing_std_deg`` (2.0): the
      echo uncertainty sigma_r = range_std_m + range_std_per_m R and the bearing error
      that set each echo's weight (Tardós et al., 2002);
    * ``min_confidence`` (3.0): the loop's adapter hands the MPC only the segments whose
      confidence (weighted support, in head-on echoes at 1 m) reaches this;
    * ``buffer_echoes`` (1024), ``max_segments`` (4096): memory bounds (unexplained echoes
      kept; segments kept, the least confident dropped first).

    Free-space carving (either extractor, E25; off under ``thesis``): with ``carve`` the
    segments handed to the MPC lose every part that the inner cone (half-angle
    ``carve_half_angle_deg``) of a beam of the last ``carve_sweeps`` sweeps saw through,
    nearer than its echo minus ``carve_range_tol_m`` (:mod:`mpcteleop.mapping.carve`).

    Echo support (either extractor, E34; off under ``thesis``): with ``support_gap_m`` a
    handed segment loses every stretch longer than that [m] on which no echo of the last
    ``support_sweeps`` sweeps (None: since the start) fell within a cell (``support_cell_m``
    square) or its neighbours (:mod:`mpcteleop.mapping.support`).

    Unexplained echoes (either extractor; off under ``thesis``, near and recent ones under
    ``default``, see E28 in the README): with
    ``echo_points`` the echoes of the last ``n_sample`` sweeps (the point memory (4.17))
    that lie farther than ``echo_explained_m`` from every segment handed out join the
    segments as zero-length ones, which (5.18) treats as the points of (4.18) (E10). A wall
    needs ``n_thr`` votes before Table 5.3 stores its segment; until then it is an obstacle
    only as echoes. ``echo_sweeps`` keeps only the echoes of that many latest sweeps (None:
    all ``n_sample``), ``echo_near_m`` only those within that distance of the robot at the
    latest sweep [m] (None: all).
    """

    n_sample: int = 30
    n_thr: int = 10
    l_thr_m: float = 0.6
    res_rho_m: float = 0.04
    res_theta_deg: float = 2.0
    membership_tol_m: float = 0.04
    extractor: Literal["thesis", "explaining"] = "thesis"
    fit_tol_m: float = 0.05
    max_gap_m: float = 0.35
    seed_window_m: float = 1.0
    merge_angle_deg: float = 3.0
    merge_dist_m: float = 0.05
    range_std_m: float = 0.01
    range_std_per_m: float = 0.01
    bearing_std_deg: float = 2.0
    min_confidence: float = 3.0
    buffer_echoes: int = 1024
    max_segments: int = 4096
    carve: bool = False
    carve_sweeps: int = 30
    carve_half_angle_deg: float = 5.0
    carve_range_tol_m: float = 0.05
    echo_points: bool = False
    echo_explained_m: float = 0.1
    echo_sweeps: int | None = None
    echo_near_m: float | None = None
    support_gap_m: float | None = None
    support_cell_m: float = 0.05
    support_sweeps: int | None = None

    def __post_init__(self) -> None:
        if self.support_gap_m is not None:
            _positive("support_gap_m", self.support_gap_m)
        _positive("support_cell_m", self.support_cell_m)
        s = self.support_sweeps
        if s is not None and not (isinstance(s, int) and s >= 1):
            raise ConfigError(f"support_sweeps must be an integer >= 1 or absent, got {s!r}")
        for name in ("n_sample", "n_thr", "carve_sweeps"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 1):
                raise ConfigError(f"{name} must be an integer >= 1, got {v!r}")
        for name in ("l_thr_m", "res_rho_m", "res_theta_deg", "membership_tol_m"):
            _positive(name, getattr(self, name))
        _choice("extractor", self.extractor, ("thesis", "explaining"))
        for name in ("fit_tol_m", "max_gap_m", "seed_window_m", "merge_dist_m", "range_std_m"):
            _positive(name, getattr(self, name))
        for name in ("range_std_per_m", "bearing_std_deg", "min_confidence"):
            _non_negative(name, getattr(self, name))
        for name in ("carve", "echo_points"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"{name} must be true or false, got {getattr(self, name)!r}")
        _non_negative("echo_explained_m", self.echo_explained_m)
        if self.echo_sweeps is not None and not (
            isinstance(self.echo_sweeps, int) and 1 <= self.echo_sweeps <= self.n_sample
        ):
            raise ConfigError(
                f"echo_sweeps must be an integer from 1 to n_sample = {self.n_sample}, "
                f"got {self.echo_sweeps!r}"
            )
        if self.echo_near_m is not None:
            _positive("echo_near_m", self.echo_near_m)
        if not (0.0 < self.carve_half_angle_deg < 90.0):
            raise ConfigError(
                f"carve_half_angle_deg must be in (0, 90), got {self.carve_half_angle_deg!r}"
            )
        _non_negative("carve_range_tol_m", self.carve_range_tol_m)
        if not (0.0 <= self.merge_angle_deg < 90.0):
            raise ConfigError(f"merge_angle_deg must be in [0, 90), got {self.merge_angle_deg!r}")
        for name, least in (("buffer_echoes", 2 * self.n_thr), ("max_segments", 16)):
            v = getattr(self, name)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= least):
                raise ConfigError(f"{name} must be an integer >= {least}, got {v!r}")


@dataclass(frozen=True, slots=True, kw_only=True)
class MpcParams:
    """The MPC problem (4.23) and (5.18); Table 6.1.

    ``force_threshold`` bounds |f_m_hat + f_c| elementwise [N, N, N m] (E6). ``distance``
    selects the point-segment distance of the segment constraint: 'exact' (default, E17) or
    the thesis's smoothed blend (5.19). ``forecast_window_s`` is the span of recent force
    samples fitted by the linear extrapolation (4.7), E15; ``forecast`` 'hold' keeps the last
    sample instead. ``latency_s`` models the solver latency: the plan computed from data at t
    applies from t + latency.

    Beyond the thesis (E16, E21; the ``thesis`` preset keeps the first choice of each):
    ``unseen`` 'free' treats space no sonar looks at as empty; 'occupied' places virtual
    obstacles on an arc ``radius_m + unseen_margin_m`` about the robot over the sector behind
    the sonar ring's field of view (no data, no go), so a plan may back into it by at most
    ``unseen_margin_m``. ``unseen_anchor`` 'held' (E30) keeps the arc's centre where the
    robot was while the robot is behind it, so the margin bounds the whole way backward, at
    any solve rate; 'solve' centres it on each solve's pose, which lets a robot re-solved
    every 20 ms creep back a margin per solve. ``fallback`` after a failed solve: 'brake'
    cancels the operator's predicted motion; 'plan' applies the solver's plan if it
    keeps every obstacle constraint (it only misses a speed or force bound), else the
    previous plan shifted if that one does, else the brake. ``soft_guard``: a SOFT plan
    (collision slack) is braked instead when its first move heads toward the 'nearest'
    obstacle if the robot is within r of it, or closes on 'any' obstacle the robot is
    within r of and ends deeper than ``soft_band_m`` inside r [m] (the band lets a robot
    inside r work its way out; unused under 'nearest'). ``infeasible``: what a SOFT solve
    (an infeasible problem, E16) applies: 'slack', the l1 slack plan as it is; 'floor'
    (E33), the plan of the same problem solved again with each obstacle held, step by step,
    at the distance that plan or the brake keeps, whichever is nearer (both then meet it):
    the cost (4.21), not sub-millimetre slack, picks among the plans no worse than those.
    """

    horizon_steps: int = 5
    step_s: float = 0.2
    radius_m: float = 0.15
    step_weights: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0, 1.0)
    angle_weight: float = 0.4
    force_weight: Vec3 = (1.0, 1.0, 0.1)
    eps: float = 1e-4
    force_threshold: Vec3 = (5.0, 5.0, 2.0)
    speed_threshold_m_s: float = 1.0
    turn_rate_threshold_rad_s: float = 5.0
    forecast: Literal["linear", "hold"] = "linear"
    forecast_window_s: float = 0.2
    distance: Literal["exact", "thesis"] = "exact"
    latency_s: float = 0.0
    unseen: Literal["free", "occupied"] = "free"
    unseen_margin_m: float = 0.05
    unseen_anchor: Literal["held", "solve"] = "held"
    fallback: Literal["brake", "plan"] = "brake"
    soft_guard: Literal["nearest", "any"] = "nearest"
    soft_band_m: float = 0.025
    infeasible: Literal["slack", "floor"] = "slack"

    def __post_init__(self) -> None:
        n = self.horizon_steps
        if not (isinstance(n, int) and 1 <= n <= MAX_HORIZON_STEPS):
            raise ConfigError(
                f"horizon_steps must be an integer in [1, {MAX_HORIZON_STEPS}], got {n!r}"
            )
        if len(self.step_weights) != self.horizon_steps:
            raise ConfigError(
                f"step_weights must have horizon_steps={self.horizon_steps} entries, "
                f"got {len(self.step_weights)}"
            )
        for i, w in enumerate(self.step_weights):
            _positive(f"step_weights[{i}]", w)
        for name in (
            "step_s",
            "radius_m",
            "angle_weight",
            "eps",
            "speed_threshold_m_s",
            "turn_rate_threshold_rad_s",
            "forecast_window_s",
        ):
            _positive(name, getattr(self, name))
        _vec3("force_weight", self.force_weight)
        _vec3("force_threshold", self.force_threshold)
        _in_range("latency_s", self.latency_s, 0.0, MAX_LATENCY_S, "s")
        _choice("forecast", self.forecast, ("linear", "hold"))
        _choice("distance", self.distance, ("exact", "thesis"))
        _choice("unseen", self.unseen, ("free", "occupied"))
        _non_negative("unseen_margin_m", self.unseen_margin_m)
        _choice("unseen_anchor", self.unseen_anchor, ("held", "solve"))
        _choice("fallback", self.fallback, ("brake", "plan"))
        _choice("soft_guard", self.soft_guard, ("nearest", "any"))
        _non_negative("soft_band_m", self.soft_band_m)
        _choice("infeasible", self.infeasible, ("slack", "floor"))


@dataclass(frozen=True, slots=True, kw_only=True)
class OperatorParams:
    """Simulated operators (the thesis has none: these are the project's models).

    Path operator: a hand impedance (``stiffness``, ``damping``) pulls the handle toward the
    master pose that a carrot ``lookahead_m`` ahead on the intended path asks for; the operator
    sees the robot ``reaction_delay_s`` late and cannot push beyond ``force_limit``. It does
    not see the walls. Careless operator: a constant hand force ``push`` in the handle frame
    (forward x, left y, torque), aligned with the robot's start heading.
    """

    stiffness: Vec3 = (100.0, 100.0, 0.6)  # [N/m, N/m, N m/rad]
    damping: Vec3 = (4.0, 4.0, 0.02)  # [N s/m, N s/m, N m s/rad]
    force_limit: Vec3 = (5.0, 5.0, 1.0)  # [N, N, N m], the device's rating (Table 6.1)
    lookahead_m: float = 0.5
    reaction_delay_s: float = 0.15
    push: Vec3 = (4.0, 0.0, 0.0)
    index_margin: float = 0.8  # share of the handle workspace at which the operator indexes

    def __post_init__(self) -> None:
        for name in ("stiffness", "damping", "force_limit"):
            _vec3(name, getattr(self, name))
        _positive("lookahead_m", self.lookahead_m)
        _non_negative("reaction_delay_s", self.reaction_delay_s)
        if not (isinstance(self.push, tuple) and len(self.push) == 3):
            raise ConfigError(f"push must be a list of 3 numbers, got {self.push!r}")
        if not (0.1 <= self.index_margin <= 1.0):
            raise ConfigError(f"index_margin must be in [0.1, 1], got {self.index_margin!r}")


@dataclass(frozen=True, slots=True, kw_only=True)
class SimParams:
    """Rates of the loop, as integer numbers of ticks of ``tick_s`` (1 kHz in the thesis).

    ``operator_period_ticks`` is how often a simulated operator re-plans its intent (100 Hz
    by default, a human's rate); its hand impedance acts every tick.
    """

    tick_s: float = 0.001
    sonar_period_ticks: int = 200  # T_s = 0.2 s: one sweep per MPC step (4.16)
    solve_period_ticks: int = 200  # MPC solve period, default T_s
    operator_period_ticks: int = 10

    def __post_init__(self) -> None:
        _in_range("tick_s", self.tick_s, MIN_TICK_S, MAX_TICK_S, "s")
        for name in ("sonar_period_ticks", "solve_period_ticks", "operator_period_ticks"):
            v = getattr(self, name)
            if not (isinstance(v, int) and v >= 1):
                raise ConfigError(f"{name} must be an integer >= 1, got {v!r}")


@dataclass(frozen=True, slots=True, kw_only=True)
class SolverParams:
    """Tuning of the production SQP of :mod:`mpcteleop.avoidance.mpc.sqp` (no thesis values).

    max_iter : SQP iterations per solve (warm starts refine at the next solve)
    n_select : obstacle constraints per step in each QP (the nearest ones)
    select_margin_m : only obstacles within ``r + select_margin_m`` of a step enter the QP [m]
    hess_floor : smallest eigenvalue of the QP Hessian (times the smallest step weight)
    slack_reg : mu, the small quadratic weight on the slacks (strict convexity)
    pred_tol : stop when the predicted merit decrease is below ``pred_tol (1 + |merit|)``
    step_tol : stop when the accepted step is below this [N]
    armijo, max_backtrack : sufficient-decrease fraction and halvings of the line search
    feas_tol_m : collision violation tolerated in an OK plan [m]
    hard_tol : normalised speed/force violation tolerated in an OK plan (a share of the
        threshold: 0.01 lets the force bound (4.13) be met to 1 %, E23)
    multi_start : run the SQP from every candidate start and keep the end of lowest merit,
        instead of descending from the start of lowest merit (the brake, mostly, whose
        basin is often not the best one); as many solves per step as there are starts
    """

    max_iter: int = 10
    n_select: int = 4
    select_margin_m: float = 0.3
    hess_floor: float = 1e-2
    slack_reg: float = 1.0
    pred_tol: float = 1e-5
    step_tol: float = 1e-6
    armijo: float = 1e-4
    max_backtrack: int = 12
    feas_tol_m: float = 1e-4
    hard_tol: float = 1e-6
    multi_start: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.multi_start, bool):
            raise ConfigError(f"multi_start must be true or false, got {self.multi_start!r}")
        for name in ("max_iter", "n_select", "max_backtrack"):
            v = getattr(self, name)
            if not (isinstance(v, int) and 1 <= v <= 1000):
                raise ConfigError(f"{name} must be an integer in [1, 1000], got {v!r}")
        for name in ("select_margin_m", "hess_floor", "slack_reg", "pred_tol", "step_tol"):
            _positive(name, getattr(self, name))
        for name in ("feas_tol_m", "hard_tol"):
            _positive(name, getattr(self, name))
        if not (0.0 < self.armijo < 0.5):
            raise ConfigError(f"armijo must be in (0, 0.5), got {self.armijo!r}")


@dataclass(frozen=True, slots=True, kw_only=True)
class ForceFieldParams:
    """The ``force-field`` baseline (:mod:`mpcteleop.avoidance.baselines.force_field`; no thesis
    values). Its collision radius and command bound are the system's, shared by every
    assistance (:class:`mpcteleop.avoidance.base.Envelope`).

    Attributes
    ----------
    influence_m : d0, clearance beyond which a point exerts nothing [m]
    gain_m2_s : k of ``k (1/d - 1/d0)`` [m^2/s]
    min_clearance_m : d is floored here so that 1/d stays finite [m]
    steer_gain_1_m : k_s, turn-rate command per lateral push [(rad/s)/(m/s)]
    max_turn_rad_s : bound on the rotational component of c_d [rad/s]
    """

    influence_m: float = 0.8
    gain_m2_s: float = 0.08
    min_clearance_m: float = 0.01
    steer_gain_1_m: float = 2.0
    max_turn_rad_s: float = 1.5

    def __post_init__(self) -> None:
        for name in ("influence_m", "gain_m2_s", "min_clearance_m"):
            _positive(name, getattr(self, name))
        for name in ("steer_gain_1_m", "max_turn_rad_s"):
            _non_negative(name, getattr(self, name))
        if self.min_clearance_m >= self.influence_m:
            raise ConfigError(
                f"min_clearance_m ({self.min_clearance_m}) must be below influence_m "
                f"({self.influence_m})"
            )


@dataclass(frozen=True, slots=True, kw_only=True)
class CbfParams:
    """The ``cbf`` baseline (:mod:`mpcteleop.avoidance.baselines.cbf`; no thesis values); radius and
    command bound as for :class:`ForceFieldParams`.

    Attributes
    ----------
    alpha_1_s : gain alpha of the class-K function ``alpha h`` [1/s]; alpha times the solve
        period (0.2 s) must stay below 1 for the held command to keep h >= 0
    slack_weight : rho, weight of the squared slack against the squared command [-]
    n_nearest : number of nearest points given a barrier each
    reach_m : points farther than this from the robot centre are ignored [m]
    slack_tol_m_s : slack above which the step reports SOFT [m/s]
    """

    alpha_1_s: float = 1.5
    slack_weight: float = 1.0e4
    n_nearest: int = 12
    reach_m: float = 1.5
    slack_tol_m_s: float = 1.0e-3

    def __post_init__(self) -> None:
        for name in ("alpha_1_s", "slack_weight", "reach_m", "slack_tol_m_s"):
            _positive(name, getattr(self, name))
        if isinstance(self.n_nearest, bool) or not (
            isinstance(self.n_nearest, int) and self.n_nearest >= 1
        ):
            raise ConfigError(f"n_nearest must be an integer >= 1, got {self.n_nearest!r}")


@dataclass(frozen=True, slots=True, kw_only=True)
class StopZonesParams:
    """The ``stop-zones`` baseline, Nav2 Collision Monitor models
    (:mod:`mpcteleop.avoidance.baselines.stop_zones`; no thesis values); radius and command bound as
    for :class:`ForceFieldParams`.

    Attributes
    ----------
    stop_distance_m : length of the stop box beyond the radius, ahead of the robot [m]
    slowdown_distance_m : length of the slowdown box beyond the radius [m]
    side_margin_m : half-width of both boxes beyond the radius [m]
    slowdown_ratio : speed scale in the slowdown zone (Nav2's tutorial uses 30 %) [-]
    time_before_collision_s : M of the approach model [s]
    simulation_time_step_s : step of the approach model's arc simulation [s]
    min_points : points inside a zone that trigger it (Nav2's ``min_points``)
    """

    stop_distance_m: float = 0.12
    slowdown_distance_m: float = 0.5
    side_margin_m: float = 0.0
    slowdown_ratio: float = 0.3
    time_before_collision_s: float = 1.2
    simulation_time_step_s: float = 0.05
    min_points: int = 2

    def __post_init__(self) -> None:
        for name in (
            "stop_distance_m",
            "slowdown_distance_m",
            "time_before_collision_s",
            "simulation_time_step_s",
        ):
            _positive(name, getattr(self, name))
        if not (isinstance(self.side_margin_m, int | float) and 0 <= self.side_margin_m < 1):
            raise ConfigError(f"side_margin_m must be in [0, 1) m, got {self.side_margin_m!r}")
        if not (0.0 <= self.slowdown_ratio <= 1.0):
            raise ConfigError(f"slowdown_ratio must be in [0, 1], got {self.slowdown_ratio!r}")
        if self.slowdown_distance_m < self.stop_distance_m:
            raise ConfigError(
                f"slowdown_distance_m ({self.slowdown_distance_m}) must be >= "
                f"stop_distance_m ({self.stop_distance_m})"
            )
        if isinstance(self.min_points, bool) or not (
            isinstance(self.min_points, int) and self.min_points >= 1
        ):
            raise ConfigError(f"min_points must be an integer >= 1, got {self.min_points!r}")


@dataclass(frozen=True, slots=True, kw_only=True)
class WatchdogParams:
    """The loop's guards against stale and implausible data (E16; no thesis values).

    sonar_timeout_periods : with no fresh sonar sweep for this many sonar periods, an
        assistance that needs sensing cannot vouch for the robot: it is brought to a stop
        and held until sweeps arrive again (the trace records why)
    operator_timeout_s : a hand-force stream silent this long is treated as a released
        handle (zero force) [s]
    hand_force_max : elementwise magnitude beyond which a hand-force sample is rejected as a
        sensor fault (and counted) [N, N, N m]: well above any hand, within an F/T sensor
    silent_ring_s : with readings of no echo (+inf, REP 117) from every beam for longer than
        this while an echo is due, an assistance that needs sensing
        cannot vouch for the space ahead: translation is held, turning in place stays free
        [s] (None: off, the thesis). An echo is due of a beam where one of the last echoes
        of the ring lies in its cone within reach (``expect_*``); a silence with none due
        is that of free space, and vouches as an echo does
    suspect_beam_sweeps : a beam that stays silent at this many sweeps taken on the move at
        which it was due an echo from the recent echoes of the other beams is counted
        suspect (None: off, the thesis); counted only, the robot is not held
    expect_cone_deg : half-angle of the cone an echo is due in [deg] (the 30 deg beam's own)
    expect_range_m : how near its transducer an echo is due [m]
    """

    sonar_timeout_periods: int = 3
    operator_timeout_s: float = 0.1
    hand_force_max: Vec3 = (100.0, 100.0, 10.0)
    silent_ring_s: float | None = None
    suspect_beam_sweeps: int | None = None
    expect_cone_deg: float = 15.0
    expect_range_m: float = 1.0

    def __post_init__(self) -> None:
        v = self.sonar_timeout_periods
        if not (isinstance(v, int) and v >= 1):
            raise ConfigError(f"sonar_timeout_periods must be an integer >= 1, got {v!r}")
        n = self.suspect_beam_sweeps
        if n is not None and not (isinstance(n, int) and not isinstance(n, bool) and n >= 1):
            raise ConfigError(f"suspect_beam_sweeps must be an integer >= 1, got {n!r}")
        _positive("operator_timeout_s", self.operator_timeout_s)
        _vec3("hand_force_max", self.hand_force_max)
        if self.silent_ring_s is not None:
            _positive("silent_ring_s", self.silent_ring_s)
        if not (
            isinstance(self.expect_cone_deg, int | float) and 0.0 < self.expect_cone_deg < 90.0
        ):
            raise ConfigError(f"expect_cone_deg must be in (0, 90), got {self.expect_cone_deg!r}")
        _positive("expect_range_m", self.expect_range_m)


@dataclass(frozen=True, slots=True, kw_only=True)
class FaultParams:
    """Faults injected into the loop, to test the guards (all off by default).

    sonar_stop_s : the sonar stream stops at this time [s] (None: never)
    sonar_dropout_prob : per-echo loss on top of the sonar model's own
    operator_nan_s : the hand force reads NaN for ``nan_duration_s`` from this time [s]
    operator_silent_s : the hand-force stream stops arriving at this time [s]
    solver_fail_prob : probability that an assistance step is reported failed
    nan_duration_s : length of the NaN burst [s]
    """

    sonar_stop_s: float | None = None
    sonar_dropout_prob: float = 0.0
    operator_nan_s: float | None = None
    operator_silent_s: float | None = None
    solver_fail_prob: float = 0.0
    nan_duration_s: float = 0.1

    def __post_init__(self) -> None:
        for name in ("sonar_stop_s", "operator_nan_s", "operator_silent_s"):
            v = getattr(self, name)
            if v is not None:
                _non_negative(name, v)
        for name in ("sonar_dropout_prob", "solver_fail_prob"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and 0.0 <= v <= 1.0):
                raise ConfigError(f"{name} must be a probability in [0, 1], got {v!r}")
        _positive("nan_duration_s", self.nan_duration_s)

    @property
    def active(self) -> bool:
        """Whether any fault is set."""
        return (
            self.sonar_stop_s is not None
            or self.operator_nan_s is not None
            or self.operator_silent_s is not None
            or self.sonar_dropout_prob > 0.0
            or self.solver_fail_prob > 0.0
        )


@dataclass(frozen=True, slots=True, kw_only=True)
class MonitorParams:
    """The collision monitor on the robot's velocity command
    (:mod:`mpcteleop.avoidance.monitor`; no thesis values, off under ``thesis``).

    enabled : limit the commanded forward speed so that the robot can stop before the
        assistance's obstacle model (for assistances that have one)
    margin_m : the footprint (the placement radius) is inflated by this [m]; at most
        ``MAX_MONITOR_MARGIN_M`` = 0.15 m, at which the 0.5 m wide P3-DX counts as 0.8 m
        wide, a doorway's width
    deceleration_m_s2 : the braking deceleration the law assumes [m/s^2], used up to the
        onboard loop's ``robot.accel_m_s2`` (all it can brake at); at most
        ``MAX_DECELERATION_M_S2``, 1 g: a wheel on a floor grips no harder
    """

    enabled: bool = False
    margin_m: float = 0.02
    deceleration_m_s2: float = 3.0

    def __post_init__(self) -> None:
        if not isinstance(self.enabled, bool):
            raise ConfigError(f"enabled must be true or false, got {self.enabled!r}")
        _in_range("margin_m", self.margin_m, 0.0, MAX_MONITOR_MARGIN_M, "m")
        _positive("deceleration_m_s2", self.deceleration_m_s2)
        _in_range("deceleration_m_s2", self.deceleration_m_s2, 0.0, MAX_DECELERATION_M_S2, "m/s^2")


@dataclass(frozen=True, slots=True, kw_only=True)
class SystemParams:
    """All parameters of one run. The defaults are the ``thesis`` preset."""

    teleop: TeleopParams = field(default_factory=TeleopParams)
    robot: RobotParams = field(default_factory=RobotParams)
    master: MasterParams = field(default_factory=MasterParams)
    sonar: SonarParams = field(default_factory=SonarParams)
    mapper: MapperParams = field(default_factory=MapperParams)
    mpc: MpcParams = field(default_factory=MpcParams)
    operator: OperatorParams = field(default_factory=OperatorParams)
    sim: SimParams = field(default_factory=SimParams)
    solver: SolverParams = field(default_factory=SolverParams)
    force_field: ForceFieldParams = field(default_factory=ForceFieldParams)
    cbf: CbfParams = field(default_factory=CbfParams)
    stop_zones: StopZonesParams = field(default_factory=StopZonesParams)
    watchdog: WatchdogParams = field(default_factory=WatchdogParams)
    faults: FaultParams = field(default_factory=FaultParams)
    monitor: MonitorParams = field(default_factory=MonitorParams)
