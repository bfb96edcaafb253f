"""Pedestrian dead reckoning: detected steps, Weinberg step length, gyro heading (paper, Sec. 5).

* Steps are peaks of the band-passed specific-force magnitude (orientation-free, so it works
  in a hand, a pocket or a bag), at least `MIN_STEP_S` apart and with a prominence of at
  least `PROMINENCE`. The filter is zero-phase: this baseline is scored offline.
* Each step's length is Weinberg's L = K (a_max - a_min)^(1/4) over the filtered magnitude
  between the previous step and this one. K comes from `weinberg.json`, fitted on training
  sequences only (`fit_weinberg`; refit with `python -m ionet.core.baselines.fit`).
* A step's length is spread evenly over the time since the previous step, at most
  `MAX_STEP_S` (the walker is taken to have stood still before a longer gap), and is walked
  along the heading of each sample, so the track moves smoothly between steps and poses on
  the 0.1 s grid fall part-way through a step rather than jumping at step times.
* The heading is the integrated yaw rate, the gyro turned about gravity (`heading.yaw_rate`).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from functools import cache
from importlib import resources

import numpy as np
from scipy.signal import butter, find_peaks, sosfiltfilt

from ionet.core.baselines.base import on_grid, track_at
from ionet.core.heading import yaw_rate
from ionet.core.integrate import Trajectory
from ionet.core.labels import positions_at
from ionet.core.recording import Recording
from ionet.core.resample import RATE_HZ

# Walking cadence is 1-2.5 steps/s: the band keeps it and drops gravity and hand tremor.
BAND_HZ = (0.5, 3.0)
FILTER_ORDER = 2
# No one steps faster than ~3.3 steps/s; this also stops one step's double peak counting twice.
MIN_STEP_S = 0.3
# m/s^2. Walking gives prominences of 1.5-5; a phone on a trolley or at rest stays under 0.1.
PROMINENCE = 0.5
# Longer intervals than this between detections are pauses (or missed steps), not one step.
MAX_STEP_S = 1.0
WEINBERG_FILE = "weinberg.json"


@dataclass
class Steps:
    """Detected steps: peak sample, the sample its motion starts from, and a_max - a_min."""

    peak: np.ndarray
    start: np.ndarray
    accel_range: np.ndarray


@dataclass
class WeinbergFit:
    """Fitted Weinberg constant and where it came from (the content of `weinberg.json`)."""

    k: float
    steps: int
    rms_residual_m: float
    sequences: dict[str, int]  # training sequence -> steps it contributed
    detector: dict[str, float]


def filtered_magnitude(acc: np.ndarray, rate_hz: float = RATE_HZ) -> np.ndarray:
    """Zero-phase band-passed |specific force| [m/s^2]; zeros when too short to filter."""
    sos = butter(FILTER_ORDER, BAND_HZ, btype="band", fs=rate_hz, output="sos")
    mag = np.linalg.norm(acc, axis=1)
    # sosfiltfilt's default edge padding needs more samples than this.
    if len(mag) <= 3 * (2 * len(sos) + 1):
        return np.zeros_like(mag)
    return sosfiltfilt(sos, mag)


def detect_steps(acc: np.ndarray, rate_hz: float = RATE_HZ) -> Steps:
    """Steps in a uniformly sampled recording's specific force [N,3]."""
    f = filtered_magnitude(acc, rate_hz)
    peak, _ = find_peaks(f, distance=max(round(MIN_STEP_S * rate_hz), 1), prominence=PROMINENCE)
    longest = round(MAX_STEP_S * rate_hz)
    prev = np.concatenate([[-longest], peak[:-1]])
    start = np.maximum(np.maximum(prev, peak - longest), 0)
    accel_range = np.array([np.ptp(f[s : p + 1]) for s, p in zip(start, peak, strict=True)])
    return Steps(peak=peak, start=start, accel_range=accel_range.reshape(-1))


def weinberg_feature(steps: Steps) -> np.ndarray:
    """(a_max - a_min)^(1/4) per step: step length is K times this."""
    return steps.accel_range**0.25


@cache
def weinberg_k() -> float:
    """The packaged K, fitted on the training split (see `weinberg.json`)."""
    text = resources.files("ionet.core.baselines").joinpath(WEINBERG_FILE).read_text()
    return float(json.loads(text)["k"])


def speed_profile(steps: Steps, lengths: np.ndarray, n_samples: int) -> np.ndarray:
    """[N] distance walked in each sample: each step's length spread over its own samples."""
    per_sample = np.zeros(n_samples)
    for s, p, length in zip(steps.start, steps.peak, lengths, strict=True):
        if p > s:
            per_sample[s + 1 : p + 1] = length / (p - s)
    return per_sample


def pdr(rec: Recording, k: float | None = None) -> Trajectory:
    """Step-and-heading track; `k` overrides the packaged Weinberg constant."""
    rec = on_grid(rec)
    steps = detect_steps(rec.acc)
    lengths = (weinberg_k() if k is None else k) * weinberg_feature(steps)
    dist = speed_profile(steps, lengths, len(rec.t))
    psi = np.cumsum(yaw_rate(rec.acc, rec.gyro)) / RATE_HZ
    xy = np.column_stack([np.cumsum(dist * np.cos(psi)), np.cumsum(dist * np.sin(psi))])
    return track_at(rec, xy, psi)


def step_samples(rec: Recording) -> tuple[np.ndarray, np.ndarray]:
    """Weinberg features and ground-truth lengths of the steps usable for fitting K.

    A step is usable when ground truth is valid at both its ends and it follows the previous
    detection directly (not a pause, nor the first step of a walk, whose start is a guess).
    """
    gt = rec.gt
    if gt is None:
        raise ValueError(f"{rec.name} has no ground truth to fit step lengths on")
    rec = on_grid(rec)
    steps = detect_steps(rec.acc)
    direct = np.zeros(len(steps.peak), dtype=bool)
    direct[1:] = steps.start[1:] == steps.peak[:-1]
    xy0, ok0 = positions_at(gt, rec.t[steps.start])
    xy1, ok1 = positions_at(gt, rec.t[steps.peak])
    use = direct & ok0 & ok1
    return weinberg_feature(steps)[use], np.linalg.norm(xy1 - xy0, axis=1)[use]


def fit_weinberg(recordings: list[Recording]) -> WeinbergFit:
    """Least-squares K over every usable step of `recordings` (pass training sequences only)."""
    per_seq = {rec.name: step_samples(rec) for rec in recordings}
    x = np.concatenate([f for f, _ in per_seq.values()]) if per_seq else np.zeros(0)
    y = np.concatenate([g for _, g in per_seq.values()]) if per_seq else np.zeros(0)
    if len(x) == 0:
        raise ValueError("no usable steps to fit the Weinberg constant on")
    k = float(x @ y / (x @ x))
    return WeinbergFit(
        k=k,
        steps=len(x),
        rms_residual_m=float(np.sqrt(np.mean((k * x - y) ** 2))),
        sequences={name: len(f) for name, (f, _) in per_seq.items()},
        detector={
            "band_lo_hz": BAND_HZ[0],
            "band_hi_hz": BAND_HZ[1],
            "min_step_s": MIN_STEP_S,
            "prominence": PROMINENCE,
            "max_step_s": MAX_STEP_S,
        },
    )


def fit_to_json(fit: WeinbergFit) -> str:
    return json.dumps(asdict(fit), indent=2) + "\n"
