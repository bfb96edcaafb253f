"""An extended Kalman filter over (x, y, heading, heading-rate bias) between position fixes.

Driven stride by stride by the model's polar displacements (dl, dpsi), as `core.integrate`
is: psi' = psi + dpsi - b dt; x' = x + dl cos psi'; y' = y + dl sin psi'. Where no fix ever
comes its mean is exactly that integration (b stays 0), and its covariance is the honest
uncertainty of the dead reckoning: it grows with each stride by the attachment's measured
stride noise (`StrideNoise`, from cross-validated residuals: docs/uncertainty.md).

Frames: until a session's first fix its poses are in the local frame (the start is the
origin, its heading 0, both known exactly). A fix puts them in the app's world frame: the
first one sets the position; the heading, unknown until then, comes from the dead reckoning
fitted onto every fix so far (core.world_fit: a rotation known once its sigma is under
0.2 rad) or from a fix's own heading. Until then each pose's covariance holds the fit's
uncertainty (with one fix, stretching across the direction walked by the distance). From
then on a fix whose innovation lies beyond the gate is rejected and counted, never applied.

Written with plain floats: a stride is a few dozen multiplications, where numpy's per-call
cost would be the whole cost (the stream path runs it for every device ten times a second).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

from ionet.core.world_fit import ALIGNED_RAD, WorldFit

GATE = 13.82  # squared Mahalanobis distance of a position fix: chi-square, 2 dof, p = 0.999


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
    # Until it is (world frame): the dead reckoning in the frame it had before the first fix
    # (x, y, psi) and its fit onto the fixes so far.
    raw: list[float] | None = None
    fit: WorldFit | None = None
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
        if self.raw is not None:
            rx, ry, rpsi = self.raw
            rpsi += dpsi - self.b * dt
            self.raw = [rx + dl * math.cos(rpsi), ry + dl * math.sin(rpsi), rpsi]
        self.x, self.y, self.psi = self.x + dl * c, self.y + dl * s, psi

    def fix(self, f: Fix) -> bool:
        """Apply a fix; False where the gate rejected it (counted)."""
        if self.frame == "local" or not self.aligned:
            self._place(f)
            self.used += 1
            return True
        if not self._update_position(f.x, f.y, f.sigma_m**2):
            self.rejected += 1
            return False
        if f.heading is not None:
            self._update_heading(f.heading, (f.sigma_heading or 0.1) ** 2)
        self.used += 1
        return True

    def _place(self, f: Fix) -> None:
        """Before the heading is known: the dead reckoning fitted onto every fix so far
        (core.world_fit), the heading taken as known once the fit's rotation is good."""
        if self.raw is None or self.fit is None:  # the first fix: the world frame begins
            self.raw, self.fit, self.frame = [self.x, self.y, self.psi], WorldFit(), "world"
            self.aligned = False
        rx, ry, rpsi = self.raw
        self.fit.add(rx, ry, f.x, f.y, f.sigma_m)
        if f.heading is not None:
            turn = f.heading - rpsi
            self.fit.angle = (turn + math.pi) % (2 * math.pi) - math.pi
            self.fit.var = (f.sigma_heading or 0.1) ** 2
        self.x, self.y, pos_var = self.fit.place(rx, ry)
        self.psi = rpsi + self.fit.angle
        bias_var = self.P[15]
        self.P = [0.0] * 16
        self.P[0] = self.P[5] = pos_var
        self.P[10], self.P[15] = self.fit.var, bias_var
        if self.fit.var <= ALIGNED_RAD**2:
            self.aligned, self.raw, self.fit = True, None, None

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
        fit = state.get("fit")
        return cls(**{**state, "P": list(state["P"]), "fit": fit and WorldFit(**fit)})
