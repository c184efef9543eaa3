"""Shared fixtures. ``shared_data`` is the one way tests reach ../shared/data."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """The third-party hand/object data folder (GRASPDB_SHARED_DATA or ../shared/data).

    Missing data skips the test on a developer machine but fails it in CI (CI=true).
    """
    root = Path(os.environ.get("GRASPDB_SHARED_DATA", REPO.parent / "shared" / "data"))
    if not (root / "hands").is_dir():
        message = f"shared data folder not found at {root} (set GRASPDB_SHARED_DATA)"
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(message)
        pytest.skip(message)
    return root
