"""Reader of CARMEN log files (plain or gzip), and laser scans turned into world points.

One message per line, ``NAME fields... ipc_timestamp ipc_hostname logger_timestamp``:

* ``FLASER n r_1 .. r_n x y theta odom_x odom_y odom_theta ...`` (old front-laser format);
  ``x y theta`` is the (in ``*-corrected`` logs, SLAM-corrected) pose of the scan;
* ``ROBOTLASER1 laser_type start_angle fov angular_resolution max_range accuracy
  remission_mode n r_1 .. r_n n_rem rem_1 .. rem_nrem laser_x laser_y laser_theta robot_x
  robot_y robot_theta tv rv forward_safety_dist side_safety_dist turn_axis ...``;
* ``ODOM x y theta tv rv accel ...``.

Other messages (PARAM, SYNC, NEFF, RAWLASER...) and ``#`` comments are skipped; a
malformed line of these three types raises :class:`~mpcteleop.errors.FormatError` with its
line number. FLASER carries no beam geometry: it is CARMEN's SICK convention, the first beam
at -90 degrees and 1 degree apart for 180 or 181 beams, 0.5 for 360 or 361, 0.25 for 400 or
401 (from -50 degrees for those), else pi / (n - 1) from -90 degrees. A range at or beyond
the maximum range (ROBOTLASER1's field, else the ``robot_front_laser_max`` PARAM, else 81 m
as the SICK LMS reports no echo as 81.91 m) is no echo, as is a range <= 0.
"""

from __future__ import annotations

import gzip
import math
import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from ..errors import FormatError
from ..geometry import FloatArray
from ..params import P3DX_FRONT_SONARS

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


def flaser_angles(n: int) -> FloatArray:
    """Beam angles (n,) [rad] of an n-beam FLASER scan, CARMEN's SICK convention."""
    if n in (180, 181):
        start, step = -math.pi / 2, math.radians(1.0)
    elif n in (360, 361):
        start, step = -math.pi / 2, math.radians(0.5)
    elif n in (400, 401):
        start, step = -math.radians(50.0), math.radians(0.25)
    else:
        start, step = -math.pi / 2, math.pi / max(n - 1, 1)
    return start + step * np.arange(n)


def _lines(path: Path) -> Iterator[str]:
    with path.open("rb") as raw:
        gz = raw.read(2) == b"\x1f\x8b"
    if gz:
        with gzip.open(path, "rt", encoding="utf-8", errors="replace") as fh:
            yield from fh
    else:
        with path.open("r", encoding="utf-8", errors="replace") as fh:
            yield from fh


