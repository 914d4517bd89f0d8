"""ROS conventions of an exported bag, read back with the mcap library's own reader and
ROS 2 decoder (not the project's reader): stamps from a fixed epoch origin of the seed,
the ``map`` frame and the walls as an OccupancyGrid, the sonar as PointCloud2 too."""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

pytest.importorskip("rosbags")
pytest.importorskip("mcap_ros2")

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from mpcteleop.cli import main
from mpcteleop.ros.occupancy import rasterise_walls
from mpcteleop.ros.trace_export import export_trace
from mpcteleop.sim.trace import Trace

EPOCH_2024_S = 1_704_067_200  # 2024-01-01T00:00:00Z, by datetime arithmetic: 54 years


def _mcap(bag: Path) -> tuple[dict[str, list[tuple[int, Any]]], dict[str, dict[str, str]]]:
    """Every message by topic, (log time [ns], decoded), and each channel's metadata."""
    (file,) = bag.glob("*.mcap")
    msgs: dict[str, list[tuple[int, Any]]] = defaultdict(list)
    meta: dict[str, dict[str, str]] = {}
    with file.open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _, channel, message, msg in reader.iter_decoded_messages(log_time_order=False):
            msgs[channel.topic].append((message.log_time, msg))
            meta[channel.topic] = dict(channel.metadata)
    return msgs, meta


def _stamp(msg: Any) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


@pytest.fixture(scope="module")
def trace(corridor_run: Path) -> Trace:
    return Trace.load(corridor_run)


@pytest.fixture(scope="module")
def epoch_bag(trace: Trace, tmp_path_factory: pytest.TempPathFactory) -> Path:
    bag = tmp_path_factory.mktemp("epoch") / "bag"
    export_trace(trace, bag, stamp_origin="epoch")
    return bag


@pytest.fixture(scope="module")
def read(epoch_bag: Path) -> tuple[dict[str, list[tuple[int, Any]]], dict[str, dict[str, str]]]:
    return _mcap(epoch_bag)


def test_epoch_stamps_start_at_the_seeds_date_and_increase(
    trace: Trace, epoch_bag: Path, read
) -> None:
    msgs, _ = read
    seed = trace.manifest["seed"]
    assert seed == 3
    origin = (EPOCH_2024_S + seed) * 1_000_000_000
    t0 = round(float(trace["t"][0]) * 1e9)
    first = min(ns for rows in msgs.values() for ns, _ in rows)
    assert first == origin + t0
    for topic, rows in msgs.items():
        log = np.array([ns for ns, _ in rows], dtype=np.int64)
        assert np.all(np.diff(log) >= 0), topic
        if hasattr(rows[0][1], "header"):  # header stamp = bag time, both shifted
            assert [_stamp(m) for _, m in rows] == log.tolist(), topic
    # Each message sits at origin + its tick's time: the trace's time, read back exactly.
    pose = np.array([ns for ns, _ in msgs["/RosAria/pose"]], dtype=np.int64)
    assert np.all(np.diff(pose) > 0)
    ticks = (pose - origin) / 1e9 / trace.dt_s
    np.testing.assert_allclose(ticks, np.rint(ticks), atol=1e-6)
    force = np.array([ns for ns, _ in msgs["/haptic/operator_wrench"]], dtype=np.int64)
    np.testing.assert_allclose((force - origin) * 1e-9, trace["t"], atol=1e-12)
    meta = yaml.safe_load((epoch_bag / "metadata.yaml").read_text())
    manifest = json.loads(meta["rosbag2_bagfile_information"]["custom_data"]["mpcteleop.manifest"])
    assert manifest["stamp_origin"] == "epoch" and manifest["stamp_origin_ns"] == origin
    assert manifest["stamp_origin_utc"] == "2024-01-01T00:00:03Z"


def test_epoch_bag_is_the_same_bytes_twice(trace: Trace, epoch_bag: Path, tmp_path: Path) -> None:
    again = tmp_path / "bag"  # the same name: rosbag2 records its storage file's name
    export_trace(trace, again, stamp_origin="epoch")
    for name in ("bag.mcap", "metadata.yaml"):
        assert (again / name).read_bytes() == (epoch_bag / name).read_bytes(), name


