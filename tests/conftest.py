"""Shared test fixtures.

Real data lives beside the project in ``../shared/data`` (or where MPCTELEOP_SHARED_DATA
points); tests that need it skip cleanly when it is absent, so a fresh clone still passes.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mpcteleop.data_paths import shared_data_dir

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def shared_data() -> Path:
    """The folder of real maps, logs and robot files; skips the test when it is absent."""
    path = shared_data_dir()
    if not path.is_dir():
        pytest.skip(f"shared data not found at {path}")
    return path


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture(scope="session")
def corridor_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 5 s assisted run (mpc-lines, default preset) in the corridor, saved as a run folder:
    the walls are in sonar range from the start and the box is reached, so segments,
    constraints and felt forces (about 1 N at most) are all non-trivial."""
    from mpcteleop.config import preset
    from mpcteleop.sim.session import RunSpec, simulate

    spec = RunSpec(scenario="corridor", assist="mpc-lines", duration_s=5.0, seed=3)
    trace = simulate(spec, preset("default"))
    return trace.save(tmp_path_factory.mktemp("corridor") / "run")
