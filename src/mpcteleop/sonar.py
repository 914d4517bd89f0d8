"""The sonar ring block: beam model, noise, dropouts and world points (4.15)-(4.16), (5.5).

A :class:`SonarRing` is built from frozen :class:`~mpcteleop.params.SonarParams`; its only
state is :class:`SonarState` (which transducer fires next under the ``sequential``
schedule), and :meth:`SonarRing.sweep` is a pure step: same state, pose, walls and generator
state give the same :class:`SonarSweep`.

Beam model
----------
Each transducer casts ``rays_per_beam`` rays spread evenly across its cone of
``beam_width_deg`` (the edges included; one ray is the axis). A ray that first meets a wall
at an incidence (angle between the ray and the wall normal) of ``max_incidence_deg`` or more
is reflected away (specular miss): it returns nothing, and it does not see past that wall.
The beam's echo is the nearest first hit among the rays that do return, so a wall struck
obliquely by the nearer rays never hides a wall that another ray of the cone faces. The
reported range is that distance from the transducer, whatever ray produced it: the reading
carries the sonar's angular uncertainty, and (4.15) places it on the beam axis.

Wall ends echo too (edge diffraction, Kuc and Siegel, 1987): a wall end within
``edge_range_m`` of the transducer, inside its cone and in line of sight, returns an echo
at its distance, whatever the incidence of the wall. A wall end is an end point that does
not continue in a collinear wall (a free end, a door jamb, a corner of either kind); without
it a jamb met edge-on is invisible, which real transducers are not at short range. Edges
echo far more weakly than walls met head-on, hence the shorter range; 0 turns them off.

Gaussian noise of ``noise_std_m`` is added to the range (clipped at 0); a reading beyond
``max_range_m`` after the noise is "no echo", as the thesis discards such readings; each
fired transducer independently misses its echo with probability ``dropout_prob``. Ranges
follow REP 117: no echo in range is +inf (the transducer fired and heard nothing, as a
driver reports it), and NaN is no reading at all (a transducer not fired this sweep, or a
reading lost on its way, :mod:`~mpcteleop.sim.faults`). Every call draws the same number
of random variates for a given schedule (one normal and one uniform per fired transducer),
whatever the walls, so runs stay aligned.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .geometry import FloatArray, ray_cast, segments_near
from .params import SonarParams

__all__ = [
    "SonarRing",
    "SonarState",
    "SonarSweep",
    "transducer_poses",
    "world_points",
]

BoolArray = NDArray[np.bool_]

_NOISE_REACH = 5.0  # rays reach max_range + this many noise std, so noise can pull echoes in


@dataclass(frozen=True, slots=True)
class SonarState:
    """State of the ring: the transducer the ``sequential`` schedule fires next."""

    next_unit: int = 0


@dataclass(frozen=True, slots=True, eq=False)
class SonarSweep:
    """The output of one :meth:`SonarRing.sweep`; the arrays are read-only.

    Attributes
    ----------
    ranges : (N,) range from each transducer to its echo [m]; +inf for no echo (a miss
        included), NaN for a transducer not fired this call
    points : (N, 2) the echoes in the world frame [m] (:func:`world_points`); NaN where
        ``ranges`` is not finite
    fired : (N,) which transducers fired this call
    """

    ranges: FloatArray
    points: FloatArray
    fired: BoolArray

    def __post_init__(self) -> None:
        for array in (self.ranges, self.points, self.fired):
            array.setflags(write=False)

    def echoes(self) -> FloatArray:
        """(K, 2) the world points of the transducers that returned an echo [m]."""
        return np.asarray(self.points[np.isfinite(self.ranges)])


def transducer_poses(units: Sequence[tuple[float, float, float]]) -> FloatArray:
    """Transducer poses in SI from the parameter form ``(x [m], y [m], heading [deg])``.

    Returns
    -------
    (N, 3) array of x [m], y [m], heading alpha_j [rad] in the robot frame.
    """
    poses = np.array(units, dtype=float).reshape(-1, 3)
    poses[:, 2] = np.radians(poses[:, 2])
    return poses


def world_points(
    pose: ArrayLike, ranges: ArrayLike, units: ArrayLike, mode: Literal["thesis", "sensor"]
) -> FloatArray:
    """World coordinates of sonar echoes, (4.15) = (5.1)-(5.5); see E13.

    ``thesis`` mode implements (4.15) / (5.5) as printed,
    ``O_j = [x_s, y_s] + S_j [cos(theta_s + alpha_j), sin(theta_s + alpha_j)]``: the echo is
    placed at the robot centre plus the range along the beam heading, ignoring where the
    transducer sits on the body (E13; the thesis's r = 0.15 m is relative to such points).
    ``sensor`` mode starts from the transducer instead, (5.1) with
    ``P^1(j) = [u_x, u_y] + S_j [cos alpha_j, sin alpha_j]`` for a transducer at
    ``(u_x, u_y)`` in the robot frame.

    Parameters
    ----------
    pose : (3,) robot pose x_s [m], y_s [m], theta_s [rad] in the world frame
    ranges : (N,) S_j [m]; a range that is not finite (+inf: no echo; NaN: no reading)
        gives a NaN point
    units : (N, 3) transducer x [m], y [m], heading alpha_j [rad] in the robot frame
        (:func:`transducer_poses`)
    mode : 'thesis' or 'sensor'

    Returns
    -------
    (N, 2) points in the world frame [m].
    """
    p = np.asarray(pose, dtype=float).reshape(3)
    s = np.asarray(ranges, dtype=float).reshape(-1)
    s = np.where(np.isfinite(s), s, np.nan)  # no echo is no point, not one at infinity
    u = np.asarray(units, dtype=float).reshape(-1, 3)
    if s.shape[0] != u.shape[0]:
        raise ValueError(f"{s.shape[0]} ranges for {u.shape[0]} transducers")
    heading = p[2] + u[:, 2]
    x = p[0] + s * np.cos(heading)
    y = p[1] + s * np.sin(heading)
    if mode == "sensor":
        # robot_to_world of geometry, inlined: the position is added before the -s term
        c, si = math.cos(p[2]), math.sin(p[2])
        x = x + c * u[:, 0] - si * u[:, 1]
        y = y + si * u[:, 0] + c * u[:, 1]
    elif mode != "thesis":
        raise ValueError(f"mode must be 'thesis' or 'sensor', got {mode!r}")
    return np.stack([x, y], axis=1)


class SonarRing:
    """The sonar ring of the robot: geometry and beam model from :class:`SonarParams`.

    Parameters
    ----------
    params : the ring's parameters (transducer poses, range, cone, noise, mode, schedule)

    Notes
    -----
    With ``schedule='all'`` one :meth:`sweep` fires every transducer, the N_s readings of
    (4.16) for one sample time. With ``'sequential'`` each call fires one transducer, in
    index order, so the caller calls it N times as often for the same full-ring rate.
    """

    __slots__ = ("_cast_range", "_cos_max", "_half", "_offsets", "_params", "_reach", "_units")

    def __init__(self, params: SonarParams) -> None:
        self._params = params
        self._units = transducer_poses(params.units)
        self._units.setflags(write=False)
        half = math.radians(params.beam_width_deg) / 2.0
        self._half = half
        n_rays = params.rays_per_beam
        self._offsets = np.linspace(-half, half, n_rays) if n_rays > 1 else np.zeros(1)
        self._cos_max = math.cos(math.radians(params.max_incidence_deg))
        self._cast_range = params.max_range_m + _NOISE_REACH * params.noise_std_m
        offset = float(np.hypot(self._units[:, 0], self._units[:, 1]).max())
        # A ray from a transducer hits within offset + cast range of the robot centre.
        self._reach = self._cast_range + offset

    @property
    def params(self) -> SonarParams:
        """The ring's parameters."""
        return self._params

    @property
    def units(self) -> FloatArray:
        """(N, 3) transducer x [m], y [m], heading [rad] in the robot frame (read-only)."""
        return self._units

    @property
    def n_units(self) -> int:
        """Number of transducers N."""
        return int(self._units.shape[0])

    def initial_state(self) -> SonarState:
        """The state before the first sweep: transducer 0 fires first."""
        return SonarState(next_unit=0)

    def sweep(
        self,
        state: SonarState,
        pose: ArrayLike,
        segments: ArrayLike,
        rng: np.random.Generator,
    ) -> tuple[SonarState, SonarSweep]:
        """Fire the transducers due now and return their readings.

        Parameters
        ----------
        state : the ring's state (from :meth:`initial_state` or the previous call)
        pose : (3,) robot pose x [m], y [m], theta [rad] in the world frame
        segments : (M, 4) walls ``x1, y1, x2, y2`` in the world frame [m]
        rng : source of the noise and dropouts

        Returns
        -------
        new_state : the state for the next call
        sweep : ranges, world points and fired flags of every transducer
        """
        p = np.asarray(pose, dtype=float).reshape(-1)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ValueError(f"pose must be 3 finite numbers, got {pose!r}")
        walls = np.asarray(segments, dtype=float).reshape(-1, 4)
        n = self.n_units
        if not (0 <= state.next_unit < n):
            raise ValueError(f"state.next_unit must be in [0, {n}), got {state.next_unit}")
        if self._params.schedule == "all":
            due = np.arange(n)
            new_state = state
        else:
            due = np.array([state.next_unit])
            new_state = SonarState(next_unit=(state.next_unit + 1) % n)

        true_range = self._beam_ranges(p, walls, due)
        noise = rng.standard_normal(due.shape[0]) * self._params.noise_std_m
        dropped = rng.random(due.shape[0]) < self._params.dropout_prob
        measured = np.maximum(true_range + noise, 0.0)  # inf stays inf
        echo = (measured <= self._params.max_range_m) & ~dropped

        ranges = np.full(n, np.nan)  # NaN: no reading (a transducer not fired this sweep)
        ranges[due] = np.where(echo, measured, np.inf)  # +inf: no echo in range (REP 117)
        fired = np.zeros(n, dtype=bool)
        fired[due] = True
        points = world_points(p, ranges, self._units, self._params.mode)
        return new_state, SonarSweep(ranges=ranges, points=points, fired=fired)

    def _beam_ranges(
        self, pose: FloatArray, walls: FloatArray, due: NDArray[np.intp]
    ) -> FloatArray:
        """Noise-free echo range of each due transducer [m], ``inf`` for no echo: (F,).

        One vectorised :func:`~mpcteleop.geometry.ray_cast` over all rays of all due beams,
        against the walls within reach of the robot.
        """
        x, y, theta = float(pose[0]), float(pose[1]), float(pose[2])
        c, s = math.cos(theta), math.sin(theta)
        u = self._units[due]
        # robot_to_world of geometry, inlined: the position is added before the -s term
        origin_x = x + c * u[:, 0] - s * u[:, 1]
        origin_y = y + s * u[:, 0] + c * u[:, 1]
        n_rays = self._offsets.shape[0]
        origins = np.repeat(np.stack([origin_x, origin_y], axis=1), n_rays, axis=0)
        angles = ((theta + u[:, 2])[:, None] + self._offsets[None, :]).reshape(-1)
        near = segments_near(walls, pose[:2], self._reach)
        hit_range, cos_incidence = ray_cast(origins, angles, near, self._cast_range)
        # Specular miss: incidence >= max_incidence, i.e. |cos| <= cos(max); NaN (no hit) too.
        returns = cos_incidence > self._cos_max
        per_ray = np.where(returns, hit_range, np.inf).reshape(-1, n_rays)
        ranges = np.asarray(per_ray.min(axis=1))
        if self._params.edge_range_m > 0.0:
            axes = theta + u[:, 2]
            edges = _edge_ranges(
                np.stack([origin_x, origin_y], axis=1), axes, near, self._params, self._half
            )
            ranges = np.minimum(ranges, edges)
        return ranges


_SAME_POINT_M = 1e-6  # end points closer than this are one joint
_COLLINEAR_SIN = math.sin(math.radians(5.0))  # a joint this straight is no edge
_OCCLUSION_TOL_M = 1e-6  # a wall crossed this far short of an edge hides it


def wall_ends(walls: FloatArray) -> FloatArray:
    """The end points of ``walls`` (M, 4) [m] that are edges, (K, 2) [m].

    An end point where another wall continues in nearly the same direction (within 5
    degrees) is a joint of one straight wall, not an edge; every other end point is (free
    ends, convex and concave corners). Points shared by several walls appear once.
    """
    w = np.asarray(walls, dtype=float).reshape(-1, 4)
    if w.shape[0] == 0:
        return np.zeros((0, 2))
    ends = np.vstack((w[:, :2], w[:, 2:]))  # (2M, 2): starts, then finishes
    d = w[:, 2:] - w[:, :2]
    unit = d / np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-12)[:, None]
    direction = np.vstack((unit, unit))  # of the wall each end belongs to
    gap = np.hypot(*(ends[:, None, :] - ends[None, :, :]).transpose(2, 0, 1))
    joined = gap < _SAME_POINT_M
    sin = np.abs(
        direction[:, None, 0] * direction[None, :, 1]
        - direction[:, None, 1] * direction[None, :, 0]
    )
    owner = np.tile(np.arange(w.shape[0]), 2)
    other_wall = owner[:, None] != owner[None, :]
    continues = np.any(joined & other_wall & (sin < _COLLINEAR_SIN), axis=1)
    first = ~np.any(np.triu(joined, 1).T, axis=1)  # the first of each group of shared ends
    edges: FloatArray = ends[~continues & first]
    return edges


