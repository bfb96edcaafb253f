"""Dead reckoning between fixes, scored (`ionet evaluate --fixes-every`, `ionet crossval`).

Fixes are drawn from the ground truth plus Gaussian noise, one every `every_s` from the first
pose; the noise is seeded by the plan's seed and the recording's name, so that it is the
same on every run and independent between recordings. The world frame they are in is the
truth's turned by an angle drawn the same way (`world_truth`): an app's frame (east-north,
a floor plan's) has nothing to do with where the phone faced at the start, while the turn
from a dataset's truth frame to the phone's start is the dataset's convention (the same on
most of its walks), which the scores would otherwise repeat walk after walk.
Three ways to use them are scored on the same fixes, by their absolute error in that world
frame (no alignment: the fixes give the frame) from the first fix:

* the filter (core.filter) as the service runs it, IONet's strides in;
* PDR's steps through the same filter;
* "reset": the plain track moved onto each fix, and turned onto the line between the last two
  fixes once they are far enough apart: what an app does by hand.

The uncertainty is judged by coverage: the share of true positions inside a pose's 1-sigma
(39.3 % for a 2-D Gaussian) and 2-sigma (86.5 %) ellipse, with fixes (poses whose heading
is known) and without (the plain track, turned onto the truth as `metrics.compare` does).
"""

from __future__ import annotations

import math
import zlib
from collections import Counter
from dataclasses import dataclass

import numpy as np

from ionet.core.filter import Fix, PoseFilter, StrideNoise, fit_onto
from ionet.core.integrate import Trajectory
from ionet.core.labels import positions_at
from ionet.core.metrics import compare
from ionet.core.recording import GroundTruth, Recording
from ionet.core.registry import ModelRegistry
from ionet.core.smoother import Stride, smooth
from ionet.core.tracker import Pose, track, trajectory_of

COVERAGE_1, COVERAGE_2 = 1.0 - math.exp(-0.5), 1.0 - math.exp(-2.0)  # 2-D Gaussian
ALIGN_M = 5.0  # reset: the line between two fixes turns the track once both are this long


@dataclass(frozen=True)
class FixPlan:
    every_s: float = 60.0
    sigma_m: float = 3.0
    seed: int = 0


def world_truth(gt: GroundTruth, plan: FixPlan, name: str) -> GroundTruth:
    """The truth in the app's world frame: turned about the origin by an angle drawn from
    the plan's seed and recording `name`'s (a stream of its own: the fixes' noise is as it
    was before the frame was turned)."""
    rng = np.random.default_rng([plan.seed, zlib.crc32(name.encode()), 1])
    a = rng.uniform(-math.pi, math.pi)
    c, s = math.cos(a), math.sin(a)
    return GroundTruth(gt.t, gt.xy @ np.array([[c, s], [-s, c]]), gt.valid)


def draw_fixes(gt: GroundTruth, t0: float, t1: float, plan: FixPlan, name: str) -> list[Fix]:
    """Fixes at t0, t0 + every_s, ... up to t1 where the truth is valid: its position plus
    noise of `sigma_m` per axis, drawn from the plan's seed and recording `name`'s. (One seed
    for all gave every recording the same draws: short walks saw only the first few.)"""
    rng = np.random.default_rng([plan.seed, zlib.crc32(name.encode())])
    times = np.arange(t0, t1, plan.every_s)
    xy, ok = positions_at(gt, times)
    noise = rng.normal(0.0, plan.sigma_m, size=(len(times), 2))
    return [
        Fix(float(t), float(p[0] + n[0]), float(p[1] + n[1]), plan.sigma_m)
        for t, p, n, good in zip(times, xy, noise, ok, strict=True)
        if good
    ]


def absolute_ate(track: Trajectory, gt: GroundTruth, since: float) -> float:
    """RMS position error [m] against the truth, no alignment, for poses from `since`."""
    keep = track.t >= since
    truth, ok = positions_at(gt, track.t[keep])
    err = track.xy[keep][ok] - truth[ok]
    return float(np.sqrt(np.mean(np.sum(err * err, axis=1)))) if len(err) else math.nan


def reset_at_fixes(track: Trajectory, fixes: list[Fix]) -> Trajectory:
    """The plain track moved onto each fix from its time on, and turned onto the line from
    the previous fix once both that line and the track's are ALIGN_M long."""
    xy = track.xy.copy()
    at = np.searchsorted(track.t, [f.t for f in fixes])  # the first pose at or after a fix
    angle = 0.0
    for k, (f, i) in enumerate(zip(fixes, at, strict=True)):
        if i >= len(xy):
            break
        if k:
            prev, j = fixes[k - 1], at[k - 1]
            u = np.array([f.x - prev.x, f.y - prev.y])
            v = track.xy[i] - track.xy[j]
            if min(np.hypot(*u), np.hypot(*v)) >= ALIGN_M:
                angle = math.atan2(u[1], u[0]) - math.atan2(v[1], v[0])
        c, s = math.cos(angle), math.sin(angle)
        rel = track.xy[i:] - track.xy[i]
        xy[i:] = np.array([f.x, f.y]) + rel @ np.array([[c, s], [-s, c]])
    return Trajectory(t=track.t, xy=xy, psi=track.psi)


