"""Per-window summary features for the attachment classifier (numpy only, microseconds).

The classifier runs synchronously for every window of every stream, so it reads a short
vector of statistics instead of the raw 200 x 6 samples. Each feature is computed from one
window alone, so a window scores the same alone or in a batch.

What separates the attachments: where gravity sits in the phone's axes (trolley: flat; hand:
tilted towards the face; pocket: upright), how hard and at what rhythm the phone is shaken
(pocket and bag swing with the leg or body; a trolley rolls smoothly), and how much it turns
about the vertical compared with about the horizontal axes.
"""

from __future__ import annotations

import numpy as np

from ionet.core.windows import RATE_HZ

# Bands of the gait spectrum [Hz]: below step rate, step rate, its harmonics, vibration.
BANDS_HZ: tuple[tuple[float, float], ...] = (
    (0.3, 1.2),
    (1.2, 2.5),
    (2.5, 5.0),
    (5.0, 12.0),
    (12.0, 50.0),
)
FEATURE_NAMES: tuple[str, ...] = (
    "up_x",
    "up_y",
    "up_z",
    "acc_norm_mean",
    "acc_norm_std",
    "acc_vert_std",
    "acc_horiz_std",
    "gyro_norm_mean",
    "gyro_norm_std",
    "gyro_vert_std",
    "gyro_horiz_mean",
    "log_acc_power",
    "log_gyro_power",
    *(f"acc_band{k}" for k in range(len(BANDS_HZ))),
    *(f"gyro_band{k}" for k in range(len(BANDS_HZ))),
)


def _band_shares(x: np.ndarray, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Share of each band in the detrended signal's power [B, bands], and log total power."""
    x = x - x.mean(axis=1, keepdims=True)
    power = np.abs(np.fft.rfft(x, axis=1)) ** 2
    freq = np.fft.rfftfreq(x.shape[1], 1.0 / rate_hz)
    total = power[:, 1:].sum(axis=1) + 1e-9
    shares = np.stack(
        [power[:, (freq >= lo) & (freq < hi)].sum(axis=1) for lo, hi in BANDS_HZ], axis=1
    )
    return shares / total[:, None], np.log(total)


def window_features(windows: np.ndarray, rate_hz: float = RATE_HZ) -> np.ndarray:
    """[B, len(FEATURE_NAMES)] float32 features from raw wire-convention windows [B, T, 6]."""
    w = np.asarray(windows, dtype=np.float64)
    if w.ndim != 3 or w.shape[2] != 6:
        raise ValueError(f"windows must be [B, T, 6], got {w.shape}")
    acc, gyro = w[:, :, :3], w[:, :, 3:6]
    mean_acc = acc.mean(axis=1)
    up = mean_acc / np.maximum(np.linalg.norm(mean_acc, axis=1, keepdims=True), 1e-9)
    acc_norm = np.linalg.norm(acc, axis=2)
    gyro_norm = np.linalg.norm(gyro, axis=2)
    acc_vert = np.einsum("btj,bj->bt", acc, up)
    acc_horiz = np.linalg.norm(acc - acc_vert[:, :, None] * up[:, None, :], axis=2)
    gyro_vert = np.einsum("btj,bj->bt", gyro, up)
    gyro_horiz = np.linalg.norm(gyro - gyro_vert[:, :, None] * up[:, None, :], axis=2)
    acc_bands, acc_power = _band_shares(acc_norm, rate_hz)
    gyro_bands, gyro_power = _band_shares(gyro_norm, rate_hz)
    cols = [
        up,
        acc_norm.mean(axis=1, keepdims=True),
        acc_norm.std(axis=1, keepdims=True),
        acc_vert.std(axis=1, keepdims=True),
        acc_horiz.std(axis=1, keepdims=True),
        gyro_norm.mean(axis=1, keepdims=True),
        gyro_norm.std(axis=1, keepdims=True),
        gyro_vert.std(axis=1, keepdims=True),
        gyro_horiz.mean(axis=1, keepdims=True),
        acc_power[:, None],
        gyro_power[:, None],
        acc_bands,
        gyro_bands,
    ]
    return np.concatenate(cols, axis=1).astype(np.float32)
