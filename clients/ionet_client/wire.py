"""Encoding of sample frames (docs/protocol.md); samples are rows [t, ax, ay, az, gx, gy, gz]."""

from __future__ import annotations

import json

import numpy as np

HEADER = np.dtype([("seq", "<u4"), ("count", "<u2"), ("flags", "<u2")])
RECORD = np.dtype([("t", "<f8"), ("imu", "<f4", (6,))])
MAX_RECORDS = np.iinfo(np.uint16).max


def _rows(samples: np.ndarray) -> np.ndarray:
    arr = np.asarray(samples, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 7:
        raise ValueError(f"samples must be [N, 7] rows [t, ax..gz], got {arr.shape}")
    return arr


def json_frame(seq: int, samples: np.ndarray) -> str:
    """A text `imu` frame; values keep full float64 precision."""
    return json.dumps({"type": "imu", "seq": seq, "samples": _rows(samples).tolist()})


def binary_frame(seq: int, samples: np.ndarray) -> bytes:
    """A binary frame: times stay float64, IMU values are rounded to float32."""
    arr = _rows(samples)
    if len(arr) > MAX_RECORDS:
        raise ValueError(f"a binary frame holds at most {MAX_RECORDS} samples, got {len(arr)}")
    head = np.zeros(1, HEADER)
    head["seq"], head["count"] = seq % (1 << 32), len(arr)
    rec = np.empty(len(arr), RECORD)
    rec["t"], rec["imu"] = arr[:, 0], arr[:, 1:]
    return head.tobytes() + rec.tobytes()
