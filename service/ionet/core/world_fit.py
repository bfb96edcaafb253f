"""The world frame before the heading is known: a rigid fit of the dead reckoning onto fixes.

After a session's first fix the track must be placed in the app's world frame, but one fix
gives no direction. Each fix pairs the dead-reckoned position at its time (in the frame the
walk had before it) with the fixed one; the rotation and translation that best map the
former onto the latter (weighted least squares, the 2-D Procrustes solution) place the track,
and the rotation's variance, sigma^2 / sum(|u|^2 / sigma_i^2) over the pairs' offsets u from
their centroid, says how well: with one fix it is unknown, with fixes spread over a walk it
shrinks. The filter (core.filter) takes the heading as known once it is under `ALIGNED_RAD`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

ALIGNED_RAD = 0.2  # the fitted rotation's 1-sigma under which the heading counts as known
UNKNOWN_VAR = math.pi**2  # the rotation's variance while one fix is all there is (rad^2)


@dataclass
class WorldFit:
    """Pairs (dead-reckoned x, y; fixed x, y; sigma) and the fit they give: turn `angle`
    about the dead reckoning's weighted centroid, then move it onto the fixes'."""

    pairs: list[list[float]] = field(default_factory=list)
    angle: float = 0.0
    var: float = UNKNOWN_VAR  # the angle's variance
    local_c: list[float] = field(default_factory=lambda: [0.0, 0.0])
    world_c: list[float] = field(default_factory=lambda: [0.0, 0.0])
    centre_var: float = 0.0  # the centroids' position variance (m^2)

    def add(self, rx: float, ry: float, fx: float, fy: float, sigma: float) -> None:
        self.pairs.append([rx, ry, fx, fy, sigma])
        w = [1.0 / p[4] ** 2 for p in self.pairs]
        total = sum(w)
        lc = [sum(wi * p[k] for wi, p in zip(w, self.pairs, strict=True)) / total for k in (0, 1)]
        wc = [sum(wi * p[k] for wi, p in zip(w, self.pairs, strict=True)) / total for k in (2, 3)]
        cross = dot = spread = 0.0
        for wi, (lx, ly, gx, gy, _) in zip(w, self.pairs, strict=True):
            ux, uy, vx, vy = lx - lc[0], ly - lc[1], gx - wc[0], gy - wc[1]
            cross += wi * (ux * vy - uy * vx)
            dot += wi * (ux * vx + uy * vy)
            spread += wi * (ux * ux + uy * uy)
        if len(self.pairs) > 1 and spread > 0.0:
            self.angle = math.atan2(cross, dot)
            self.var = min(1.0 / spread, UNKNOWN_VAR)
        self.local_c, self.world_c, self.centre_var = lc, wc, 1.0 / total

    def place(self, rx: float, ry: float) -> tuple[float, float, float]:
        """A dead-reckoned position in the world frame, and its variance (m^2): the centroid's
        and the rotation's over the distance from it."""
        c, s = math.cos(self.angle), math.sin(self.angle)
        ux, uy = rx - self.local_c[0], ry - self.local_c[1]
        x, y = self.world_c[0] + c * ux - s * uy, self.world_c[1] + s * ux + c * uy
        return x, y, self.centre_var + (ux * ux + uy * uy) * self.var
