"""Evaluation fixtures: short synthetic walks scored once per session."""

from __future__ import annotations

import pytest

from ionet.core.recording import Recording
from ionet.core.synthetic import synthesize
from ionet.evaluation.runner import Run, prepare, run_all


@pytest.fixture(scope="session")
def walks() -> list[Recording]:
    return prepare([synthesize(a, 40.0, seed=3) for a in ("handheld", "trolley")])


@pytest.fixture(scope="session")
def runs(walks: list[Recording]) -> list[Run]:
    return run_all(["pdr", "still"], walks, progress=False)
