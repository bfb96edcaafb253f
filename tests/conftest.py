"""Shared fixtures: where the real datasets are, and a skip marker for tests that need them."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("IONET_DATA", ROOT.parent / "shared" / "datasets"))

requires_data = pytest.mark.skipif(
    not DATA.is_dir(), reason=f"real datasets not found at {DATA} (../shared absent)"
)


@pytest.fixture(scope="session")
def data_root() -> Path:
    if not DATA.is_dir():
        pytest.skip(f"real datasets not found at {DATA} (../shared absent)")
    return DATA
