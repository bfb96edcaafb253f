"""Rest made of a device's own still moments: its gravity, bias and noise, at any attitude."""

from __future__ import annotations

import numpy as np

from ionet.core.motion import MotionDetector
from ionet.core.recording import GRAVITY
from ionet.core.stillness import StillNoise, noise_only, rest_samples, still_noise
from ionet.core.synthetic import synthesize

BIAS = np.array([0.01, -0.02, 0.005])  # on top of the synthetic sensor's own


def biased_start() -> np.ndarray:
    """The 2 s a synthetic walk stands still at its start, with a gyro bias."""
    walk = synthesize("handheld", duration_s=20.0, seed=2)
    return np.hstack([walk.acc, walk.gyro + BIAS])[:200]


def test_the_still_start_gives_the_devices_gravity_bias_and_noise() -> None:
    still = still_noise(biased_start())
    assert still is not None and len(still.noise) >= 150
    np.testing.assert_allclose(still.bias, biased_start()[:, 3:].mean(axis=0), atol=1e-3)
    assert abs(still.gravity - GRAVITY) < 0.2
    assert np.abs(still.noise.mean(axis=0)).max() < 1e-2  # zero-mean pieces


def test_a_walk_without_stops_has_none() -> None:
    walk = synthesize("handheld", duration_s=20.0, seed=2)
    assert still_noise(walk.imu[300:900]) is None


def test_rest_samples_lie_at_the_attitude_and_read_still() -> None:
    still = still_noise(biased_start())
    assert still is not None
    up = np.array([0.2, 0.9, 0.4])
    x = rest_samples(still, 2000, up, np.random.default_rng(0))
    mean = x[:, :3].mean(axis=0)
    np.testing.assert_allclose(mean / np.linalg.norm(mean), up / np.linalg.norm(up), atol=1e-3)
    np.testing.assert_allclose(x[:, 3:].mean(axis=0), still.bias, atol=1e-3)
    det = MotionDetector()
    det.restart()
    assert not any(det.update(x[e - 30 : e], 10) for e in range(30, 2000, 10))


def test_pooled_weights_by_samples_and_noise_only_has_no_bias() -> None:
    rng = np.random.default_rng(0)
    a = StillNoise(np.zeros((100, 6)), 9.7, np.array([0.01, 0, 0]))
    b = StillNoise(np.zeros((300, 6)), 9.9, np.array([0.03, 0, 0]))
    pooled = StillNoise.pooled([a, b])
    assert pooled is not None and len(pooled.noise) == 400
    assert np.isclose(pooled.gravity, 9.85) and np.isclose(pooled.bias[0], 0.025)
    assert StillNoise.pooled([]) is None
    assert (noise_only(rng).bias == 0).all()
