"""Accuracy of an estimated 2-D track against ground truth (definitions: docs/metrics.md).

The estimate is compared at its own pose times; ground truth there comes from
`labels.positions_at` and poses where it is untrustworthy are dropped. Estimates live in their
own frame (a method starts at the origin facing +x), so before any error is measured the
estimate is moved onto the ground-truth start and turned by the rotation that best matches
the *start* of the walk only (`start_alignment`). Fitting the rotation on the whole track
would absorb heading drift, which is exactly what inertial odometry must be judged on.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ionet.core.integrate import Trajectory
from ionet.core.labels import positions_at
from ionet.core.recording import GroundTruth

# The rotation is fitted until the walker has gone this far along the ground truth, and for at
# least this long: enough travel for the heading to be well defined, short enough that the
# heading drift of any usable method is still small.
PREFIX_DISTANCE_M = 10.0
PREFIX_MIN_S = 5.0
RTE_WINDOW_S = 60.0  # RoNIN's relative trajectory error window
RPE_WINDOW_S = 10.0
MILESTONES_M = (50.0, 100.0)


def walked(xy: np.ndarray) -> np.ndarray:
    """[K] distance covered along a track since its first pose [m]."""
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])


@dataclass
class Alignment:
    """Rigid 2-D map: turn by `angle` about `origin_est`, then move `origin_est` to `origin_gt`."""

    origin_est: np.ndarray
    origin_gt: np.ndarray
    angle: float
    prefix_s: float  # duration of the prefix the rotation was fitted on

    def apply(self, xy: np.ndarray) -> np.ndarray:
        c, s = np.cos(self.angle), np.sin(self.angle)
        rot = np.array([[c, -s], [s, c]])
        return (np.asarray(xy) - self.origin_est) @ rot.T + self.origin_gt


@dataclass
class Comparison:
    """Aligned estimate and ground truth at the estimate's poses that have valid ground truth."""

    t: np.ndarray
    est: np.ndarray
    gt: np.ndarray
    alignment: Alignment

    @property
    def errors(self) -> np.ndarray:
        """[K] Euclidean position error per pose [m]."""
        return np.linalg.norm(self.est - self.gt, axis=1)

    @property
    def travelled(self) -> np.ndarray:
        """[K] ground-truth distance covered since the first pose [m]."""
        return walked(self.gt)


@dataclass
class Scores:
    """Per-sequence summary [m unless noted]; NaN where a metric is undefined (see fields)."""

    ate: float
    rte60: float  # NaN when the compared span is shorter than 60 s
    rpe10: float  # NaN when the compared span is shorter than 10 s
    p90: float
    end_pct: float  # end error in % of the ground-truth path; NaN for a zero-length path
    err50: float  # NaN when the ground truth travels less than 50 m
    err100: float  # NaN when the ground truth travels less than 100 m
    duration_s: float
    path_m: float
    length_pct: float  # distance walked against the truth's, signed; NaN for a zero-length path
    length10_pct: float  # NaN when no 10 s pair exists or the truth does not move in them


def fit_rotation(src: np.ndarray, dst: np.ndarray) -> float:
    """Angle of the rotation R minimising sum |R src_i - dst_i|^2 (vectors about one origin)."""
    cross = np.sum(src[:, 0] * dst[:, 1] - src[:, 1] * dst[:, 0])
    dot = np.sum(src[:, 0] * dst[:, 0] + src[:, 1] * dst[:, 1])
    return float(np.arctan2(cross, dot))


def prefix_end(
    t: np.ndarray,
    gt: np.ndarray,
    distance_m: float = PREFIX_DISTANCE_M,
    min_s: float = PREFIX_MIN_S,
) -> int:
    """Index of the last pose of the alignment prefix (the whole track if it never qualifies)."""
    travelled = walked(gt)
    done = np.flatnonzero((travelled >= distance_m) & (t - t[0] >= min_s))
    return int(done[0]) if len(done) else len(t) - 1


def start_alignment(
    t: np.ndarray,
    est: np.ndarray,
    gt: np.ndarray,
    distance_m: float = PREFIX_DISTANCE_M,
    min_s: float = PREFIX_MIN_S,
) -> Alignment:
    """Translate est[0] onto gt[0] and rotate about it by the rotation fitted on the prefix."""
    end = prefix_end(t, gt, distance_m, min_s)
    angle = fit_rotation(est[: end + 1] - est[0], gt[: end + 1] - gt[0])
    return Alignment(
        origin_est=est[0].copy(), origin_gt=gt[0].copy(), angle=angle, prefix_s=float(t[end] - t[0])
    )


