"""Polar displacements (dl, dpsi) back to poses (x, y, psi): the paper's Cartesian projection.

psi_k = psi_{k-1} + dpsi_k ;  x_k = x_{k-1} + dl_k cos psi_k ;  y_k = y_{k-1} + dl_k sin psi_k
(psi counter-clockwise from +x, radians, not wrapped so that turns accumulate).
"""

from __future__ import annotations

import itertools
import operator
from collections.abc import Iterable
from dataclasses import asdict, dataclass

import numpy as np


@dataclass
class Trajectory:
    """Poses at times t [K]: xy [K,2] metres, psi [K] radians."""

    t: np.ndarray
    xy: np.ndarray
    psi: np.ndarray

    def __len__(self) -> int:
        return len(self.t)


def running_sum(start: float, steps: Iterable[float]) -> list[float]:
    """start + steps[0], then + steps[1], ...: added left to right, so splitting `steps` into
    chunks (a stream) gives bit-identical sums to one call (a batch). In Python floats: a
    stream adds one or two steps at a time, where numpy's per-call cost is the whole cost."""
    return list(itertools.accumulate(steps, operator.add, initial=start))[1:]


@dataclass
class Integrator:
    """Running pose; small and serialisable (`asdict`) so a session can be resumed."""

    x: float = 0.0
    y: float = 0.0
    psi: float = 0.0

    def step(self, dl: np.ndarray, dpsi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Apply consecutive displacements; returns xy [K,2] and psi [K] after each one."""
        dl = np.asarray(dl, dtype=np.float64).reshape(-1)
        psi = np.array(running_sum(self.psi, np.asarray(dpsi, dtype=np.float64).tolist()))
        xy = np.empty((len(dl), 2))
        xy[:, 0] = running_sum(self.x, (dl * np.cos(psi)).tolist())
        xy[:, 1] = running_sum(self.y, (dl * np.sin(psi)).tolist())
        if len(dl):
            self.x, self.y, self.psi = float(xy[-1, 0]), float(xy[-1, 1]), float(psi[-1])
        return xy, psi

    def state_dict(self) -> dict[str, float]:
        return asdict(self)


def integrate(
    t: np.ndarray,
    dl: np.ndarray,
    dpsi: np.ndarray,
    x0: float = 0.0,
    y0: float = 0.0,
    psi0: float = 0.0,
) -> Trajectory:
    """Batch integration; identical to feeding the same displacements to an `Integrator`."""
    xy, psi = Integrator(x0, y0, psi0).step(dl, dpsi)
    return Trajectory(t=np.asarray(t, dtype=np.float64), xy=xy, psi=psi)
