"""The world frame before the heading is known: a rigid fit of the dead reckoning onto fixes.

After a session's first fix the track must be placed in the app's world frame, but one fix
gives no direction. Each fix pairs the dead-reckoned position at its time (in the frame the
walk had before it) with the fixed one; the rotation and translation that best map the
former onto the latter (weighted least squares, the 2-D Procrustes solution) place the track,
and the rotation's variance, sigma^2 / sum(|u|^2 / sigma_i^2) over the pairs' offsets u from
their centroid, says how well: with one fix it is unknown, with fixes spread over a walk it
shrinks. Where the pairs disagree with a rigid fit by more than their sigmas say (the dead
reckoning drifted between the fixes), both variances are scaled by the fit's reduced
chi-square (with 2 fixes its one degree of freedom sees the distances disagree).

`place` gives the least-squares (minimum mean-square error) position under that uncertainty,
not the position at the fitted angle: a point r from the centroid turned by an angle error
theta ~ N(0, var) lands at r (cos theta, sin theta) about the fitted direction, whose mean is
exp(-var / 2) r along it. With one fix (the angle unknown) that is the fix itself, with the
distance walked as its spread: the walker is somewhere on a circle of that radius, and its
centre is the nearest guess. The covariance is the same angle error's, exactly (not a tangent
line's): narrow along the radius, r^2 (1 - exp(-2 var)) / 2 across it. The filter
(core.filter) takes the heading as known once its sigma is under `ALIGNED_RAD`.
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
        self.local_c, self.world_c, misfit = lc, wc, 1.0
        if len(self.pairs) > 1 and spread > 0.0:
            self.angle = math.atan2(cross, dot)
            misfit = self._misfit(w)
            self.var = min(misfit / spread, UNKNOWN_VAR)
        self.centre_var = misfit / total

    def _misfit(self, w: list[float]) -> float:
        """The fit's reduced chi-square (2n observations, 3 parameters), at least 1."""
        chi2 = 0.0
        for wi, (lx, ly, gx, gy, _) in zip(w, self.pairs, strict=True):
            px, py = self._turned(lx, ly)
            chi2 += wi * ((gx - self.world_c[0] - px) ** 2 + (gy - self.world_c[1] - py) ** 2)
        return max(1.0, chi2 / (2 * len(self.pairs) - 3))

    def _turned(self, rx: float, ry: float) -> tuple[float, float]:
        """A dead-reckoned position's offset from the local centroid, turned by the angle."""
        c, s = math.cos(self.angle), math.sin(self.angle)
        ux, uy = rx - self.local_c[0], ry - self.local_c[1]
        return c * ux - s * uy, s * ux + c * uy

    def place(self, rx: float, ry: float) -> tuple[float, float, tuple[float, float, float]]:
        """A dead-reckoned position in the world frame (the mean over the angle's error) and
        its covariance (cxx, cxy, cyy), m^2: the centroid's and the angle error's."""
        wx, wy = self._turned(rx, ry)
        r2, v = wx * wx + wy * wy, self.var
        k, k4 = math.exp(-v / 2), math.exp(-2 * v)  # E cos(theta), E cos(2 theta)
        along = r2 * ((1 + k4) / 2 - k * k)  # r^2 var(cos theta)
        across = r2 * (1 - k4) / 2  # r^2 var(sin theta)
        r = math.sqrt(r2)
        ex, ey = (wx / r, wy / r) if r > 0 else (1.0, 0.0)
        cv = self.centre_var
        cov = (
            cv + along * ex * ex + across * ey * ey,
            (along - across) * ex * ey,
            cv + along * ey * ey + across * ex * ex,
        )
        return self.world_c[0] + k * wx, self.world_c[1] + k * wy, cov
