"""CARMEN log reader: FLASER, ROBOTLASER1 and ODOM, plain and gzip; sonar-like replay."""

from __future__ import annotations

import gzip
import math
from pathlib import Path

import numpy as np
import pytest

from mpcteleop.errors import FormatError
from mpcteleop.io.carmen import flaser_angles, read_log, scan_points, sonar_like


def _flaser(ranges: list[float], pose: tuple[float, float, float], t: float) -> str:
    r = " ".join(f"{v:g}" for v in ranges)
    x, y, th = pose
    return f"FLASER {len(ranges)} {r} {x} {y} {th} {x} {y} {th} {t} host {t}"


def _log(tmp_path: Path, lines: list[str], gz: bool, name: str = "a.log") -> Path:
    text = "\n".join(["# CARMEN Logfile", "PARAM robot_front_laser_max 10.0 0 host 0", *lines])
    f = tmp_path / name
    if gz:
        with gzip.open(f, "wt") as fh:  # the name says .log: the magic bytes must decide
            fh.write(text + "\n")
    else:
        f.write_text(text + "\n")
    return f


@pytest.mark.parametrize("gz", [False, True])
def test_flaser_and_odom(tmp_path: Path, gz: bool) -> None:
    n = 181
    ranges = [2.0] * n
    ranges[0] = 10.0  # at the maximum range: no echo
    ranges[90] = 1.0
    lines = [
        "ODOM 1 2 0.5 0.3 0.1 0 12.5 host 12.5",
        _flaser(ranges, (1.0, 2.0, math.pi / 2), 13.0),
        "NEFF 10",
        "SYNC tag",
        _flaser([3.0] * n, (0.0, 0.0, 0.0), 14.0),
    ]
    log = read_log(_log(tmp_path, lines, gz))
    s = log.scans
    assert s.message == "FLASER" and len(s) == 2 and s.max_range_m == 10.0
    np.testing.assert_allclose(s.times_s, [13.0, 14.0])
    np.testing.assert_allclose(s.angles_rad, np.radians(np.arange(-90.0, 90.5, 1.0)))
    assert np.isnan(s.ranges_m[0, 0]) and s.ranges_m[0, 1] == 2.0
    pts = scan_points(s)
    np.testing.assert_allclose(pts[0, 90], [1.0, 3.0], atol=1e-12)  # ahead, robot facing +y
    np.testing.assert_allclose(pts[0, 180], [-1.0, 2.0], atol=1e-12)  # left beam at +90 deg
    np.testing.assert_allclose(log.odometry.poses, [[1, 2, 0.5]])
    np.testing.assert_allclose(log.odometry.tv_m_s, [0.3])


def test_sonar_like_takes_nearest_beams_and_cuts(tmp_path: Path) -> None:
    n = 361
    ranges = list(np.linspace(0.5, 3.0, n))
    log = read_log(_log(tmp_path, [_flaser(ranges, (0.5, -1.0, 0.3), 1.0)], gz=False))
    sl = sonar_like(log.scans)
    heads = np.array([90, 50, 30, 10, -10, -30, -50, -90], float)
    np.testing.assert_allclose(np.degrees(log.scans.angles_rad[sl.beams]), heads)
    r = log.scans.ranges_m[0, sl.beams]
    np.testing.assert_allclose(r, np.array(ranges)[sl.beams], atol=1e-5)  # %g in the log
    np.testing.assert_array_equal(np.isnan(sl.ranges_m[0]), r > 1.7)
    ok = r <= 1.7
    ang = 0.3 + np.radians(heads[ok])
    expected = np.column_stack((0.5 + r[ok] * np.cos(ang), -1.0 + r[ok] * np.sin(ang)))
    np.testing.assert_allclose(sl.points[0, ok], expected)
    assert np.isnan(sl.points[0, ~ok]).all()


def test_robotlaser1(tmp_path: Path) -> None:
    n = 5
    ranges = "1 2 3 40 5"
    line = (f"ROBOTLASER1 0 -1.0 2.0 0.5 30.0 0.01 0 {n} {ranges} 2 7 8 "
            "1.0 2.0 0.1 0.9 2.0 0.1 0.2 0.0 0.5 0.4 0.0 99.5 host 99.6")  # fmt: skip
    log = read_log(_log(tmp_path, [line, _flaser([1.0] * 181, (0, 0, 0), 1.0)], gz=True))
    s = log.scans
    assert s.message == "ROBOTLASER1" and len(s) == 1 and s.max_range_m == 30.0
    np.testing.assert_allclose(s.angles_rad, -1.0 + 0.5 * np.arange(n))
    np.testing.assert_allclose(s.poses, [[1.0, 2.0, 0.1]])
    np.testing.assert_allclose(s.odom_poses, [[0.9, 2.0, 0.1]])
    assert s.times_s[0] == 99.5 and np.isnan(s.ranges_m[0, 3])
    assert len(read_log(_log(tmp_path, [line], False, "b.log"), laser="FLASER").scans) == 0


@pytest.mark.parametrize(
    ("bad", "match"),
    [
        ("FLASER 3 1 2", "expected 14 fields"),
        ("FLASER x 1 2", "integer"),
        ("FLASER 2 1 a 0 0 0 0 0 0 5 h 5", "non-numeric"),
        ("ODOM 1 2 3", "expected 10 fields"),
        ("ROBOTLASER1 0 -1 2 0.5 30 0.01 0 2 1 1 5 1", "expected 31 fields"),
        ("ROBOTLASER1 0 -1 2 0.5 30 0.01 0 9 1 1", "at least"),
    ],
)
def test_malformed_known_lines_name_file_and_line(tmp_path: Path, bad: str, match: str) -> None:
    f = _log(tmp_path, ["ODOM 0 0 0 0 0 0 1 h 1", "UNKNOWN 1 2 three", bad], gz=False)
    with pytest.raises(FormatError, match=match) as err:
        read_log(f)
    assert err.value.line == 5 and str(f) in str(err.value)


def test_flaser_angle_conventions() -> None:
    for n, step in ((180, 1.0), (181, 1.0), (360, 0.5), (361, 0.5)):
        a = np.degrees(flaser_angles(n))
        assert a[0] == -90.0 and np.allclose(np.diff(a), step)
    np.testing.assert_allclose(np.degrees(flaser_angles(11))[[0, -1]], [-90.0, 90.0])


def test_freiburg_079_head(shared_data: Path) -> None:
    f = shared_data / "carmen" / "freiburg-079-corrected.log.gz"
    log = read_log(f, max_lines=400)
    s = log.scans
    assert s.message == "FLASER" and len(s) > 50
    assert s.ranges_m.shape == (len(s), 360) and s.max_range_m == pytest.approx(80.99)
    assert np.all(np.diff(s.times_s) > 0)
    finite = s.ranges_m[np.isfinite(s.ranges_m)]
    assert finite.min() > 0.0 and finite.max() < 80.99
    # Consecutive scans of a slowly moving robot see the same walls: median point shift small.
    p = scan_points(s)
    d = np.linalg.norm(p[1:] - p[:-1], axis=-1)
    assert np.nanmedian(d) < 0.1
    sl = sonar_like(s)
    assert sl.points.shape == (len(s), 8, 2)
    assert np.nanmax(sl.ranges_m) <= 1.7