def test_map_frame_and_occupancy_grid_of_the_walls(trace: Trace, read) -> None:
    msgs, meta = read
    static = msgs["/tf_static"][0][1].transforms
    to_odom = [t for t in static if t.child_frame_id == "odom"]
    assert len(to_odom) == 1 and to_odom[0].header.frame_id == "map"
    tr, rot = to_odom[0].transform.translation, to_odom[0].transform.rotation
    assert (tr.x, tr.y, tr.z, rot.x, rot.y, rot.z, rot.w) == (0, 0, 0, 0, 0, 0, 1)

    (stamp, grid), *more = msgs["/map"]
    assert not more and stamp == min(ns for ns, _ in msgs["/RosAria/pose"])  # once, at the start
    qos = yaml.safe_load(meta["/map"]["offered_qos_profiles"])
    assert qos[0]["durability"] == "transient_local" and qos[0]["depth"] == 1  # latched
    assert grid.header.frame_id == "map"
    info = grid.info
    assert info.resolution == pytest.approx(0.05)
    cells = np.asarray(grid.data, dtype=np.int8).reshape(info.height, info.width)  # row = y
    assert set(np.unique(cells).tolist()) == {0, 100}
    ox, oy = info.origin.position.x, info.origin.position.y
    r = float(info.resolution)

    def cell(x: float, y: float) -> tuple[int, int]:  # (row, column) as a ROS reader finds it
        return int(np.floor((y - oy) / r)), int(np.floor((x - ox) / r))

    walls = trace["walls"]
    x1, y1, x2, y2 = walls[0]
    assert y1 == y2 == -0.7 and (x1, x2) == (0.0, 9.0)  # the corridor's lower wall
    row, c1 = cell(x1, y1)
    _, c2 = cell(x2, y2)
    assert np.all(cells[row, c1 : c2 + 1] == 100)
    assert cells[row, c1 - 1] == 0 and cells[row, c2 + 1] == 0  # nothing past its ends
    assert np.all(cells[row - 1, :] == 0) and np.all(cells[row + 1, :] == 0)  # one cell thick
    # Every occupied cell is crossed by some wall: its centre is within half a diagonal.
    jj, ii = np.nonzero(cells == 100)
    centres = np.column_stack((ox + (ii + 0.5) * r, oy + (jj + 0.5) * r))
    assert _distance_to_walls(centres, walls).max() <= r * np.sqrt(0.5) + 1e-9
    # The walls' cells and none else: as many as the walls' distinct cells.
    samples = np.vstack([_along(w, 2000) for w in walls])
    hit = {cell(x, y) for x, y in samples}
    assert len(hit) == len(jj) and all(cells[j, i] == 100 for j, i in hit)


def _along(wall: np.ndarray, n: int) -> np.ndarray:
    t = np.linspace(0.0, 1.0, n)[:, None]
    return wall[:2] + t * (wall[2:] - wall[:2])


def _distance_to_walls(p: np.ndarray, walls: np.ndarray) -> np.ndarray:
    a, b = walls[:, None, :2], walls[:, None, 2:]
    d = b - a
    t = np.clip(np.sum((p - a) * d, axis=2) / np.maximum(np.sum(d * d, axis=2), 1e-300), 0, 1)
    dist: np.ndarray = np.linalg.norm(p - (a + t[..., None] * d), axis=2).min(axis=0)
    return dist


def test_a_slanted_wall_marks_exactly_the_cells_it_passes() -> None:
    # Rasterised alone: dense samples of the wall find every occupied cell and only those.
    wall = np.array([[0.013, -0.31, 1.737, 0.822]])
    grid = rasterise_walls(wall, 0.05, 0.2)
    ox, oy = grid.origin_xy_m
    pts = _along(wall[0], 200_000)
    hit = set(
        zip(
            np.floor((pts[:, 1] - oy) / 0.05).astype(int).tolist(),
            np.floor((pts[:, 0] - ox) / 0.05).astype(int).tolist(),
            strict=True,
        )
    )
    occupied = set(zip(*(v.tolist() for v in np.nonzero(grid.cells == 100)), strict=True))
    assert occupied == hit
    # A crossing of a grid line enters a new cell: about (|dx| + |dy|) / r cells, where a
    # line drawn one cell per column (Bresenham) would have only |dx| / r.
    assert len(hit) >= ((1.737 - 0.013) + (0.822 + 0.31)) / 0.05


def test_pointcloud2_holds_the_pointclouds_points(trace: Trace, read) -> None:
    msgs, _ = read
    clouds, clouds2 = msgs["/RosAria/sonar"], msgs["/RosAria/sonar_pointcloud2"]
    assert len(clouds2) == len(clouds) == len(trace["sonar_t"])
    saw_nan = False
    for (ns, cloud), (ns2, cloud2) in zip(clouds, clouds2, strict=True):
        assert ns2 == ns and _stamp(cloud2) == _stamp(cloud)
        assert cloud2.header.frame_id == cloud.header.frame_id == "base_link"
        fields = {f.name: (f.offset, f.datatype, f.count) for f in cloud2.fields}
        assert fields == {"x": (0, 7, 1), "y": (4, 7, 1), "z": (8, 7, 1)}  # FLOAT32
        assert cloud2.point_step == 12 and cloud2.height == 1 and not cloud2.is_bigendian
        assert cloud2.row_step == 12 * cloud2.width
        xyz = np.frombuffer(bytes(cloud2.data), dtype="<f4").reshape(-1, 3)
        want = np.array([(p.x, p.y, p.z) for p in cloud.points], dtype=np.float32)
        np.testing.assert_array_equal(xyz, want)  # NaN where the PointCloud has NaN
        has_nan = bool(np.isnan(want).any())
        assert cloud2.is_dense == (not has_nan)
        saw_nan |= has_nan
    assert saw_nan  # some transducer had no echo: the NaN rows were compared


def test_cli_stamp_origin(corridor_run: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "zero"
    assert main(["export", str(corridor_run), str(out), "--stamp-origin", "zero"]) == 0
    assert "stamps from zero" in capsys.readouterr().out
    msgs, _ = _mcap(out)
    assert min(ns for ns, _ in msgs["/RosAria/pose"]) == 0
    code = main(["simulate", "--scenario", "wall", "--duration", "0.1", "--stamp-origin",
                 "zero", "--out", str(tmp_path / "run"), "--quiet"])  # fmt: skip
    assert code == 2 and "--stamp-origin zero" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()
