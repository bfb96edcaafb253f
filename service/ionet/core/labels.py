"""Polar-vector labels (dl, dpsi) from ground-truth positions (paper, Eqs. 6-7).

Each window's label covers one stride-long interval of the window, set by `offset`: the number
of samples between the window's last sample and the interval's end. `offset=0` is the window's
last stride (what a streaming service can emit without delay); `CENTRAL_OFFSET` is its central
stride. The offset is recorded with every label set and in the model manifest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import binary_dilation

from ionet.core.recording import GroundTruth
from ionet.core.windows import STRIDE, WINDOW

LAST_OFFSET = 0
CENTRAL_OFFSET = (WINDOW - STRIDE) // 2
# Below this travel in one stride (1.5 cm per 0.1 s, i.e. 0.15 m/s) the travel direction is noise:
# the heading is held instead, so standing still gives dpsi = 0, never a spurious +-pi.
MIN_MOVE_M = 0.015
# Rows around a flagged ground-truth glitch that are distrusted too (Vicon jumps come in bursts).
GLITCH_MARGIN = 5


@dataclass
class Labels:
    """Labels for strides ending at grid indices `ends`; `valid` False where ground truth is bad."""

    dl: np.ndarray
    dpsi: np.ndarray
    psi0: float
    valid: np.ndarray
    ends: np.ndarray
    offset: int
    stride: int


def clean_track(gt: GroundTruth) -> tuple[np.ndarray, np.ndarray]:
    """Ground-truth xy with glitch rows bridged by interpolation, and the widened bad mask."""
    bad = binary_dilation(~gt.valid, iterations=GLITCH_MARGIN) if (~gt.valid).any() else ~gt.valid
    good = ~bad
    xy = gt.xy.copy()
    if bad.any() and good.sum() >= 2:
        for k in range(2):
            xy[bad, k] = np.interp(gt.t[bad], gt.t[good], gt.xy[good, k])
    return xy, bad


def positions_at(gt: GroundTruth, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cleaned ground-truth xy at times t, and whether each is trustworthy (inside, no glitch)."""
    xy, bad = clean_track(gt)
    out = np.column_stack([np.interp(t, gt.t, xy[:, k]) for k in range(2)])
    inside = (t >= gt.t[0]) & (t <= gt.t[-1])
    near_bad = np.interp(t, gt.t, bad.astype(np.float64)) > 0
    return out, inside & ~near_bad


def headings(d: np.ndarray, psi0: float, min_move: float = MIN_MOVE_M) -> np.ndarray:
    """Travel direction of each displacement, held from the previous one when barely moving."""
    raw = np.arctan2(d[:, 1], d[:, 0])
    moving = np.linalg.norm(d, axis=1) >= min_move
    # Index of the latest moving stride at or before each stride (-1: none yet, use psi0).
    last = np.maximum.accumulate(np.where(moving, np.arange(len(d)), -1))
    psi = np.where(last >= 0, raw[np.maximum(last, 0)], psi0)
    return np.unwrap(np.concatenate([[psi0], psi]))[1:]


def polar_labels(
    t_grid: np.ndarray,
    gt: GroundTruth,
    ends: np.ndarray,
    offset: int = LAST_OFFSET,
    stride: int = STRIDE,
    min_move: float = MIN_MOVE_M,
) -> Labels:
    """(dl, dpsi) for the stride ending `offset` samples before each window end in `ends`.

    psi0 is the travel direction of the first stride that moves, so integrating the labels
    from psi0 reproduces the track.
    """
    stop = np.asarray(ends) - offset
    start = stop - stride
    idx = np.clip(np.concatenate([start, stop]), 0, len(t_grid) - 1)
    p, ok = positions_at(gt, np.asarray(t_grid)[idx])
    p0, p1 = p[: len(stop)], p[len(stop) :]
    ok = ok[: len(stop)] & ok[len(stop) :] & (start >= 0)
    d = np.where(ok[:, None], p1 - p0, 0.0)
    moving = np.linalg.norm(d, axis=1) >= min_move
    psi0 = float(np.arctan2(d[moving][0, 1], d[moving][0, 0])) if moving.any() else 0.0
    psi = headings(d, psi0, min_move)
    dpsi = np.diff(np.concatenate([[psi0], psi]))
    # Signed length along the (held) heading: equals |d| while moving; while standing, jitter
    # then cancels out instead of piling up along the held direction.
    dl = d[:, 0] * np.cos(psi) + d[:, 1] * np.sin(psi)
    return Labels(
        dl=dl, dpsi=dpsi, psi0=psi0, valid=ok, ends=np.asarray(ends), offset=offset, stride=stride
    )
