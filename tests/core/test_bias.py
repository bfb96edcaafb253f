"""Gyro bias from verified rest: a running mean of still strides, forgetting beyond memory."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ionet.core.bias import GyroBias, GyroBiasParams

BIAS = np.array([0.012, -0.02, 0.015])  # rad/s, the size OxIOD's phones show


def test_still_strides_give_the_bias() -> None:
    rng = np.random.default_rng(0)
    est = GyroBias()
    for _ in range(50):
        est.update(BIAS + rng.normal(scale=3e-3, size=(10, 3)))
    assert est.updates == 50
    np.testing.assert_allclose(est.bias, BIAS, atol=5e-4)


def test_running_mean_forgets_beyond_memory() -> None:
    est = GyroBias(GyroBiasParams(memory=3))
    for rate in (0.01, 0.01, 0.01, 0.04, 0.04, 0.04, 0.04, 0.04, 0.04, 0.04):
        est.update(np.full((10, 3), rate))
    # Capped at 3 strides, the old 0.01 decays by 2/3 per new stride.
    assert est.bias[2] == pytest.approx(0.04 - 0.03 * (2 / 3) ** 7)


def test_state_round_trip() -> None:
    est = GyroBias()
    est.update(np.tile(BIAS, (10, 1)))
    again = GyroBias.from_state(json.loads(json.dumps(est.state_dict())))
    assert again == est
