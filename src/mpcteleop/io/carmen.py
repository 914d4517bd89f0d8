"""Reader of CARMEN log files (plain or gzip), and laser scans turned into world points.

One message per line, ``NAME fields... ipc_timestamp ipc_hostname logger_timestamp``:

* ``FLASER n r_1 .. r_n x y theta odom_x odom_y odom_theta ...`` (old front-laser format);
  ``x y theta`` is the (in ``*-corrected`` logs, SLAM-corrected) pose of the scan;
* ``ROBOTLASER1 laser_type start_angle fov angular_resolution max_range accuracy
  remission_mode n r_1 .. r_n n_rem rem_1 .. rem_nrem laser_x laser_y laser_theta robot_x
  robot_y robot_theta tv rv forward_safety_dist side_safety_dist turn_axis ...``;
* ``ODOM x y theta tv rv accel ...``.

``PARAM name value ...`` lines are kept as strings. Other messages (SYNC, NEFF, RAWLASER...)
and ``#`` comments are skipped unread. A line of the three types above must have exactly
the fields of its layout (FLASER ``n + 11``, ROBOTLASER1 ``n + n_rem + 24``, ODOM 10, the
message name included), every number finite, every pose coordinate and range within
:data:`~mpcteleop._input.MAX_COORDINATE_M` (10 km) and every angle within
:data:`~mpcteleop._input.MAX_ANGLE_RAD`; otherwise :class:`~mpcteleop.errors.FormatError`
names the file, the line and the field. So does a binary or non-UTF-8 line, and a log whose
scans hold no valid range at all.

FLASER carries no beam geometry: it is CARMEN's SICK convention, the first beam at -90
degrees and 1 degree apart for 180 or 181 beams, 0.5 for 360 or 361, 0.25 for 400 or 401
(from -50 degrees for those), else pi / (n - 1) from -90 degrees. A range at or beyond
the maximum range (ROBOTLASER1's field, else the ``robot_front_laser_max`` PARAM, else 81 m
as the SICK LMS reports no echo as 81.91 m) is no echo, as is a range <= 0.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from .._input import MAX_RANGE_M
from ..errors import FormatError
from ..geometry import FloatArray
from ..params import P3DX_FRONT_SONARS
from . import _carmen_lines as _cl
from ._carmen_lines import flaser_angles

__all__ = [
    "CarmenLog",
    "LaserScans",
    "Odometry",
    "SonarLike",
    "flaser_angles",
    "read_log",
    "scan_points",
    "sonar_like",
]

DEFAULT_MAX_RANGE_M = 81.0


@dataclass(frozen=True, slots=True)
class LaserScans:
    """K laser scans of n beams, one beam layout for all.

    Attributes
    ----------
    times_s : (K,) ipc timestamps [s]
    poses : (K, 3) pose of each scan, world frame (x [m], y [m], theta [rad]): FLASER's
        corrected ``x y theta``, ROBOTLASER1's laser pose
    odom_poses : (K, 3) FLASER's odometry pose, ROBOTLASER1's robot pose
    ranges_m : (K, n) ranges [m], NaN for no echo
    angles_rad : (n,) beam angles in the scan frame [rad], counter-clockwise from ahead
    max_range_m : the maximum range used to mark no echo [m]
    message : the message type the scans came from
    """

    times_s: FloatArray
    poses: FloatArray
    odom_poses: FloatArray
    ranges_m: FloatArray
    angles_rad: FloatArray
    max_range_m: float
    message: str

    def __len__(self) -> int:
        return int(self.times_s.shape[0])


@dataclass(frozen=True, slots=True)
class Odometry:
    """ODOM messages: times (J,) [s], poses (J, 3), tv (J,) [m/s], rv (J,) [rad/s]."""

    times_s: FloatArray
    poses: FloatArray
    tv_m_s: FloatArray
    rv_rad_s: FloatArray


@dataclass(frozen=True, slots=True)
class CarmenLog:
    """A CARMEN log: its laser scans, odometry and PARAM values (as strings)."""

    scans: LaserScans
    odometry: Odometry
    params: dict[str, str]


def read_log(
    path: str | os.PathLike[str],
    *,
    laser: Literal["auto", "FLASER", "ROBOTLASER1"] = "auto",
    max_range_m: float | None = None,
    max_lines: int | None = None,
    max_scans: int | None = None,
) -> CarmenLog:
    """Read a CARMEN log (gzip recognised by its magic bytes, not its name).

    Parameters
    ----------
    laser : which laser messages make the scans; ``auto`` takes ROBOTLASER1 when the log
        has any, else FLASER
    max_range_m : ranges at or beyond are no echo [m]; None: see the module notes
    max_lines, max_scans : stop after this many lines, or scans of the chosen type

    Raises
    ------
    FormatError
        Naming the file and line of a malformed message (see the module notes), or the
        file when it cannot be read or its scans hold no valid range at all.
    """
    p = Path(path)
    if not p.is_file():
        raise FormatError(p, None, "no such file")
    scans: dict[str, list[_cl.Scan]] = {"FLASER": [], "ROBOTLASER1": []}
    odom: list[FloatArray] = []
    params: dict[str, tuple[str, int]] = {}  # name -> (value, line)
    try:
        for lineno, tok in _cl.lines(p):
            if max_lines is not None and lineno > max_lines:
                break
            ln = _cl.Line(p, lineno, tok)
            if tok[0] == "PARAM" and len(tok) >= 3:
                params[tok[1]] = (tok[2], lineno)
            elif tok[0] == "ODOM":
                odom.append(_cl.odom(ln))
            elif tok[0] in scans:
                scans[tok[0]].append(_cl.scan(ln))
            if max_scans is not None and len(scans[_kind(laser, scans)]) >= max_scans:
                break
    except _cl.READ_ERRORS as exc:
        raise FormatError(p, None, f"cannot read: {exc}") from None
    kind = _kind(laser, scans)
    chosen = scans[kind][:max_scans] if max_scans is not None else scans[kind]
    if max_range_m is None:
        max_range_m = _default_max_range(p, kind, chosen, params)
    return CarmenLog(
        scans=_stack(p, chosen, kind, max_range_m),
        odometry=_odometry(odom),
        params={k: v for k, (v, _) in params.items()},
    )


def _kind(laser: str, scans: dict[str, list[_cl.Scan]]) -> str:
    if laser != "auto":
        return laser
    return "ROBOTLASER1" if scans["ROBOTLASER1"] else "FLASER"


def _default_max_range(
    path: Path, kind: str, chosen: list[_cl.Scan], params: dict[str, tuple[str, int]]
) -> float:
    """The first ROBOTLASER1's own max range, else the PARAM, else the SICK default."""
    if kind == "ROBOTLASER1" and chosen and chosen[0].max_range_m is not None:
        return chosen[0].max_range_m
    if "robot_front_laser_max" not in params:
        return DEFAULT_MAX_RANGE_M
    text, lineno = params["robot_front_laser_max"]
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not 0.0 < value <= MAX_RANGE_M:  # a bad value would misjudge every echo: say so
        raise FormatError(
            path,
            lineno,
            f"PARAM robot_front_laser_max must be a range in (0, {MAX_RANGE_M:g}] m, got {text!r}",
        )
    return value


