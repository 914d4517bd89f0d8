"""``mpcteleop lines`` on small synthetic inputs, in subprocesses and in process."""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np

from mpcteleop.cli import main as cli_main
from mpcteleop.cli.lines import add_lines_parser, run_lines

ROOM = np.array([[0, 0, 4, 0], [4, 0, 4, 3], [4, 3, 0, 3], [0, 3, 0, 0]], dtype=float)


def _sweeps(rng: np.random.Generator) -> np.ndarray:
    """Sonar-like sweeps (M, 8, 2) along the walls of ROOM, a few beams without echo."""
    t = np.linspace(0.0, 1.0, 60)
    rows = []
    for x1, y1, x2, y2 in ROOM:
        base = np.column_stack((x1 + t * (x2 - x1), y1 + t * (y2 - y1)))
        rows.append(base + 0.003 * rng.standard_normal(base.shape))
    pts = np.concatenate(rows)  # 240 points, wall after wall
    sweeps = np.full((30, 8, 2), np.nan)
    sweeps.reshape(-1, 2)[:] = pts
    sweeps[::7, 3] = np.nan
    return sweeps


def _run(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "mpcteleop.cli", "lines", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=120, check=False)  # fmt: skip


def test_trace_folder_with_walls(tmp_path: Path, rng: np.random.Generator) -> None:
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    np.savez(run_dir / "trace.npz", sonar_points=_sweeps(rng), walls=ROOM)
    res = _run(str(run_dir), "--out", str(tmp_path / "out"), cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    rows = json.loads((tmp_path / "out" / "segments.json").read_text())
    assert rows and all(set(r) == {"x1", "y1", "x2", "y2"} for r in rows)
    segs = np.array([[r["x1"], r["y1"], r["x2"], r["y2"]] for r in rows])
    assert np.all((segs > -0.05) & (segs < 4.05))  # metres, world frame
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert metrics["precision"] > 0.9 and metrics["recall"] > 0.5
    assert "precision:" in res.stdout and "recall:" in res.stdout
    png = (tmp_path / "out" / "segments.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"


def test_map_and_bad_inputs(tmp_path: Path) -> None:
    m = tmp_path / "room.map"
    data = "\n".join(f"{1000 * x:.0f} 0" for x in np.linspace(0, 4, 101))
    lines = "\n".join(" ".join(f"{1000 * v:.0f}" for v in w) for w in ROOM)
    m.write_text(f"2D-Map\nNumLines: 4\nLINES\n{lines}\nDATA\n{data}\n")
    res = _run(str(m), "--out", "o", "--no-plot", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    metrics = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert metrics["segments"] >= 1 and metrics["precision"] == 1.0
    assert not (tmp_path / "o" / "segments.png").exists()
    bad = tmp_path / "broken.map"
    bad.write_text("2D-Map\nLINES\n1 2 3\n")
    res = _run(str(bad), "--out", "o2", cwd=tmp_path)
    assert res.returncode == 2 and f"{bad}:3" in res.stderr
    res = _run(str(tmp_path / "nothing.log"), cwd=tmp_path)
    assert res.returncode == 2 and "nothing.log" in res.stderr


def test_carmen_log_in_process(tmp_path: Path) -> None:
    lines = []
    ang = np.radians(np.arange(-90.0, 90.5, 1.0))
    for k in range(20):  # a robot driving along x, a wall at y = 1
        x = 0.05 * k
        with np.errstate(divide="ignore"):
            r = np.where(np.sin(ang) > 0.2, 1.0 / np.sin(ang), 81.91)
        r = np.minimum(r, 81.91)
        rs = " ".join(f"{v:.4f}" for v in r)
        lines.append(f"FLASER 181 {rs} {x} 0 0 {x} 0 0 {k} h {k}")
    f = tmp_path / "wall.log"
    f.write_text("\n".join(lines) + "\n")
    for extra in ([], ["--sonar-like"]):
        out = ["--out", str(tmp_path / "c"), "--force"]  # replaces the previous extraction
        assert cli_main(["lines", str(f), *out, "--no-plot", *extra]) == 0
        segs = json.loads((tmp_path / "c" / "segments.json").read_text())
        assert segs
        assert all(math.isclose(s["y1"], 1.0, abs_tol=0.01) for s in segs)
    assert cli_main(["lines", str(f), *out, "--max-scans", "3", "--no-plot"]) == 0
    assert json.loads((tmp_path / "c" / "metrics.json").read_text())["frames"] == 3


def test_registers_on_a_subparsers_object() -> None:
    parser = argparse.ArgumentParser(prog="mpcteleop")
    add_lines_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["lines", "x.map", "--sonar-like", "--max-scans", "5"])
    assert args.func is run_lines and args.sonar_like and args.max_scans == 5
    assert args.file == Path("x.map") and args.out == Path("lines_out")


def test_explaining_extractor_on_a_trace_says_what_it_shows(
    tmp_path: Path, rng: np.random.Generator
) -> None:
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    np.savez(run_dir / "trace.npz", sonar_points=_sweeps(rng), walls=ROOM)
    out = tmp_path / "out"
    args = ["lines", str(run_dir), "--out", str(out), "--extractor", "explaining"]
    assert cli_main(args) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["extractor"] == "explaining"
    assert "placement" in metrics and metrics["near_duplicates"] == 0.0
    assert metrics["precision_length"] > 0.95 and metrics["recall"] > 0.8
    assert (out / "segments.png").read_bytes()[:4] == b"\x89PNG"


def _wall_log(path: Path, scans: int = 20) -> Path:
    """A CARMEN log of a robot driving along x past the wall y = 1 (1 degree beams)."""
    ang = np.radians(np.arange(-90.0, 90.5, 1.0))
    with np.errstate(divide="ignore"):
        r = np.minimum(np.where(np.sin(ang) > 0.2, 1.0 / np.sin(ang), 81.91), 81.91)
    rs = " ".join(f"{v:.4f}" for v in r)
    rows = [f"FLASER 181 {rs} {0.05 * k} 0 0 {0.05 * k} 0 0 {k} h {k}" for k in range(scans)]
    path.write_text("\n".join(rows) + "\n")
    return path


def test_lines_without_an_option_uses_the_explaining_extractor(tmp_path: Path) -> None:
    """The command's own default is the explaining extractor (one segment for one wall,
    whatever the loop's [mapper] extractor); --extractor thesis gives Table 5.3's stack."""
    f = _wall_log(tmp_path / "wall.log")
    for extra, name in (([], "explaining"), (["--extractor", "thesis"], "thesis")):
        out = tmp_path / name
        assert cli_main(["lines", str(f), "--out", str(out), "--no-plot", *extra]) == 0
        metrics = json.loads((out / "metrics.json").read_text())
        assert metrics["extractor"] == name
    no_option = json.loads((tmp_path / "explaining" / "metrics.json").read_text())
    assert no_option["segments"] == 1 and "points_explained" in no_option
    assert "points_voted" in json.loads((tmp_path / "thesis" / "metrics.json").read_text())


def test_the_old_extractor_name_is_refused_naming_the_new_one(tmp_path: Path) -> None:
    f = _wall_log(tmp_path / "wall.log", scans=3)
    res = _run(str(f), "--extractor", "default", "--out", "o", cwd=tmp_path)
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert "--extractor" in res.stderr and "'default' was renamed 'explaining'" in res.stderr
    for name, text in (("p.toml", '[mapper]\nextractor = "default"\n'),
                       ("p.yaml", "mapper:\n  extractor: default\n")):  # fmt: skip
        (tmp_path / name).write_text(text)
        res = _run(str(f), "--params", name, "--out", "o", cwd=tmp_path)
        assert res.returncode == 2 and "Traceback" not in res.stderr
        assert name in res.stderr and "mapper.extractor" in res.stderr
        assert "'default' was renamed 'explaining'" in res.stderr
    assert not (tmp_path / "o").exists()


def test_no_near_copies_on_a_real_log(tmp_path: Path, shared_data: Path) -> None:
    """On freiburg-079 (4791 scans of a building, 1.7 million points) the command's default
    keeps near-duplicates (within 3 degrees and 5 cm, overlapping) under 5 % and explains
    at least 90 % of each sampled scan's points by the segments found before it: collinear
    pieces of one wall are merged, not stacked (without merges, 6 % are near-copies)."""
    log = shared_data / "carmen" / "freiburg-079-corrected.log.gz"
    out = tmp_path / "f"
    assert cli_main(["lines", str(log), "--out", str(out), "--no-plot"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["extractor"] == "explaining" and metrics["segments"] > 100
    assert metrics["near_duplicates"] <= 0.05
    assert metrics["consistency_online"] >= 0.9
