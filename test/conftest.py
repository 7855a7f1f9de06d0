"""Shared fixtures: the real data in ``../shared`` and ROS environments on loopback."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
SHARED_DIR = REPO_ROOT.parent / "shared"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """``../shared/data``: real recordings nobody on the team wrote.

    On a user's machine it may be absent and the tests that need it skip; in CI
    (``CI`` set) it is always beside the clone, so its absence is a failure.
    """
    data = SHARED_DIR / "data"
    if not data.is_dir():
        if os.environ.get("CI"):
            pytest.fail(f"{data} is missing; CI must have ../shared beside the clone")
        pytest.skip(f"real data not available: {data} does not exist")
    return data
