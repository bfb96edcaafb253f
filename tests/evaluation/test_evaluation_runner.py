"""Running methods over recordings: grid preparation and per-sequence records."""

from __future__ import annotations

from dataclasses import asdict

import numpy as np
import pytest

from ionet.core.baselines import get_method
from ionet.core.metrics import compare, score
from ionet.core.recording import Recording
from ionet.evaluation.runner import Run, prepare, run_one


def test_prepare_puts_jittery_samples_on_the_100hz_grid() -> None:
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.009, 0.0106, 2000))  # ~102 Hz with jitter, like ADVIO
    rec = Recording(name="x", t=t, acc=rng.normal(size=(2000, 3)), gyro=np.zeros((2000, 3)))
    (grid,) = prepare([rec])
    np.testing.assert_allclose(np.diff(grid.t), 0.01, atol=1e-9)


def test_prepare_splits_at_gaps() -> None:
    t = np.concatenate([np.arange(500), np.arange(600, 1100)]) / 100.0
    rec = Recording(name="gap", t=t, acc=np.ones((1000, 3)), gyro=np.zeros((1000, 3)))
    assert [r.name for r in prepare([rec])] == ["gap#0", "gap#1"]


def test_records_carry_the_metrics_of_their_run(walks: list[Recording], runs: list[Run]) -> None:
    assert [(r.record.sequence, r.record.method) for r in runs] == [
        (w.name, m) for w in walks for m in ("pdr", "still")
    ]
    for run, rec in zip(runs[::2], walks, strict=True):
        assert rec.gt is not None
        expected = asdict(score(compare(get_method("pdr")(rec), rec.gt)))
        got = asdict(run.record)
        assert {k: got[k] for k in expected} == pytest.approx(expected, nan_ok=True)
        assert run.record.attachment == rec.attachment and run.record.source == "synthetic"


def test_a_recording_without_ground_truth_cannot_be_scored() -> None:
    rec = Recording(
        name="nogt", t=np.arange(300) / 100, acc=np.ones((300, 3)), gyro=np.zeros((300, 3))
    )
    with pytest.raises(ValueError, match="no ground truth"):
        run_one("still", rec)
