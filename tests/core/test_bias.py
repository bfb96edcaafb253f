"""Gyro bias at rest: found while still, untouched by walking and turning, streams bit for bit."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest

from ionet.core.bias import DETECTORS, GyroBias, GyroBiasParams
from ionet.core.readers import find_recordings
from ionet.core.recording import GRAVITY
from ionet.core.resample import resample
from ionet.core.synthetic import synthesize

BIAS = np.array([0.012, -0.02, 0.015])  # rad/s, the size OxIOD's phones show


def grid_of(seconds: float = 25.0, seed: int = 3) -> np.ndarray:
    """A synthetic handheld walk (2 s still at the start) on the grid, gyro biased and noisy."""
    walk = synthesize("handheld", duration_s=seconds, seed=seed, noise=False)
    noise = np.random.default_rng(seed).normal(scale=3e-3, size=walk.gyro.shape)
    return resample(walk.t, np.hstack([walk.acc, walk.gyro + BIAS + noise]))[0].x


def chunked(est: GyroBias, x: np.ndarray, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    cuts = np.sort(rng.choice(np.arange(1, len(x)), size=60, replace=False))
    return np.vstack([est.push(x[a:b]) for a, b in itertools.pairwise([0, *cuts, len(x)])])


def test_the_still_start_gives_the_bias_and_only_from_the_next_block() -> None:
    x = grid_of()
    est = GyroBias()
    out = est.push(x)
    assert est.updates == 2  # the two still seconds; walking blocks are never taken
    np.testing.assert_allclose(est.bias, BIAS, atol=1e-3)
    assert (out[:100] == 0).all()  # causal: the first block's samples precede its estimate
    assert (out[100:200] != 0).all() and (out[200:] == est.bias).all()


def test_a_smooth_turn_is_not_a_bias() -> None:
    x = np.zeros((500, 6))
    x[:, 2] = GRAVITY
    x[:, 5] = 0.3  # a trolley turning at 17 deg/s: no shaking, but a real rotation
    est = GyroBias()
    est.push(x)
    assert est.updates == 0 and est.bias == [0.0, 0.0, 0.0]
    x[:, 5] = 0.03  # the same with the size of a bias is taken
    est.push(x)
    assert est.updates == 5 and est.bias[2] == pytest.approx(0.03)


def test_running_mean_forgets_beyond_memory() -> None:
    p = GyroBiasParams(memory=3)
    x = np.zeros((100, 6))
    x[:, 2] = GRAVITY
    est = GyroBias(p)
    for rate in (0.01, 0.01, 0.01, 0.04, 0.04, 0.04, 0.04, 0.04, 0.04, 0.04):
        x[:, 5] = rate
        est.push(x)
    # Capped at 3 blocks, the old 0.01 decays by 2/3 per new block.
    assert est.bias[2] == pytest.approx(0.04 - 0.03 * (2 / 3) ** 7)


def test_chunking_and_state_round_trip_are_bit_identical() -> None:
    x = grid_of()
    for params in DETECTORS.values():
        whole = GyroBias(params)
        batch = whole.push(x)
        streamed = chunked(GyroBias(params), x, seed=1)
        assert (streamed == batch).all()
        first = GyroBias(params)
        a = first.push(x[:1234])
        resumed = GyroBias.from_state(json.loads(json.dumps(first.state_dict())))
        b = resumed.push(x[1234:])
        assert (np.vstack([a, b]) == batch).all()
        assert resumed.state_dict() == whole.state_dict()


def test_a_restart_drops_the_open_block_only() -> None:
    x = grid_of()
    est = GyroBias()
    est.push(x[:250])
    bias = list(est.bias)
    est.restart()
    assert est.state_dict()["pending"]["shape"] == [0, 6] and est.bias == bias


def test_non_finite_blocks_never_reach_the_estimate() -> None:
    x = grid_of()[:300]
    x[50, 4] = np.nan
    est = GyroBias()
    out = est.push(x)
    assert np.isfinite(out).all() and np.isfinite(est.bias).all()
    assert est.updates == 1  # the second still second only


def test_detector_on_real_walks(data_root: Path) -> None:
    """ADVIO's walks never stop: no block is taken. OxIOD multi-user 6 stands still for 2 s
    at the start with a resting bias of ~30 mrad/s on x, which the at-rest detector finds."""
    recs = {r.name: r for r in find_recordings(data_root / "advio" / "advio-21")}
    recs |= {r.name: r for r in find_recordings(data_root / "oxiod" / "multi users" / "user2")}
    walk = recs["advio/advio-21"]
    est = GyroBias()
    est.push(resample(walk.t, walk.imu)[0].x)
    assert est.updates == 0
    still = recs["oxiod/multi users/user2/6"]
    est = GyroBias()
    est.push(resample(still.t, still.imu)[0].x)
    assert est.updates >= 1 and 0.02 < est.bias[0] < 0.04
