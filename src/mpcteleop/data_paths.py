"""Where the shared data lives: real maps, logs and robot files beside the repository.

``MPCTELEOP_SHARED_DATA`` when set, else ``../shared/data`` beside the repository checkout.
The package never needs it; the sweeps' default maps, the tests and the benchmarks read it.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["shared_data_dir"]

_REPO = Path(__file__).resolve().parents[2]  # src/mpcteleop/data_paths.py -> the checkout


def shared_data_dir() -> Path:
    """The shared data folder (it may not exist: callers check)."""
    env = os.environ.get("MPCTELEOP_SHARED_DATA")
    return Path(env) if env else _REPO.parent / "shared" / "data"
