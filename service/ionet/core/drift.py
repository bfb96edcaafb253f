"""Heading drift elimination against a building's dominant directions (a PDR technique).

Corridors, shop fronts and platforms run along a few directions 90 deg apart, and people walk
straight along them. While the walker goes straight (1 s mean headings within
`straight_deg` over `span` strides, at least `min_travel_m` covered) and the heading is within
`capture_deg` of a dominant direction, a fraction `gain` of the difference is taken off the
heading each stride. The directions are anchored on the first straight stretch, so no map or
compass is needed; straight stretches far from every dominant direction are left alone.

It runs stride by stride on the (dl, dpsi) stream, so a stream cut into any chunks gives
bit-identical headings to one batch; its state is a few floats and two short lists.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class DriftParams:
    span: int = 30  # strides (3 s) a straight stretch must last
    smooth: int = 10  # strides (1 s, about one gait cycle) per heading mean
    straight_deg: float = 8.0
    min_travel_m: float = 1.5
    capture_deg: float = 15.0
    gain: float = 0.05
    grid_deg: float = 90.0


@dataclass
class DriftEliminator:
    params: DriftParams = field(default_factory=DriftParams)
    psi: float = 0.0  # own running (corrected) heading; only differences matter
    anchor: float | None = None
    headings: list[float] = field(default_factory=list)
    lengths: list[float] = field(default_factory=list)
    corrections: int = 0

    def _straight_mean(self) -> float | None:
        p = self.params
        if len(self.headings) < p.span or sum(self.lengths) < p.min_travel_m:
            return None
        sums = [0.0]
        for h in self.headings:
            sums.append(sums[-1] + h)
        means = [(sums[i + p.smooth] - sums[i]) / p.smooth for i in range(p.span - p.smooth + 1)]
        if max(means) - min(means) > math.radians(p.straight_deg):
            return None
        return sums[-1] / p.span

    def step(self, dl: np.ndarray, dpsi: np.ndarray, active: Sequence[bool]) -> np.ndarray:
        """Corrected dpsi [K] for consecutive strides; inactive strides pass unchanged."""
        p = self.params
        grid, capture = math.radians(p.grid_deg), math.radians(p.capture_deg)
        out = np.array(dpsi, dtype=np.float64)
        for k in range(len(out)):
            if not active[k]:
                continue
            d = float(out[k])
            psi = self.psi + d
            self.headings.append(psi)
            self.lengths.append(abs(float(dl[k])))
            if len(self.headings) > p.span:
                del self.headings[0], self.lengths[0]
            mean = self._straight_mean()
            if mean is not None:
                if self.anchor is None:
                    self.anchor = mean
                err = (mean - self.anchor + grid / 2) % grid - grid / 2
                if abs(err) < capture:
                    fix = p.gain * err
                    psi -= fix
                    out[k] = d - fix
                    self.headings = [h - fix for h in self.headings]
                    self.corrections += 1
            self.psi = psi
        return out

    def state_dict(self) -> dict[str, Any]:
        # Built by hand: asdict deep-copies each of the float lists' items, at every checkpoint.
        return {
            "params": asdict(self.params),
            "psi": self.psi,
            "anchor": self.anchor,
            "headings": list(self.headings),
            "lengths": list(self.lengths),
            "corrections": self.corrections,
        }

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> DriftEliminator:
        s = dict(state)
        return cls(**{**s, "params": DriftParams(**s["params"])})
