"""Shared test fixtures; ``shared_data`` skips cleanly where ../shared/data is absent."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("LIVEDANCE_SHARED", ROOT.parent / "shared" / "data"))


@pytest.fixture(scope="session")
def shared_data() -> Path:
    if not (SHARED / "README.md").exists():
        pytest.skip(f"shared data not found at {SHARED} (set LIVEDANCE_SHARED to its path)")
    return SHARED
