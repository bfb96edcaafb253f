"""A phone at rest: a device's still moments found in a recording, and rest samples made of them.

Training shows the network windows that end at rest (labelled zero motion), and the evaluation
inserts rests into real walks; both build the rest from real still moments (the motion
detector's quiet test on disjoint blocks), so the noise, gyro bias and accelerometer scale are
a real device's, not a model of one. Each block's deviations from its own mean are kept (the
noise), and its means pooled (the bias and the magnitude of gravity as the device reads it):
a rest is the pooled means, the specific force along the attitude where the rest begins (the
phone is put down, or stops, as it was held at that moment), plus the noise end to end. Blocks
laid end to end as they are would jump at every joint by their means' spread, which the
motion detector rightly calls movement.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ionet.core.motion import MotionParams
from ionet.core.recording import GRAVITY
from ionet.core.synthetic import ACC_NOISE, GYRO_NOISE
from ionet.core.windows import RATE_HZ

_QUIET = MotionParams()
BLOCK = _QUIET.span  # grid samples a still block lasts: the motion detector's own test
# Grid samples next to a rest whose mean specific force is the attitude the rest takes.
ATTITUDE_SPAN = 50


@dataclass(frozen=True)
class StillNoise:
    """How a device reads at rest: noise [n, 6] (zero-mean pieces), |specific force| m/s^2 and
    gyro bias [3] rad/s (device frame)."""

    noise: np.ndarray
    gravity: float
    bias: np.ndarray

    @classmethod
    def pooled(cls, parts: list[StillNoise]) -> StillNoise | None:
        """Several recordings of one device as one, weighted by their samples; None if none."""
        if not parts:
            return None
        w = np.array([len(p.noise) for p in parts], dtype=np.float64)
        return cls(
            noise=np.concatenate([p.noise for p in parts]),
            gravity=float(np.average([p.gravity for p in parts], weights=w)),
            bias=np.average([p.bias for p in parts], axis=0, weights=w),
        )


def still_noise(imu: np.ndarray) -> StillNoise | None:
    """The recording's still moments (grid samples [N, 6]); None where it has none."""
    imu = np.asarray(imu, dtype=np.float64)
    blocks = [imu[i : i + BLOCK] for i in range(0, len(imu) - BLOCK + 1, BLOCK)]
    still = [b for b in blocks if np.isfinite(b).all() and _QUIET.quiet(b)]
    if not still:
        return None
    means = np.array([b.mean(axis=0) for b in still])
    return StillNoise(
        noise=np.concatenate([b - m for b, m in zip(still, means, strict=True)]),
        gravity=float(np.linalg.norm(means[:, :3], axis=1).mean()),
        bias=means[:, 3:6].mean(axis=0),
    )


def rest_samples(still: StillNoise, n: int, up: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """[n, 6] rest at attitude `up` (the specific force's direction), from a random point of
    the device's noise onwards (wrapping round)."""
    rows = (int(rng.integers(len(still.noise))) + np.arange(n)) % len(still.noise)
    out = still.noise[rows].copy()
    out[:, :3] += still.gravity * np.asarray(up) / np.linalg.norm(up)
    out[:, 3:6] += still.bias
    return out


def noise_only(rng: np.random.Generator, n: int = 10 * BLOCK) -> StillNoise:
    """A still device with white noise of typical MEMS parts (`core.synthetic`'s) and no gyro
    bias: the stand-in where no still moment of the device is known, whose own gyro bias is
    then unknown too (a made-up one would be learnt as the device's)."""
    root = np.sqrt(RATE_HZ)
    noise = np.hstack(
        [
            rng.normal(scale=ACC_NOISE * root, size=(n, 3)),
            rng.normal(scale=GYRO_NOISE * root, size=(n, 3)),
        ]
    )
    return StillNoise(noise=noise, gravity=GRAVITY, bias=np.zeros(3))
