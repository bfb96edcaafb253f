"""Arrays in checkpoints as base64 of their float64 bytes: exact, and about 20 times cheaper
to write and read than JSON numbers (a stream's window tail is 199 x 9 of them, saved every
second per device)."""

from __future__ import annotations

import base64
from typing import Any

import numpy as np


def pack(a: np.ndarray) -> dict[str, Any]:
    a = np.ascontiguousarray(a, dtype="<f8")
    return {"shape": list(a.shape), "f64": base64.b64encode(a.tobytes()).decode()}


def unpack(doc: dict[str, Any] | list, columns: int) -> np.ndarray:
    """[N, columns] float64 from `pack`'s output, or from plain nested lists (older states)."""
    if isinstance(doc, dict):
        flat = np.frombuffer(base64.b64decode(doc["f64"]), dtype="<f8")
        return flat.reshape(-1, columns).astype(np.float64)
    return np.array(doc, dtype=np.float64).reshape(-1, columns)
