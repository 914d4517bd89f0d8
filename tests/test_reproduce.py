"""`mpcteleop reproduce --quick`: the issue's acceptance check, in a subprocess."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

from mpcteleop.report.reproduce import EXPERIMENTS


@pytest.fixture(scope="module")
def quick_report(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("reproduce")
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "mpcteleop.cli",
            "reproduce",
            "--quick",
            "--out",
            str(out),
            "--quiet",
        ],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert proc.returncode == 0, proc.stderr
    return out


def test_assistance_avoids_what_plain_teleoperation_hits(quick_report: Path) -> None:
    for exp in EXPERIMENTS:
        folders = [p for p in (quick_report / exp.scenario).iterdir() if p.is_dir()]
        metrics = {p.name: json.loads((p / "metrics.json").read_text()) for p in folders}
        assert metrics["none"]["collisions"] >= 1, exp.scenario
        assisted = [m for name, m in metrics.items() if name != "none"]
        assert len(assisted) == 1 and assisted[0]["collisions"] == 0, exp.scenario


def test_figures_exist_and_report_numbers_match_metrics(quick_report: Path) -> None:
    report = (quick_report / "report.md").read_text()
    assert (quick_report / "report.html").stat().st_size > 1000
    for image in re.findall(r"!\[[^\]]*\]\(([^)]+)\)", report):
        assert (quick_report / image).stat().st_size > 10_000, image
    for exp in EXPERIMENTS:
        none = json.loads((quick_report / exp.scenario / "none" / "metrics.json").read_text())
        section = report.split(f"## {exp.scenario}:")[1].split("\n## ")[0]
        row = next(line for line in section.splitlines() if line.startswith("| collisions"))
        assert row.rstrip().endswith(f"| {none['collisions']} |")
        row = next(line for line in section.splitlines() if line.startswith("| minimum clearance"))
        assert f"{none['min_clearance_m']:.3f}" in row
