"""An extended Kalman filter over (x, y, heading, heading-rate bias) between position fixes.

Driven stride by stride by the model's polar displacements (dl, dpsi), as `core.integrate`
is: psi' = psi + dpsi - b dt; x' = x + dl cos psi'; y' = y + dl sin psi'. Where no fix ever
comes its mean is exactly that integration (b stays 0), and its covariance is the honest
uncertainty of the dead reckoning: it grows with each stride by the attachment's measured
stride noise (`StrideNoise`, from cross-validated residuals: docs/uncertainty.md).

Frames: until a session's first fix its poses are in the local frame (the start is the
origin, its heading 0, both known exactly). A fix puts them in the app's world frame: the
first one sets the position, and the heading, unknown until then, is found from the walk
between two fixes (the angle between the dead-reckoned and the fixed displacement, once they
are `ALIGN_M` apart) or from a fix's own heading. Until that alignment every pose's
covariance holds the unknown heading (a circle growing with the distance walked). A fix
whose innovation lies beyond the gate is rejected and counted, never applied.

Written with plain floats: a stride is a few dozen multiplications, where numpy's per-call
cost would be the whole cost (the stream path runs it for every device ten times a second).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

GATE = 13.82  # squared Mahalanobis distance of a position fix: chi-square, 2 dof, p = 0.999
ALIGN_M = 5.0  # walked between two fixes before the heading is taken from them
UNALIGNED_VAR = math.pi**2  # heading variance while the world heading is unknown (rad^2)
ALIGN_WALK_REL = 0.05  # the dead reckoning's error over an alignment walk, per metre walked


@dataclass(frozen=True)
class StrideNoise:
    """Per-stride noise of an attachment's model: length (relative and absolute, m), heading
    (rad per stride, a random walk) and the heading-rate bias (initial rad/s, random walk
    rad/s per stride)."""

    length_rel: float = 0.1
    length_abs: float = 0.005
    heading: float = 0.003
    bias0: float = 0.002
    bias_walk: float = 1e-5


@dataclass(frozen=True)
class Fix:
    """A position in the world frame (metres east, north of the app's origin) at device time
    t, with its 1-sigma radius; optionally a heading (rad CCW from east) and its sigma."""

    t: float
    x: float
    y: float
    sigma_m: float
    heading: float | None = None
    sigma_heading: float | None = None


def _rot(cov: list[float], c: float, s: float) -> list[float]:
    """The 2x2 block [cxx, cxy, cyy] turned by the rotation (c, s)."""
    xx, xy, yy = cov
    return [
        c * c * xx - 2 * c * s * xy + s * s * yy,
        c * s * (xx - yy) + (c * c - s * s) * xy,
        s * s * xx + 2 * c * s * xy + c * c * yy,
    ]


@dataclass
class PoseFilter:
    """Mean (x, y, psi, b) and its 4x4 covariance P (row-major), the frame and fix counts."""

    x: float = 0.0
    y: float = 0.0
    psi: float = 0.0
    b: float = 0.0
    P: list[float] = field(default_factory=lambda: [0.0] * 16)
    frame: str = "local"
    aligned: bool = True  # the heading is known in the current frame
    anchor: list[float] | None = None  # (x, y) of the first world fix, before alignment
    walked: float = 0.0  # dead-reckoned distance since the anchor
    used: int = 0
    rejected: int = 0
    started: bool = False  # the bias prior is in P (set at the first stride)

    def step(self, dl: float, dpsi: float, dt: float, noise: StrideNoise, moving: bool) -> None:
        """One stride. A still stride (dl = dpsi = 0) adds no length or heading noise."""
        if not self.started:
            self.P[15] += noise.bias0**2
            self.started = True
        psi = self.psi + dpsi - self.b * dt
        c, s = math.cos(psi), math.sin(psi)
        P = self.P
        # F = I except: x_psi = -dl s, x_b = dl s dt, y_psi = dl c, y_b = -dl c dt, psi_b = -dt
        fx = (-dl * s, dl * s * dt)
        fy = (dl * c, -dl * c * dt)
        rows = [
            [P[0] + fx[0] * P[8] + fx[1] * P[12], P[1] + fx[0] * P[9] + fx[1] * P[13],
             P[2] + fx[0] * P[10] + fx[1] * P[14], P[3] + fx[0] * P[11] + fx[1] * P[15]],
            [P[4] + fy[0] * P[8] + fy[1] * P[12], P[5] + fy[0] * P[9] + fy[1] * P[13],
             P[6] + fy[0] * P[10] + fy[1] * P[14], P[7] + fy[0] * P[11] + fy[1] * P[15]],
            [P[8] - dt * P[12], P[9] - dt * P[13], P[10] - dt * P[14], P[11] - dt * P[15]],
            [P[12], P[13], P[14], P[15]],
        ]  # fmt: skip
        F = [[1.0, 0.0, fx[0], fx[1]], [0.0, 1.0, fy[0], fy[1]], [0.0, 0.0, 1.0, -dt],
             [0.0, 0.0, 0.0, 1.0]]  # fmt: skip
        Q = [0.0] * 16
        if moving:
            var_l = (noise.length_rel * dl) ** 2 + noise.length_abs**2
            var_h = noise.heading**2
            g_l = (c, s, 0.0, 0.0)
            g_h = (-dl * s, dl * c, 1.0, 0.0)
            for i in range(3):
                for j in range(3):
                    Q[4 * i + j] = g_l[i] * g_l[j] * var_l + g_h[i] * g_h[j] * var_h
        Q[15] = noise.bias_walk**2
        self.P = [
            sum(rows[i][k] * F[j][k] for k in range(4)) + Q[4 * i + j]
            for i in range(4)
            for j in range(4)
        ]
        self.walked += abs(dl)
        self.x, self.y, self.psi = self.x + dl * c, self.y + dl * s, psi

    def fix(self, f: Fix) -> bool:
        """Apply a fix; False where the gate rejected it (counted)."""
        r = f.sigma_m**2
        if self.frame == "local" or not self.aligned:
            if self.frame == "world" and self._displaced(f):
                self._align_by_walk(f)  # then updated as any fix, below
            else:
                # The world frame begins here (or begins again: the heading is still
                # unknown): the position is the fix's, the heading's variance the unknown's.
                self._anchor(f)
                if f.heading is not None:
                    self._align_heading(f.heading, f.sigma_heading or 0.1)
                self.used += 1
                return True
        if not self._update_position(f.x, f.y, r):
            self.rejected += 1
            return False
        if f.heading is not None:
            self._update_heading(f.heading, (f.sigma_heading or 0.1) ** 2)
        self.used += 1
        return True

    def _anchor(self, f: Fix) -> None:
        bias_var = self.P[15]
        self.P = [0.0] * 16
        self.P[0] = self.P[5] = f.sigma_m**2
        self.P[10], self.P[15] = UNALIGNED_VAR, bias_var
        self.frame, self.x, self.y = "world", f.x, f.y
        self.aligned, self.anchor, self.walked = False, [f.x, f.y], 0.0

    def _displaced(self, f: Fix) -> bool:
        """Whether the walk since the anchor and the fix's offset from it are both long
        enough to give the heading."""
        assert self.anchor is not None
        ax, ay = self.anchor
        far = max(ALIGN_M, 3.0 * f.sigma_m)
        return math.hypot(self.x - ax, self.y - ay) >= far and math.hypot(f.x - ax, f.y - ay) >= far

    def _align_heading(self, heading: float, sigma: float) -> None:
        self.psi += (heading - self.psi + math.pi) % (2 * math.pi) - math.pi
        self.P[10] = sigma**2
        self.aligned, self.anchor = True, None

    def _align_by_walk(self, f: Fix) -> None:
        """Turn the track since the anchor about it so that its displacement points at the
        fix; the heading's variance from both fixes' and the walk's errors over the distance."""
        assert self.anchor is not None
        ax, ay = self.anchor
        vx, vy, ux, uy = self.x - ax, self.y - ay, f.x - ax, f.y - ay
        d = math.atan2(uy, ux) - math.atan2(vy, vx)
        c, s = math.cos(d), math.sin(d)
        self.x, self.y, self.psi = ax + c * vx - s * vy, ay + s * vx + c * vy, self.psi + d
        walk_var = (ALIGN_WALK_REL * self.walked) ** 2  # the dead reckoning's own error
        pos_var = f.sigma_m**2 + walk_var  # the anchor's error and the walk's
        heading_var = (2 * f.sigma_m**2 + walk_var) / (ux * ux + uy * uy)
        bias_var = self.P[15]
        self.P = [0.0] * 16
        self.P[0] = self.P[5] = pos_var
        self.P[10], self.P[15] = heading_var, bias_var
        self.aligned, self.anchor = True, None

    def _update_position(self, zx: float, zy: float, r: float) -> bool:
        P = self.P
        ix, iy = zx - self.x, zy - self.y
        sxx, sxy, syy = P[0] + r, P[1], P[5] + r
        det = sxx * syy - sxy * sxy
        if det <= 0:
            return False
        ixx, ixy, iyy = syy / det, -sxy / det, sxx / det  # S^-1
        if ix * (ixx * ix + ixy * iy) + iy * (ixy * ix + iyy * iy) > GATE:
            return False
        # K = P H^T S^-1 with H picking x, y: columns 0 and 1 of P.
        K = [
            (P[4 * i] * ixx + P[4 * i + 1] * ixy, P[4 * i] * ixy + P[4 * i + 1] * iyy)
            for i in range(4)
        ]
        mean = [self.x, self.y, self.psi, self.b]
        mean = [mean[i] + K[i][0] * ix + K[i][1] * iy for i in range(4)]
        self.x, self.y, self.psi, self.b = mean
        # Joseph-free form P - K H P (P symmetric): K [row 0; row 1] of P.
        self.P = [
            P[4 * i + j] - K[i][0] * P[j] - K[i][1] * P[4 + j] for i in range(4) for j in range(4)
        ]
        return True

    def _update_heading(self, z: float, r: float) -> None:
        P = self.P
        inn = (z - self.psi + math.pi) % (2 * math.pi) - math.pi
        s = P[10] + r
        K = [P[4 * i + 2] / s for i in range(4)]
        self.x, self.y, self.psi, self.b = (
            self.x + K[0] * inn, self.y + K[1] * inn, self.psi + K[2] * inn, self.b + K[3] * inn
        )  # fmt: skip
        self.P = [P[4 * i + j] - K[i] * P[8 + j] for i in range(4) for j in range(4)]

    def cov(self) -> tuple[float, float, float]:
        """The position covariance (cxx, cxy, cyy), m^2."""
        return self.P[0], self.P[1], self.P[5]

    def sigma_heading(self) -> float:
        return math.sqrt(max(self.P[10], 0.0))

    def state_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> PoseFilter:
        return cls(**{**state, "P": list(state["P"])})