def compare(traj: Trajectory, gt: GroundTruth) -> Comparison:
    """Start-aligned estimate against ground truth at the estimate's valid pose times."""
    t = np.asarray(traj.t, dtype=np.float64)
    est = np.asarray(traj.xy, dtype=np.float64)
    gt_xy, ok = positions_at(gt, t)
    ok &= np.isfinite(est).all(axis=1)
    if ok.sum() < 2:
        raise ValueError("fewer than two poses have valid ground truth; nothing to compare")
    t, est, gt_xy = t[ok], est[ok], gt_xy[ok]
    align = start_alignment(t, est, gt_xy)
    return Comparison(t=t, est=align.apply(est), gt=gt_xy, alignment=align)


def ate(c: Comparison) -> float:
    """Absolute trajectory error: RMSE of the aligned position error [m]."""
    return float(np.sqrt(np.mean(c.errors**2)))


def pairs(t: np.ndarray, window_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Indices (i, j) of the poses `window_s` apart, matched by time (to half the median pose
    interval), so poses dropped for bad ground truth only remove the pairs they belong to."""
    if len(t) < 2:
        return np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp)
    tol = 0.5 * float(np.median(np.diff(t)))
    j = np.searchsorted(t, t + window_s - tol)
    i = np.flatnonzero(j < len(t))
    j = j[i]
    pair = np.abs(t[j] - t[i] - window_s) <= tol
    return i[pair], j[pair]


def relative_error(c: Comparison, window_s: float) -> float:
    """RMSE over all pose pairs `window_s` apart of (estimate displacement - GT displacement).

    NaN when no pair exists.
    """
    i, j = pairs(c.t, window_s)
    if len(i) == 0:
        return float("nan")
    drift = (c.est[j] - c.est[i]) - (c.gt[j] - c.gt[i])
    return float(np.sqrt(np.mean(np.sum(drift**2, axis=1))))


def rte(c: Comparison, window_s: float = RTE_WINDOW_S) -> float:
    """Relative trajectory error (RoNIN): `relative_error` over `window_s` windows.

    NaN when the compared span is shorter than the window. RoNIN instead scales the end-to-end
    drift by window / span, but on a walk that ends where it started (most of these do) that
    rewards standing still: the stand-still estimate would score ~0.2 m on RIDI's 55 s loop.
    """
    return relative_error(c, window_s)


def p90(c: Comparison) -> float:
    """The paper's "maximum error within 90% of the time": the 90th percentile of the error."""
    return float(np.percentile(c.errors, 90))


def end_error_pct(c: Comparison) -> float:
    """Final position error as a percentage of the ground-truth path length."""
    path = float(c.travelled[-1])
    return float(100.0 * c.errors[-1] / path) if path > 0 else float("nan")


def length_error_pct(c: Comparison) -> float:
    """Distance the estimate walked against the truth's over the whole track [%, signed].

    A length error alone: the heading plays no part. ATE with the true direction does not
    measure it in a room the walker loops in, where a track 40 % too long stays inside the
    room; the distance does."""
    path = float(c.travelled[-1])
    return float(100.0 * (walked(c.est)[-1] / path - 1.0)) if path > 0 else float("nan")


def length_error10_pct(c: Comparison, window_s: float = RPE_WINDOW_S) -> float:
    """Distance error over every pose pair `window_s` apart, absolute, summed over the pairs
    and divided by the truth's distance in them [%]: a scale that is right on the whole walk
    but wrong in its parts (fast here, slow there) shows here."""
    i, j = pairs(c.t, window_s)
    est, gt = walked(c.est), c.travelled
    true = float(np.sum(gt[j] - gt[i]))
    if len(i) == 0 or true <= 0:
        return float("nan")
    return float(100.0 * np.sum(np.abs((est[j] - est[i]) - (gt[j] - gt[i]))) / true)


def error_after(c: Comparison, distance_m: float) -> float:
    """Position error at the first pose after the ground truth has covered `distance_m`.

    NaN when the ground truth never gets that far.
    """
    reached = np.flatnonzero(c.travelled >= distance_m)
    return float(c.errors[reached[0]]) if len(reached) else float("nan")


def error_cdf(errors: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sorted errors and the fraction of poses at or below each (the CDF to plot)."""
    x = np.sort(np.asarray(errors, dtype=np.float64).reshape(-1))
    return x, np.arange(1, len(x) + 1) / max(len(x), 1)


def score(c: Comparison) -> Scores:
    """Every per-sequence metric of one comparison."""
    err50, err100 = (error_after(c, d) for d in MILESTONES_M)
    return Scores(
        ate=ate(c),
        rte60=rte(c),
        rpe10=relative_error(c, RPE_WINDOW_S),
        p90=p90(c),
        end_pct=end_error_pct(c),
        err50=err50,
        err100=err100,
        duration_s=float(c.t[-1] - c.t[0]),
        path_m=float(c.travelled[-1]),
        length_pct=length_error_pct(c),
        length10_pct=length_error10_pct(c),
    )
