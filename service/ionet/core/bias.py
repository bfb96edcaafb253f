"""Gyro bias from verified rest, subtracted before the model where the manifest enables it.

A phone gyro's bias (up to ~40 mrad/s on these datasets, about 2 deg/s) is integrated into the
heading, the main error of long walks. While the phone is truly still the gyro reads its bias
alone, so the estimate takes only strides the motion detector (core.motion) holds still, and
only once the phone has been still for `settle` strides: a trolley rolling smoothly away at
the start, or a phone turned slowly in a standing walker's hand, is quiet for a second or
three while it turns at 10-60 mrad/s, the size of a bias (OxIOD trolley and handheld walks;
taking those made single walks 2-4x worse in cross-validation). Each stride after that joins a
running mean over at most `memory` still strides, so the estimate follows a bias that wanders
with temperature.

The estimate belongs to the device: it is kept across gaps and segments, and in checkpoints.
A window gets the estimate as of its own stride, one constant for its 200 samples; strides are
taken in stream order, so any chunking gives the estimates of one batch.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class GyroBiasParams:
    settle: int = 50  # still strides (5 s) before the gyro reads as bias
    memory: int = 300  # still strides averaged at most (30 s)


@dataclass
class GyroBias:
    params: GyroBiasParams = field(default_factory=GyroBiasParams)
    bias: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])  # rad/s, device frame
    weight: int = 0  # still strides in the running mean (at most params.memory)
    updates: int = 0  # still strides taken

    def update(self, gyro: np.ndarray) -> None:
        """Take a still stride's gyro samples [n, 3]."""
        self.weight = min(self.weight + 1, self.params.memory)
        b = np.asarray(self.bias)
        self.bias = (b + (gyro.mean(axis=0) - b) / self.weight).tolist()
        self.updates += 1

    def state_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> GyroBias:
        return cls(
            params=GyroBiasParams(**state["params"]),
            bias=[float(v) for v in state["bias"]],
            weight=int(state["weight"]),
            updates=int(state["updates"]),
        )
