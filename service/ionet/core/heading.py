"""Heading change from the gyroscope turned about the gravity direction.

The yaw rate is the gyro's component along the up axis, which the accelerometer's low-passed
specific force points to (+9.81 up at rest). Counter-clockwise seen from above is positive,
the same sense as psi in `integrate`.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import butter, sosfiltfilt

from ionet.core.windows import RATE_HZ, STRIDE

# Gait moves the specific force at 1.5-2 Hz; gravity's direction changes far more slowly.
GRAVITY_CUTOFF_HZ = 0.3


def up_direction(acc: np.ndarray, rate_hz: float = RATE_HZ) -> np.ndarray:
    """[N,3] unit up vector per sample from zero-phase low-passed specific force."""
    if len(acc) > 30:
        sos = butter(2, GRAVITY_CUTOFF_HZ, fs=rate_hz, output="sos")
        acc = sosfiltfilt(sos, acc, axis=0)
    return acc / np.maximum(np.linalg.norm(acc, axis=1, keepdims=True), 1e-9)


def yaw_rate(acc: np.ndarray, gyro: np.ndarray, rate_hz: float = RATE_HZ) -> np.ndarray:
    """[N] rad/s rotation rate about the up axis for a whole recording."""
    return np.einsum("ij,ij->i", gyro, up_direction(acc, rate_hz))


def window_yaw_change(
    windows: np.ndarray, span: int = STRIDE, offset: int = 0, rate_hz: float = RATE_HZ
) -> np.ndarray:
    """[B] yaw change over `span` samples ending `offset` before each window's end.

    Causal per window: the up axis is the window's mean specific force, so a stream and a
    batch of the same windows give the same value.
    """
    w = np.asarray(windows, dtype=np.float64)
    up = w[:, :, :3].mean(axis=1)
    up /= np.maximum(np.linalg.norm(up, axis=1, keepdims=True), 1e-9)
    stop = w.shape[1] - offset
    gyro = w[:, stop - span : stop, 3:6]
    return np.einsum("bij,bj->b", gyro, up) / rate_hz
