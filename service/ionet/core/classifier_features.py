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

import functools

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


@functools.cache
def _band_matrix(length: int, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """[F, bands] 0/1 band membership of the rfft bins, and [F] ones but for the DC bin."""
    freq = np.fft.rfftfreq(length, 1.0 / rate_hz)
    bands = np.stack([(freq >= lo) & (freq < hi) for lo, hi in BANDS_HZ], axis=1)
    not_dc = np.ones(len(freq))
    not_dc[0] = 0.0
    return bands.astype(np.float64), not_dc


def _band_shares(x: np.ndarray, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Share of each band in the detrended signals' power [B, S, bands], and log total power
    [B, S], for signals x [B, S, T] (sums over bins as products: few numpy calls)."""
    spec = np.fft.rfft(x - x.mean(axis=-1, keepdims=True), axis=-1)
    power = spec.real**2 + spec.imag**2
    bands, not_dc = _band_matrix(x.shape[-1], rate_hz)
    total = power @ not_dc + 1e-9
    return (power @ bands) / total[..., None], np.log(total)


def window_features(windows: np.ndarray, rate_hz: float = RATE_HZ) -> np.ndarray:
    """[B, len(FEATURE_NAMES)] float32 features from raw wire-convention windows [B, T, 6].

    Written for few numpy calls per batch: the classifier scores windows one stream at a
    time, where per-call overhead, not arithmetic, is the cost.
    """
    w = np.asarray(windows, dtype=np.float64)
    if w.ndim != 3 or w.shape[2] != 6:
        raise ValueError(f"windows must be [B, T, 6], got {w.shape}")
    sensors = w.reshape(len(w), -1, 2, 3).transpose(0, 2, 1, 3)  # [B, 2 (acc, gyro), T, 3]
    mean_acc = sensors[:, 0].mean(axis=1)
    up = mean_acc / np.maximum(np.sqrt((mean_acc * mean_acc).sum(axis=1, keepdims=True)), 1e-9)
    norm = np.sqrt((sensors * sensors).sum(axis=3))  # [B, 2, T]
    vert = sensors @ up[:, None, :, None]  # [B, 2, T, 1]
    horiz = sensors - vert * up[:, None, None, :]
    horiz_norm = np.sqrt((horiz * horiz).sum(axis=3))  # [B, 2, T]
    # Rows: acc norm, gyro norm, acc vertical, gyro vertical, acc horizontal, gyro horizontal.
    sig = np.concatenate([norm, vert[..., 0], horiz_norm], axis=1)  # [B, 6, T]
    mean = sig.mean(axis=2)
    dev = sig - mean[:, :, None]
    std = np.sqrt((dev * dev).mean(axis=2))
    shares, power = _band_shares(norm, rate_hz)
    cols = [
        up,
        mean[:, 0:1],  # acc_norm_mean
        std[:, 0:1],  # acc_norm_std
        std[:, 2:3],  # acc_vert_std
        std[:, 4:5],  # acc_horiz_std
        mean[:, 1:2],  # gyro_norm_mean
        std[:, 1:2],  # gyro_norm_std
        std[:, 3:4],  # gyro_vert_std
        mean[:, 5:6],  # gyro_horiz_mean
        power,  # log_acc_power, log_gyro_power
        shares[:, 0],
        shares[:, 1],
    ]
    return np.concatenate(cols, axis=1).astype(np.float32)
