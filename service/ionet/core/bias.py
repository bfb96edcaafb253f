"""Gyro bias estimated while the phone is still, subtracted before windowing.

A phone gyro's bias (up to ~40 mrad/s on these datasets, about 2 deg/s) is integrated into the
heading, the main error of long walks. While the phone is truly still the gyro reads its bias
alone, so the stream is cut into blocks of `block` grid samples (1 s) and a block counts as
still when the phone neither shakes nor turns:

* the magnitude of the specific force varies little (std under `acc_std`): no steps, no
  handling;
* the gyro varies little (the root of the summed per-axis variances under `gyro_std`): no
  tremor, no swinging;
* the mean rotation is below `max_rate`: a smooth turn (a trolley, a chair) is not a bias.

Each still block's mean gyro joins a running mean over at most `memory` still blocks, so the
estimate follows a bias that wanders with temperature. Samples get the estimate as of the
block before theirs: it is causal, and because blocks are counted on the grid (restarting at
each segment) and every block's statistics come from the same contiguous 100 samples, a stream
cut into any chunks gives bit-identical estimates to one batch.
"""

from __future__ import annotations

from dataclasses import InitVar, asdict, dataclass, field
from typing import Any

import numpy as np

from ionet.core.packed import pack, unpack


@dataclass(frozen=True)
class GyroBiasParams:
    block: int = 100  # grid samples per stillness test (1 s at 100 Hz)
    acc_std: float = 0.05  # m/s^2
    gyro_std: float = 0.02  # rad/s
    max_rate: float = 0.06  # rad/s
    memory: int = 30  # still blocks averaged at most


# Named detectors cross-validation compares. "rest": the phone truly still for 1 s (the
# thresholds sit under every walking block of OxIOD, ADVIO and RIDI and above a phone at rest
# on a trolley or in a standing walker's hand; docs/crossval.md). "short": near-still half
# seconds with twice the tolerance, the cheap online variant for walks that never stop.
DETECTORS: dict[str, GyroBiasParams] = {
    "rest": GyroBiasParams(),
    "short": GyroBiasParams(block=50, acc_std=0.1, gyro_std=0.04),
}


@dataclass
class GyroBias:
    params: GyroBiasParams = field(default_factory=GyroBiasParams)
    bias: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])  # rad/s, device frame
    weight: int = 0  # still blocks in the running mean (at most params.memory)
    pending: InitVar[np.ndarray | None] = None  # the open block's samples [n, 6]
    updates: int = 0  # still blocks taken

    def __post_init__(self, pending: np.ndarray | None) -> None:
        # The open block fills one contiguous buffer in place: no array per frame, and its
        # statistics never see how it was chunked.
        self._block = np.empty((self.params.block, 6))
        self._fill = 0
        if pending is not None and len(pending):
            self._block[: len(pending)] = pending
            self._fill = len(pending)

    def restart(self) -> None:
        """A gap: the open block is dropped, the estimate kept (it belongs to the device)."""
        self._fill = 0

    def still(self, block: np.ndarray) -> bool:
        p = self.params
        acc, gyro = np.linalg.norm(block[:, :3], axis=1), block[:, 3:6]
        mean = gyro.mean(axis=0)
        return bool(
            acc.std() < p.acc_std
            and np.sqrt(gyro.var(axis=0).sum()) < p.gyro_std
            and np.linalg.norm(mean) < p.max_rate
        )

    def push(self, x: np.ndarray) -> np.ndarray:
        """[M, 3] bias to subtract from the gyro columns of grid samples x [M, 6]."""
        x = np.asarray(x, dtype=np.float64)
        out = np.empty((len(x), 3))
        i, n = 0, self.params.block
        while i < len(x):
            take = min(n - self._fill, len(x) - i)
            out[i : i + take] = self.bias
            self._block[self._fill : self._fill + take] = x[i : i + take]
            self._fill += take
            i += take
            if self._fill == n:
                self._close(self._block)
                self._fill = 0
        return out

    def _close(self, block: np.ndarray) -> None:
        if not (np.isfinite(block).all() and self.still(block)):
            return
        self.weight = min(self.weight + 1, self.params.memory)
        b = np.asarray(self.bias)
        self.bias = (b + (block[:, 3:6].mean(axis=0) - b) / self.weight).tolist()
        self.updates += 1

    def state_dict(self) -> dict[str, Any]:
        return {
            "params": asdict(self.params),
            "bias": list(self.bias),
            "weight": self.weight,
            "pending": pack(self._block[: self._fill]),
            "updates": self.updates,
        }

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> GyroBias:
        return cls(
            params=GyroBiasParams(**state["params"]),
            bias=[float(v) for v in state["bias"]],
            weight=int(state["weight"]),
            pending=unpack(state["pending"], 6),
            updates=int(state["updates"]),
        )
