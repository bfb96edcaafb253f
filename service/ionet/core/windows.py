"""IONet windows: 200 samples at 100 Hz, one every stride of 10 samples (paper, Sec. 4).

Stride k (k >= 1) ends at sample index b_k = k * stride; its window is the `window` samples
ending there (inclusive). Before the first 2 s have arrived the window is left-padded with
the first sample repeated, i.e. the phone is taken to have been at rest in its first
attitude; that is how a pose is produced for every stride from the start of the stream.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

RATE_HZ = 100.0
WINDOW = 200
STRIDE = 10


@dataclass(frozen=True, order=True)
class StreamShape:
    """The grid a stream's samples are put on and how its windows are cut from it: one for
    all the models a stream may switch between, so a switch moves no window's end."""

    window: int = WINDOW
    stride: int = STRIDE
    rate_hz: float = RATE_HZ

    @property
    def strides_per_s(self) -> float:
        """Windows a second of a device streaming in real time."""
        return self.rate_hz / self.stride


def stride_ends(n_samples: int, stride: int = STRIDE) -> np.ndarray:
    """Sample indices b_k = k * stride (k >= 1) at which a stride completes."""
    return np.arange(stride, n_samples, stride, dtype=np.int64)


def windows_at(imu: np.ndarray, ends: np.ndarray, window: int = WINDOW) -> np.ndarray:
    """[K, window, C] windows ending (inclusive) at each index in `ends`, edge-padded at start."""
    imu = np.asarray(imu)
    if len(imu) == 0:
        raise ValueError("no samples to cut windows from")
    idx = np.asarray(ends)[:, None] - np.arange(window - 1, -1, -1)[None, :]
    return imu[np.clip(idx, 0, None)]


def make_windows(
    imu: np.ndarray, window: int = WINDOW, stride: int = STRIDE
) -> tuple[np.ndarray, np.ndarray]:
    """All windows of a uniformly sampled [N, C] signal and the index each one ends at."""
    ends = stride_ends(len(imu), stride)
    return windows_at(imu, ends, window), ends