@dataclass(frozen=True)
class Filtered:
    """A track through the filter: its poses, the filter at the end, and per pose the
    position covariance [K, 3] and whether its heading is known in the world frame."""

    track: Trajectory
    filter: PoseFilter
    cov: np.ndarray
    known: np.ndarray


def filter_track(track: Trajectory, fixes: list[Fix], noise: StrideNoise) -> Filtered:
    """A track's own strides (length and turn between its poses) through the filter."""
    return _forward(track, fixes, noise, PoseFilter(), None)


def smooth_track(track: Trajectory, fixes: list[Fix], noise: StrideNoise) -> Filtered | None:
    """REST's `smooth` on a track's own strides, as core.tracker's batch runs it: placed in
    the world frame by the fit onto every fix, filtered forward with them, smoothed back
    (the forward filter at its end, the smoothed covariances). None where the fixes give no
    heading (one fix, or all in one spot)."""
    fit = fit_onto(track.t.tolist(), track.xy.tolist(), fixes) if len(track.t) else None
    if fit is None:
        return None
    pf = PoseFilter()
    pf.place_by(fit)
    strides: list[Stride] = []
    fwd = _forward(track, fixes, noise, pf, strides)
    poses = [
        Pose(float(t), float(p[0]), float(p[1]), 0.0, "")
        for t, p in zip(track.t, fwd.track.xy, strict=True)
    ]
    back = smooth(poses, strides, {"": noise.smoothed_scale})
    xy = np.array([(p.x, p.y) for p in back]).reshape(-1, 2)
    cov = np.array([p.cov for p in back]).reshape(-1, 3)
    known = np.array([p.sigma_heading < 1.0 for p in back], dtype=bool)
    return Filtered(Trajectory(t=track.t, xy=xy, psi=track.psi), pf, cov, known)


def _forward(
    track: Trajectory,
    fixes: list[Fix],
    noise: StrideNoise,
    f: PoseFilter,
    strides: list[Stride] | None,
) -> Filtered:
    """`filter_track` from filter `f`, each stride recorded into `strides` (for the smoother)
    where given."""
    pending = list(fixes)
    xy, cov = np.empty_like(track.xy), np.empty((len(track.t), 3))
    known = np.zeros(len(track.t), dtype=bool)
    steps = np.diff(track.xy, axis=0, prepend=track.xy[:1])
    heading = np.arctan2(steps[:, 1], steps[:, 0])
    dt = np.diff(track.t, prepend=track.t[:1])
    prev = 0.0
    for k in range(len(track.t)):
        dl = float(np.hypot(*steps[k]))
        # The turn to this step's direction (steps of a standing track keep the last one).
        turn = float((heading[k] - prev + math.pi) % (2 * math.pi) - math.pi) if dl > 0 else 0.0
        prev = float(heading[k]) if dl > 0 else prev
        f.step(dl, turn, float(dt[k]), noise, dl > 0)
        if strides is not None:
            prior, prior_P, placed = f.mean(), tuple(f.P), False
        while pending and pending[0].t <= track.t[k]:
            if strides is not None:
                placed |= f.frame == "local" or not f.aligned  # set, not updated
            f.fix(pending.pop(0))
        if strides is not None:
            strides.append(Stride(dl, float(dt[k]), prior, prior_P, f.mean(), tuple(f.P), placed))
        xy[k], cov[k] = (f.x, f.y), f.cov()
        known[k] = f.frame == "world" and f.sigma_heading() < 1.0
    return Filtered(Trajectory(t=track.t, xy=xy, psi=track.psi), f, cov, known)


