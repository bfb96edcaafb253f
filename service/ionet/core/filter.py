"""An extended Kalman filter over (x, y, heading, heading-rate bias, length scale) between
position fixes.

Driven stride by stride by the model's polar displacements (dl, dpsi), as `core.integrate`
is: psi' = psi + dpsi - b dt; x' = x + s dl cos psi'; y' = y + s dl sin psi'. The scale s
is the walker's stride length against the model's (a user the model never saw walks longer
or shorter strides than it says), 1 with a prior sigma, learned from fixes like the bias.
Where no fix ever comes its mean is exactly that integration (b stays 0, s 1), and its
covariance is the honest
uncertainty of the dead reckoning: it grows with each stride by the attachment's measured
stride noise (`StrideNoise`, from cross-validated residuals: docs/uncertainty.md).

Frames: until a session's first fix its poses are in the local frame (the start is the
origin, its heading 0, both known exactly). A fix puts them in the app's world frame: the
first one sets the position; the heading, unknown until then, comes from the dead reckoning
fitted onto every fix so far (core.world_fit: a rotation known once its sigma is under
0.2 rad) or from a fix's own heading. Until then each pose is the fit's placement of the dead
reckoning (its mean over the rotation's error: with one fix, the fix itself, a circle of the
distance walked around it), its covariance the fit's plus what the dead reckoning added
since the last fix. From then on a fix whose innovation lies beyond the gate is rejected and
counted, never applied.

Written with plain floats: a stride is a few dozen multiplications, where numpy's per-call
cost would be the whole cost (the stream path runs it for every device ten times a second).
"""

from __future__ import annotations

import bisect
import math
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

from ionet.core.world_fit import ALIGNED_RAD, UNKNOWN_VAR, WorldFit

GATE = 13.82  # squared Mahalanobis distance of a position fix: chi-square, 2 dof, p = 0.999
N = 5  # the state: x, y, psi, b, s; P is N x N, row-major
X, Y, PSI, B, S = range(N)


@dataclass(frozen=True)
class StrideNoise:
    """Per-stride noise of an attachment's model: length (relative and absolute, m), heading
    (rad per stride, a random walk), the heading-rate bias (initial rad/s, random walk rad/s
    per stride) and the length scale's initial sigma (relative: 0.1 is a walker 10 % off);
    and the factor on the smoothed covariance (core.smoother: the smoother's is calibrated
    apart, its errors being correlated over the strides the noise takes as independent)."""

    length_rel: float = 0.1
    length_abs: float = 0.005
    heading: float = 0.003
    bias0: float = 0.002
    bias_walk: float = 1e-5
    scale0: float = 0.0
    smoothed_scale: float = 1.0


def stride_noise_of(manifest: dict[str, Any]) -> defaultdict[str, StrideNoise]:
    """Each attachment's stride noise from a manifest's `uncertainty` block (the defaults for
    an attachment it does not name)."""
    noise = (manifest.get("uncertainty") or {}).get("attachments", {})
    return defaultdict(StrideNoise, {a: StrideNoise(**v) for a, v in noise.items()})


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


def _propagate(
    P: list[float], ex: tuple[float, float, float], ey: tuple[float, float, float], dt: float
) -> list[float]:
    """F P F' of one stride, F = I + E: E moves x by ex and y by ey per (psi, b, s) and psi
    by -dt per b. Only the upper triangle is computed, then mirrored (P stays symmetric):
    written out, a stride is a third of the loops' operations."""
    rx, ry, rp, rb, rs = (P[N * i : N * i + N] for i in range(N))
    # Rows x, y, psi of A = F P (rows b and s are P's).
    ax = [rx[k] + ex[0] * rp[k] + ex[1] * rb[k] + ex[2] * rs[k] for k in range(N)]
    ay = [ry[k] + ey[0] * rp[k] + ey[1] * rb[k] + ey[2] * rs[k] for k in range(N)]
    ap = [rp[k] - dt * rb[k] for k in range(N)]
    # A F', entry (i, j) for j >= i.
    xx = ax[X] + ex[0] * ax[PSI] + ex[1] * ax[B] + ex[2] * ax[S]
    xy = ax[Y] + ey[0] * ax[PSI] + ey[1] * ax[B] + ey[2] * ax[S]
    yy = ay[Y] + ey[0] * ay[PSI] + ey[1] * ay[B] + ey[2] * ay[S]
    xp, yp, pp = ax[PSI] - dt * ax[B], ay[PSI] - dt * ay[B], ap[PSI] - dt * ap[B]
    xb, yb, pb, bb = ax[B], ay[B], ap[B], rb[B]
    xs, ys, ps, bs, ss = ax[S], ay[S], ap[S], rb[S], rs[S]
    return [
        xx, xy, xp, xb, xs,
        xy, yy, yp, yb, ys,
        xp, yp, pp, pb, ps,
        xb, yb, pb, bb, bs,
        xs, ys, ps, bs, ss,
    ]  # fmt: skip