class _Line:
    """Numeric access to the tokens of one line, failing with the file and line number."""

    def __init__(self, path: Path, lineno: int, tok: list[str]) -> None:
        self.path, self.lineno, self.tok = path, lineno, tok

    def fail(self, msg: str) -> FormatError:
        return FormatError(self.path, self.lineno, f"{self.tok[0]}: {msg}")

    def need(self, n: int) -> None:
        if len(self.tok) < n:
            raise self.fail(f"expected at least {n} fields, got {len(self.tok)}")

    def floats(self, a: int, b: int) -> list[float]:
        self.need(b)
        try:
            return [float(t) for t in self.tok[a:b]]
        except ValueError:
            raise self.fail(f"non-numeric value among fields {a}..{b - 1}") from None

    def int_at(self, i: int) -> int:
        self.need(i + 1)
        try:
            v = int(self.tok[i])
        except ValueError:
            raise self.fail(f"field {i} must be an integer, got {self.tok[i]!r}") from None
        if v < 0:
            raise self.fail(f"field {i} must be >= 0, got {v}")
        return v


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
    """
    p = Path(path)
    if not p.is_file():
        raise FormatError(p, None, "no such file")
    rows: dict[str, list[tuple[float, list[float], list[float], FloatArray, FloatArray]]] = {
        "FLASER": [],
        "ROBOTLASER1": [],
    }
    odom: list[list[float]] = []
    params: dict[str, str] = {}
    robotlaser_max: float | None = None
    try:
        for lineno, text in enumerate(_lines(p), start=1):
            if max_lines is not None and lineno > max_lines:
                break
            tok = text.split()
            if not tok or tok[0].startswith("#"):
                continue
            ln = _Line(p, lineno, tok)
            if tok[0] == "PARAM" and len(tok) >= 3:
                params[tok[1]] = tok[2]
            elif tok[0] == "ODOM":
                odom.append(ln.floats(1, 8))  # x y theta tv rv accel timestamp
            elif tok[0] == "FLASER":
                n = ln.int_at(1)
                v = ln.floats(2, 2 + n + 7)
                angles = flaser_angles(n)
                rows["FLASER"].append((v[n + 6], v[n : n + 3], v[n + 3 : n + 6],
                                       np.array(v[:n]), angles))  # fmt: skip
            elif tok[0] == "ROBOTLASER1":
                head = ln.floats(2, 8)  # start fov res max_range accuracy remission_mode
                n = ln.int_at(8)
                ranges = ln.floats(9, 9 + n)
                nrem = ln.int_at(9 + n)
                tail = ln.floats(10 + n + nrem, 10 + n + nrem + 12)
                angles = head[0] + head[2] * np.arange(n)
                rng = np.array(ranges)
                rng[rng >= head[3]] = np.nan  # this message states its own max range
                robotlaser_max = head[3] if robotlaser_max is None else robotlaser_max
                rows["ROBOTLASER1"].append((tail[11], tail[0:3], tail[3:6], rng, angles))
            kind = "ROBOTLASER1" if laser == "auto" and rows["ROBOTLASER1"] else laser
            kind = "FLASER" if kind == "auto" else kind
            if max_scans is not None and len(rows[kind]) >= max_scans:
                break
    except (OSError, EOFError, gzip.BadGzipFile) as exc:
        raise FormatError(p, None, f"cannot read: {exc}") from None
    kind = laser if laser != "auto" else ("ROBOTLASER1" if rows["ROBOTLASER1"] else "FLASER")
    chosen = rows[kind][:max_scans] if max_scans is not None else rows[kind]
    if max_range_m is None and kind == "ROBOTLASER1" and robotlaser_max is not None:
        max_range_m = robotlaser_max
    if max_range_m is None:
        try:
            max_range_m = float(params.get("robot_front_laser_max", DEFAULT_MAX_RANGE_M))
        except ValueError:
            max_range_m = DEFAULT_MAX_RANGE_M
    return CarmenLog(scans=_stack(p, chosen, kind, max_range_m), odometry=_odometry(odom),
                     params=params)  # fmt: skip


def _stack(
    path: Path,
    rows: list[tuple[float, list[float], list[float], FloatArray, FloatArray]],
    kind: str,
    max_range_m: float,
) -> LaserScans:
    if not rows:
        return LaserScans(np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 0)),
                          np.zeros(0), max_range_m, kind)  # fmt: skip
    angles = rows[0][4]
    for i, r in enumerate(rows):
        if r[4].shape != angles.shape or not np.allclose(r[4], angles):
            raise FormatError(path, None, f"{kind} scan {i} has another beam layout than scan 0")
    ranges = np.stack([r[3] for r in rows])
    ranges[~(ranges > 0.0) | (ranges >= max_range_m)] = np.nan
    return LaserScans(
        times_s=np.array([r[0] for r in rows]),
        poses=np.array([r[1] for r in rows]),
        odom_poses=np.array([r[2] for r in rows]),
        ranges_m=ranges,
        angles_rad=angles.copy(),
        max_range_m=max_range_m,
        message=kind,
    )


def _odometry(rows: list[list[float]]) -> Odometry:
    a = np.array(rows, dtype=float).reshape(-1, 7)
    return Odometry(times_s=a[:, 6], poses=a[:, 0:3], tv_m_s=a[:, 3], rv_rad_s=a[:, 4])


def scan_points(scans: LaserScans, beams: FloatArray | None = None) -> FloatArray:
    """World points of every beam of every scan, (4.15)/(5.5): (K, n, 2) [m], NaN no echo.

    Thesis mode (E13): the scan pose plus the range along the beam. ``beams`` selects a
    subset of the beam indices.
    """
    idx = np.arange(scans.angles_rad.shape[0]) if beams is None else np.asarray(beams)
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