def _stack(path: Path, rows: list[_cl.Scan], kind: str, max_range_m: float) -> LaserScans:
    if not rows:
        return LaserScans(np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 0)),
                          np.zeros(0), max_range_m, kind)  # fmt: skip
    angles = rows[0].angles_rad
    for r in rows:
        if r.angles_rad.shape != angles.shape or not np.allclose(r.angles_rad, angles):
            raise FormatError(
                path, r.lineno, f"{kind} scan has another beam layout than the first scan, "
                f"on line {rows[0].lineno}"
            )  # fmt: skip
    ranges = np.stack([r.ranges_m for r in rows])
    ranges[~(ranges > 0.0) | (ranges >= max_range_m)] = np.nan
    if not np.isfinite(ranges).any():  # nothing to map: an empty result would look like data
        raise FormatError(
            path,
            None,
            f"no valid range in {path.name}: all {ranges.size} ranges of its {len(rows)} "
            f"{kind} scans are <= 0 or >= the maximum range {max_range_m:g} m",
        )
    return LaserScans(
        times_s=np.array([r.time_s for r in rows]),
        poses=np.array([r.pose for r in rows]),
        odom_poses=np.array([r.odom_pose for r in rows]),
        ranges_m=ranges,
        angles_rad=angles.copy(),
        max_range_m=max_range_m,
        message=kind,
    )