def _edge_ranges(
    origins: FloatArray, axes: FloatArray, walls: FloatArray, params: SonarParams, half: float
) -> FloatArray:
    """Range of the nearest wall end each beam hears [m], ``inf`` for none: (F,).

    A wall end echoes within ``edge_range_m`` when it lies inside the cone (half-angle
    ``half`` [rad] about the axis ``axes`` [rad]) and no wall crosses the line to it.
    """
    out = np.full(origins.shape[0], np.inf)
    ends = wall_ends(walls)
    if ends.shape[0] == 0:
        return out
    rel = ends[None, :, :] - origins[:, None, :]  # (F, K, 2)
    dist = np.hypot(rel[..., 0], rel[..., 1])
    off_axis = np.abs(
        np.remainder(np.arctan2(rel[..., 1], rel[..., 0]) - axes[:, None] + np.pi, 2 * np.pi)
        - np.pi
    )
    beam, end = np.nonzero((dist <= params.edge_range_m) & (off_axis <= half) & (dist > 0.0))
    if beam.size == 0:
        return out
    bearing = np.arctan2(rel[beam, end, 1], rel[beam, end, 0])
    hit, _ = ray_cast(origins[beam], bearing, walls, params.edge_range_m)
    seen = hit >= dist[beam, end] - _OCCLUSION_TOL_M
    np.minimum.at(out, beam[seen], dist[beam, end][seen])
    return out
