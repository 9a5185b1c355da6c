"""Shared fixtures. Tests run headless, offline and quiet."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("DREAM2REAL_QUIET", "1")
os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")

REAL_TABLETOP = Path(__file__).resolve().parents[2] / "shared" / "data" / "real-tabletop"


@pytest.fixture(scope="session")
def real_tabletop_dir() -> Path:
    """The shared real RGB-D frames (never copied into the repo); skip when absent."""
    d = Path(os.environ.get("DREAM2REAL_REAL_TABLETOP", REAL_TABLETOP))
    if not (d / "camera_params.json").is_file():
        pytest.skip(f"real tabletop data not found at {d}")
    return d