def _odometry(rows: list[FloatArray]) -> Odometry:
    a = np.array(rows, dtype=float).reshape(-1, 7)
    return Odometry(times_s=a[:, 6], poses=a[:, 0:3], tv_m_s=a[:, 3], rv_rad_s=a[:, 4])


def scan_points(scans: LaserScans, beams: np.ndarray | None = None) -> FloatArray:
    """World points of every beam of every scan, (4.15)/(5.5): (K, n, 2) [m], NaN no echo.

    Thesis mode (E13): the scan pose plus the range along the beam. ``beams`` selects a
    subset of the beam indices.
    """
    n = scans.angles_rad.shape[0]
    idx = np.arange(n) if beams is None else np.asarray(beams, dtype=np.intp)
    r = scans.ranges_m[:, idx]
    ang = scans.poses[:, 2:3] + scans.angles_rad[idx][None, :]
    return np.stack((scans.poses[:, 0:1] + r * np.cos(ang),
                     scans.poses[:, 1:2] + r * np.sin(ang)), axis=-1)  # fmt: skip


@dataclass(frozen=True, slots=True)
class SonarLike:
    """Laser scans replayed as the 8 front sonars: the beams nearest their headings.

    Attributes
    ----------
    beams : (8,) int, index of the laser beam used for each sonar
    ranges_m : (K, 8) [m], NaN for no echo (beyond the cut or no laser echo)
    points : (K, 8, 2) world points by (4.15)/(5.5) [m], NaN for no echo
    """

    beams: NDArray[np.int64]
    ranges_m: FloatArray
    points: FloatArray


def sonar_like(
    scans: LaserScans,
    *,
    headings_deg: tuple[float, ...] | None = None,
    max_range_m: float = 1.7,
) -> SonarLike:
    """The thesis's sparse sonar setting on real laser data.

    For each sonar heading (default: the P3-DX front ring of
    :data:`mpcteleop.params.P3DX_FRONT_SONARS`, +-90, +-50, +-30, +-10 degrees) take the
    laser beam of nearest angle; ranges beyond ``max_range_m`` (1.7 m, Table 6.1) are no
    echo. Points are the scan pose plus the range along that beam (thesis mode, E13).
    """
    heads = np.radians([u[2] for u in P3DX_FRONT_SONARS] if headings_deg is None
                       else list(headings_deg))  # fmt: skip
    if scans.angles_rad.shape[0] == 0:
        beams = np.zeros(heads.shape[0], np.int64)
        return SonarLike(beams, np.zeros((0, heads.shape[0])), np.zeros((0, heads.shape[0], 2)))
    diff = np.abs(np.angle(np.exp(1j * (scans.angles_rad[None, :] - heads[:, None]))))
    beams = np.argmin(diff, axis=1).astype(np.int64)
    r = scans.ranges_m[:, beams].copy()
    r[~(r <= max_range_m)] = np.nan
    ang = scans.poses[:, 2:3] + scans.angles_rad[beams][None, :]
    pts = np.stack((scans.poses[:, 0:1] + r * np.cos(ang),
                    scans.poses[:, 1:2] + r * np.sin(ang)), axis=-1)  # fmt: skip
    return SonarLike(beams=beams, ranges_m=r, points=pts)