def _stride_cov(
    P: list[float],
    dl: float,
    L: float,
    c: float,
    sn: float,
    dt: float,
    noise: StrideNoise,
    moving: bool,
) -> list[float]:
    """A covariance after one stride of length L (the model's dl times the scale) along the
    new heading (c, sn) = (cos, sin): F P F' plus the stride's noise (none for a still one)."""
    out = _propagate(P, (-L * sn, L * sn * dt, dl * c), (L * c, -L * c * dt, dl * sn), dt)
    if moving:
        var_l = (noise.length_rel * dl) ** 2 + noise.length_abs**2
        var_h = noise.heading**2
        g_l = (c, sn, 0.0)
        g_h = (-L * sn, L * c, 1.0)
        for i in range(3):
            for j in range(i, 3):
                q = g_l[i] * g_l[j] * var_l + g_h[i] * g_h[j] * var_h
                out[N * i + j] += q
                if j != i:
                    out[N * j + i] += q
    out[N * B + B] += noise.bias_walk**2
    return out


@dataclass
class PoseFilter:
    """Mean (x, y, psi, b, s) and its covariance P (N x N, row-major), the frame and fix
    counts."""

    x: float = 0.0
    y: float = 0.0
    psi: float = 0.0
    b: float = 0.0
    P: list[float] = field(default_factory=lambda: [0.0] * N * N)
    frame: str = "local"
    aligned: bool = True  # the heading is known in the current frame
    # Until it is (world frame): the dead reckoning in the frame it had before the first fix
    # (x, y, psi) and its fit onto the fixes so far.
    raw: list[float] | None = None
    fit: WorldFit | None = None
    used: int = 0
    rejected: int = 0
    started: bool = False  # the bias and scale priors are in P (set at the first stride)
    s: float = 1.0
    # While placed by the fit: the covariance (as P) of what the dead reckoning added since
    # the last fix, from the bias's and the scale's uncertainty and the strides' noise.
    grown: list[float] = field(default_factory=lambda: [0.0] * N * N)

    def mean(self) -> tuple[float, ...]:
        return self.x, self.y, self.psi, self.b, self.s

    def step(self, dl: float, dpsi: float, dt: float, noise: StrideNoise, moving: bool) -> None:
        """One stride. A still stride (dl = dpsi = 0) adds no length or heading noise."""
        P = self.P
        if not self.started:
            P[N * B + B] += noise.bias0**2
            P[N * S + S] += noise.scale0**2
            self.started = True
        psi = self.psi + dpsi - self.b * dt
        c, sn = math.cos(psi), math.sin(psi)
        L = self.s * dl
        self.P = _stride_cov(P, dl, L, c, sn, dt, noise, moving)
        self.x, self.y, self.psi = self.x + L * c, self.y + L * sn, psi
        if self.raw is not None and self.fit is not None:
            rx, ry, rpsi = self.raw
            rpsi += dpsi - self.b * dt
            self.raw = [rx + L * math.cos(rpsi), ry + L * math.sin(rpsi), rpsi]
            self.grown = _stride_cov(self.grown, dl, L, c, sn, dt, noise, moving)
            self._placed()

    def _placed(self) -> None:
        """The mean and the position's covariance where the fit places the dead reckoning."""
        assert self.raw is not None and self.fit is not None
        self.x, self.y, (cxx, cxy, cyy) = self.fit.place(self.raw[0], self.raw[1])
        g, P = self.grown, self.P
        P[N * X + X], P[N * Y + Y] = cxx + g[N * X + X], cyy + g[N * Y + Y]
        P[N * X + Y] = P[N * Y + X] = cxy + g[N * X + Y]
        for i in (X, Y):  # the fit's errors are not the heading's, the bias's or the scale's
            for j in (PSI, B, S):
                P[N * i + j] = P[N * j + i] = 0.0

    def set_world(
        self, x: float, y: float, cov: tuple[float, float, float], psi: float, psi_var: float
    ) -> None:
        """Place the mean in the world frame with the position's covariance (cxx, cxy, cyy)
        and the heading's variance independent, keeping the bias's and the scale's."""
        keep = self.P[N * B + B], self.P[N * S + S]
        self.x, self.y, self.psi = x, y, psi
        self.P = [0.0] * (N * N)
        self.P[N * X + X], self.P[N * Y + Y] = cov[0], cov[2]
        self.P[N * X + Y] = self.P[N * Y + X] = cov[1]
        self.P[N * PSI + PSI] = psi_var
        self.P[N * B + B], self.P[N * S + S] = keep
        self.frame = "world"

    def place_by(self, fit: WorldFit) -> None:
        """`set_world` from a fit of the whole dead reckoning onto its fixes (`fit_onto`)."""
        x, y, cov = fit.place(self.x, self.y)
        self.set_world(x, y, cov, self.psi + fit.angle, fit.var)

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
        x, y, cov = self.fit.place(rx, ry)
        self.set_world(x, y, cov, rpsi + self.fit.angle, self.fit.var)
        self.grown = [0.0] * (N * N)
        self.grown[N * B + B], self.grown[N * S + S] = self.P[N * B + B], self.P[N * S + S]
        if self.fit.var <= ALIGNED_RAD**2:
            self.aligned, self.raw, self.fit = True, None, None

    def _update_position(self, zx: float, zy: float, r: float) -> bool:
        P = self.P
        ix, iy = zx - self.x, zy - self.y
        sxx, sxy, syy = P[N * X + X] + r, P[N * X + Y], P[N * Y + Y] + r
        det = sxx * syy - sxy * sxy
        if det <= 0:
            return False
        ixx, ixy, iyy = syy / det, -sxy / det, sxx / det  # S^-1
        if ix * (ixx * ix + ixy * iy) + iy * (ixy * ix + iyy * iy) > GATE:
            return False
        # K = P H^T S^-1 with H picking x, y: columns x and y of P.
        K = [
            (P[N * i + X] * ixx + P[N * i + Y] * ixy, P[N * i + X] * ixy + P[N * i + Y] * iyy)
            for i in range(N)
        ]
        m = [v + K[i][0] * ix + K[i][1] * iy for i, v in enumerate(self.mean())]
        self.x, self.y, self.psi, self.b, self.s = m
        # P - K H P (P symmetric): K times rows x and y of P.
        self.P = [
            P[N * i + j] - K[i][0] * P[N * X + j] - K[i][1] * P[N * Y + j]
            for i in range(N)
            for j in range(N)
        ]
        return True

    def _update_heading(self, z: float, r: float) -> None:
        P = self.P
        inn = (z - self.psi + math.pi) % (2 * math.pi) - math.pi
        k = [P[N * i + PSI] / (P[N * PSI + PSI] + r) for i in range(N)]
        m = [v + k[i] * inn for i, v in enumerate(self.mean())]
        self.x, self.y, self.psi, self.b, self.s = m
        self.P = [P[N * i + j] - k[i] * P[N * PSI + j] for i in range(N) for j in range(N)]

    def cov(self) -> tuple[float, float, float]:
        """The position covariance (cxx, cxy, cyy), m^2."""
        return self.P[N * X + X], self.P[N * X + Y], self.P[N * Y + Y]

    def sigma_heading(self) -> float:
        return math.sqrt(max(self.P[N * PSI + PSI], 0.0))

    def state_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> PoseFilter:
        fit = state.get("fit")
        P = list(state["P"])
        if len(P) == 16:  # saved before the length scale: (x, y, psi, b), scale not learned
            P = [P[4 * i + j] if i < 4 and j < 4 else 0.0 for i in range(N) for j in range(N)]
        return cls(**{**state, "P": P, "fit": fit and WorldFit(**fit)})


def fit_onto(
    t: Sequence[float], xy: Sequence[Sequence[float]], fixes: list[Fix]
) -> WorldFit | None:
    """A batch's fit of a dead-reckoned track (times `t`, positions `xy`) onto every fix, each
    paired with the first position at or after its time (where the filter applies it); None
    where the fixes give no heading to place it by (one fix, or all in one spot)."""
    fit = WorldFit()
    for f in fixes:
        i = min(bisect.bisect_left(t, f.t), len(t) - 1)
        fit.add(float(xy[i][0]), float(xy[i][1]), f.x, f.y, f.sigma_m)
    return None if fit.var >= UNKNOWN_VAR else fit
