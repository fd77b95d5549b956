"""Shared pytest fixtures."""

from __future__ import annotations

from pathlib import Path

import pytest

#: The real test files live beside the repository, never inside it (``docs/design.md``).
SHARED_DATA = Path(__file__).resolve().parent.parent.parent / "shared" / "data"


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """``../shared/data`` relative to the repo root; skips when that folder is absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f"real test data not found at {SHARED_DATA} (a fresh clone does not have it)")
    return SHARED_DATA
