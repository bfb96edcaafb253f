"""Windows the in-graph pre-processing tests share."""

from __future__ import annotations

import numpy as np
import pytest

from ionet.core.synthetic import synthesize
from ionet.core.windows import stride_ends, windows_at


@pytest.fixture(scope="module")
def windows() -> np.ndarray:
    """Real-looking windows in every attitude, upside-down ones included."""
    parts = []
    for i, att in enumerate(("handheld", "pocket", "handbag", "trolley")):
        rec = synthesize(att, 20.0, seed=i)
        parts.append(windows_at(rec.imu, stride_ends(len(rec.t))[::7]))
    w = np.concatenate(parts).astype(np.float32)
    flipped = w[:8].copy()
    flipped[:, :, [1, 2, 4, 5]] *= -1  # the phone turned 180 deg about x
    return np.concatenate([w, flipped])
