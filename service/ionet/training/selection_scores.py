"""Trajectory metrics of any (dl, dpsi) predictor on tracks: what model selection reads."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ionet.core.integrate import integrate
from ionet.core.metrics import compare, score
from ionet.core.registry import MAX_RUN_BATCH
from ionet.training.data import Track, all_windows

Predictor = Callable[[np.ndarray], np.ndarray]  # raw windows [B,200,6] -> [B,2] (dl, dpsi)
# Windows per predict call: the registry's run batch (onnxruntime's arena keeps its largest
# batch), which also bounds the numpy pre-processing a call holds at once.
CHUNK = MAX_RUN_BATCH


def predict_chunked(predict: Predictor, windows: np.ndarray) -> np.ndarray:
    """[K,2] (dl, dpsi) of windows [K,200,6], CHUNK at a time to bound memory."""
    return np.concatenate([predict(windows[i : i + CHUNK]) for i in range(0, len(windows), CHUNK)])


def predict_track(predict: Predictor, track: Track) -> np.ndarray:
    """[K,2] (dl, dpsi) for every stride of a track."""
    return predict_chunked(predict, all_windows(track))


def track_scores(track: Track, out: np.ndarray) -> dict[str, Any]:
    """ATE, RPE10 etc. of one track's integrated outputs, plus the distance ratio."""
    traj = integrate(track.stride_times, out[:, 0], out[:, 1])
    s = score(compare(traj, track.gt))
    truth = float(np.sum(track.travel[track.valid, 0]))
    return {
        "name": track.name,
        "ate": s.ate,
        "rpe10": s.rpe10,
        "end_pct": s.end_pct,
        "path_m": s.path_m,
        "distance_ratio": float(np.sum(out[track.valid, 0]) / truth) if truth > 0 else float("nan"),
    }


def summarise(per_track: list[dict[str, Any]]) -> dict[str, Any]:
    """Means over tracks (RPE10 over those long enough to have one)."""

    def mean(key: str) -> float:
        v = np.array([p[key] for p in per_track], dtype=np.float64)
        return float(np.nanmean(v)) if np.isfinite(v).any() else float("nan")

    return {
        "ate": mean("ate"),
        "rpe10": mean("rpe10"),
        "distance_ratio": mean("distance_ratio"),
        "per_track": per_track,
    }


def evaluate(predict: Predictor, tracks: list[Track]) -> dict[str, Any]:
    return summarise([track_scores(t, predict_track(predict, t)) for t in tracks])