def _within(err: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """Squared Mahalanobis distances of errors [K, 2] under covariances [K, 3] (non-zero)."""
    xx, xy, yy = cov.T
    det = xx * yy - xy * xy
    keep = det > 1e-12
    e, xx, xy, yy, det = err[keep], xx[keep], xy[keep], yy[keep], det[keep]
    return (yy * e[:, 0] ** 2 - 2 * xy * e[:, 0] * e[:, 1] + xx * e[:, 1] ** 2) / det


@dataclass(frozen=True)
class Coverage:
    """How many poses were judged, and the shares inside their 1- and 2-sigma ellipses."""

    n: int
    one: float
    two: float


def coverage(poses: list[Pose], gt: GroundTruth, with_fixes: bool) -> Coverage:
    """The share of true positions inside each pose's ellipses: world-frame poses whose
    heading is known (with fixes), or every pose with the plain track turned onto the truth."""
    t = np.array([p.t for p in poses])
    xy = np.array([(p.x, p.y) for p in poses]).reshape(-1, 2)
    cov = np.array([p.cov for p in poses]).reshape(-1, 3)
    known = np.array([p.frame == "world" and p.sigma_heading < 1.0 for p in poses], bool)
    return coverage_of(Trajectory(t=t, xy=xy, psi=np.zeros(len(t))), cov, known, gt, with_fixes)


def coverage_of(
    track: Trajectory, cov: np.ndarray, known: np.ndarray, gt: GroundTruth, with_fixes: bool
) -> Coverage:
    """`coverage` of a track with its covariances [K, 3] and known-heading flags [K]."""
    t, xy = track.t, track.xy
    if with_fixes:
        t, xy, cov = t[known], xy[known], cov[known]
    elif len(t):
        a = compare(track, gt).alignment
        c, s = math.cos(a.angle), math.sin(a.angle)
        xy = a.apply(xy)
        xx, cxy, yy = cov.T
        cov = np.column_stack(
            [
                c * c * xx - 2 * c * s * cxy + s * s * yy,
                c * s * (xx - yy) + (c * c - s * s) * cxy,
                s * s * xx + 2 * c * s * cxy + c * c * yy,
            ]
        )
    truth, ok = positions_at(gt, t)
    d2 = _within(xy[ok] - truth[ok], cov[ok])
    if not len(d2):
        return Coverage(0, math.nan, math.nan)
    return Coverage(len(d2), float(np.mean(d2 <= 1.0)), float(np.mean(d2 <= 4.0)))


@dataclass(frozen=True)
class FixScores:
    """One recording with fixes: absolute ATE [m] from the first fix of the filter (IONet),
    PDR through the same filter and reset-at-fixes (IONet's plain track); the filter's fix
    counts; its coverage with fixes and without, and the smoothed poses' coverage."""

    filter: float
    smoothed: float
    pdr_filter: float
    reset: float
    fixes_used: int
    fixes_rejected: int
    with_fixes: Coverage
    without: Coverage
    smoothed_coverage: Coverage


def score_fixes(
    plain: list[Pose],
    fixed: list[Pose],
    smoothed: list[Pose],
    pdr: Trajectory,
    fixes: list[Fix],
    noise: StrideNoise,
    gt: GroundTruth,
    counters: dict[str, int],
) -> FixScores:
    """`plain`, `fixed` and `smoothed`: the tracker's poses of one recording without `fixes`,
    with them, and with them smoothed (REST's `smooth`); `pdr`: PDR's track of it;
    `counters`: the fixed run's."""
    since = fixes[0].t if fixes else math.inf
    reset = reset_at_fixes(trajectory_of(plain), fixes)
    pdr_f = filter_track(pdr, fixes, noise).track
    return FixScores(
        filter=absolute_ate(trajectory_of(fixed), gt, since),
        smoothed=absolute_ate(trajectory_of(smoothed), gt, since),
        pdr_filter=absolute_ate(pdr_f, gt, since),
        reset=absolute_ate(reset, gt, since),
        fixes_used=counters["fixes_used"],
        fixes_rejected=counters["fixes_rejected"],
        with_fixes=coverage(fixed, gt, True),
        without=coverage(plain, gt, False),
        smoothed_coverage=coverage(smoothed, gt, True),
    )


@dataclass(frozen=True)
class FixRun:
    """One recording scored with fixes, with the fixes, its poses without them and the truth
    in the fixes' world frame."""

    scores: FixScores
    plain: list[Pose]
    fixes: list[Fix]
    world: GroundTruth


def score_recording(
    registry: ModelRegistry, rec: Recording, mode: str, pdr: Trajectory, plan: FixPlan
) -> FixRun:
    """One recording through `registry` in attachment `mode`, without fixes, with fixes drawn
    by `plan` and with them smoothed, beside `pdr` (PDR's track of it) through the filter."""
    assert rec.gt is not None
    plain = track(registry, rec.t, rec.imu, mode)
    world = world_truth(rec.gt, plan, rec.name)
    fixes = []
    if plain.poses:
        fixes = draw_fixes(world, plain.poses[0].t, plain.poses[-1].t, plan, rec.name)
    fixed = track(registry, rec.t, rec.imu, mode, fixes=fixes)
    smoothed = track(registry, rec.t, rec.imu, mode, fixes=fixes, smoothed=True)
    # PDR's steps take the noise of the attachment IONet's filter used most.
    used = Counter(p.attachment for p in fixed.poses).most_common(1)
    noise = registry.stride_noise[used[0][0] if used else "handheld"]
    scores = score_fixes(
        plain.poses, fixed.poses, smoothed.poses, pdr, fixes, noise, world, fixed.counters
    )
    return FixRun(scores, plain.poses, fixes, world)
