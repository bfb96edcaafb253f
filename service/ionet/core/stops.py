"""Stops in the evaluation: how far a track moves while the phone is still.

Two measures, for any method (a function of a recording to a trajectory):

* `still_drift`: over the strides where the ground truth stands still (under `STILL_M` in the
  second before and the second after), the estimate's own movement, in metres per minute of
  such stillness. Recordings rarely stop (ADVIO never), so also:
* `rest_effect`: the walk with `count` rests of `rest_s` inserted at evenly spaced times, made
  of the device's own still moments (core.stillness) at the phone's attitude at each cut; the
  truth holds its position through each rest. It reports what each rest adds (the estimate's
  displacement across it, less the truth's between the same poses: the stride a rest cuts
  into was partly walked) and the walk's ATE with the rests, scored on the walk's own times
  (rest poses left out, later ones shifted back), beside the ATE without them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from ionet.core.integrate import Trajectory
from ionet.core.labels import positions_at
from ionet.core.metrics import ate, compare
from ionet.core.recording import GroundTruth, Recording
from ionet.core.stillness import ATTITUDE_SPAN, StillNoise, noise_only, rest_samples, still_noise

STILL_M = 0.05  # ground truth moving less than this in a second is standing still
REST_S = 20.0
REST_COUNT = 3

Method = Callable[[Recording], Trajectory]


def still_drift(traj: Trajectory, gt: GroundTruth) -> tuple[float, float]:
    """(metres the estimate moved while the truth stood still, minutes of such stillness)."""
    t = traj.t
    p0, ok0 = positions_at(gt, t - 1.0)
    p1, ok1 = positions_at(gt, t)
    p2, ok2 = positions_at(gt, t + 1.0)
    still = ok0 & ok1 & ok2
    still &= np.linalg.norm(p1 - p0, axis=1) < STILL_M
    still &= np.linalg.norm(p2 - p1, axis=1) < STILL_M
    step = np.linalg.norm(np.diff(traj.xy, axis=0, prepend=traj.xy[:1]), axis=1)
    still[0] = False  # the first pose has no stride before it
    minutes = float(np.sum(np.diff(t, prepend=t[0])[still])) / 60.0
    return float(step[still].sum()), minutes


@dataclass(frozen=True)
class RestEffect:
    added_m: tuple[float, ...]  # the estimate's displacement across each rest, less the truth's
    ate: float  # the walk without rests
    ate_with_rests: float  # the walk with them, on the walk's own times

    @property
    def growth_pct(self) -> float:
        return 100.0 * (self.ate_with_rests / self.ate - 1.0) if self.ate > 0 else 0.0


def insert_rests(
    rec: Recording, at: list[float], rest_s: float, still: StillNoise | None, seed: int = 0
) -> tuple[Recording, list[tuple[float, float]]]:
    """`rec` (on a uniform grid) with a rest of `rest_s` at each time in `at`, made of the
    device's `still` moments (`core.stillness.noise_only` where None), and each rest's (start,
    end) on the new clock."""
    rng = np.random.default_rng(seed)
    still = still or noise_only(rng)
    dt = round(float(np.median(np.diff(rec.t))), 6)  # whole microseconds: shifts stay on the grid
    n = round(rest_s / dt)
    cuts = np.searchsorted(rec.t, sorted(at))
    assert rec.gt is not None
    imu, t = rec.imu, rec.t
    parts_x, parts_t, gt_t, gt_xy, gt_ok = [], [], [], [], []
    spans, shift, lo, g_lo = [], 0.0, 0, 0
    for i in cuts:
        up = imu[max(i - ATTITUDE_SPAN, 0) : max(i, 1), :3].mean(axis=0)
        parts_x += [imu[lo:i], rest_samples(still, n, up, rng)]
        start = t[i - 1] + shift
        parts_t += [t[lo:i] + shift, start + dt * np.arange(1, n + 1)]
        g_hi = int(np.searchsorted(rec.gt.t, t[i - 1], side="right"))
        held, _ = positions_at(rec.gt, np.array([t[i - 1]]))
        gt_t += [rec.gt.t[g_lo:g_hi] + shift, np.array([start, start + n * dt])]
        gt_xy += [rec.gt.xy[g_lo:g_hi], np.repeat(held, 2, axis=0)]
        gt_ok += [rec.gt.valid[g_lo:g_hi], np.ones(2, dtype=bool)]
        spans.append((start, start + n * dt))
        shift += n * dt
        lo, g_lo = int(i), g_hi
    parts_x.append(imu[lo:])
    parts_t.append(t[lo:] + shift)
    gt_t.append(rec.gt.t[g_lo:] + shift)
    gt_xy.append(rec.gt.xy[g_lo:])
    gt_ok.append(rec.gt.valid[g_lo:])
    x = np.concatenate(parts_x)
    gt = GroundTruth(t=np.concatenate(gt_t), xy=np.concatenate(gt_xy), valid=np.concatenate(gt_ok))
    name = f"{rec.name}+rests"
    out = replace(rec, name=name, t=np.concatenate(parts_t), acc=x[:, :3], gyro=x[:, 3:], gt=gt)
    return out, spans


def walk_times(traj: Trajectory, spans: list[tuple[float, float]]) -> Trajectory:
    """The poses of a walk with rests, rests left out and later times shifted back."""
    keep = np.ones(len(traj.t), dtype=bool)
    shift = np.zeros(len(traj.t))
    for t0, t1 in spans:
        keep &= ~((traj.t > t0) & (traj.t <= t1))
        shift[traj.t > t1] += t1 - t0
    return Trajectory(t=traj.t[keep] - shift[keep], xy=traj.xy[keep], psi=traj.psi[keep])


def rest_effect(
    method: Method,
    rec: Recording,
    still: StillNoise | None,
    plain: Trajectory | None = None,
    count: int = REST_COUNT,
    rest_s: float = REST_S,
) -> RestEffect:
    """`count` rests of `rest_s` at evenly spaced times of `rec`; `plain` is the method's
    track of `rec` itself where already computed."""
    assert rec.gt is not None
    at = [float(rec.t[0] + (k + 1) * rec.duration / (count + 1)) for k in range(count)]
    rested, spans = insert_rests(rec, at, rest_s, still)
    traj = method(rested)
    added = []
    assert rested.gt is not None
    for t0, t1 in spans:
        # From the last pose before the rest to the last one in it; the stride the rest cut
        # into was partly walked, and so much of its length is the truth's, not added.
        i0 = max(int(np.searchsorted(traj.t, t0, side="right")) - 1, 0)
        i1 = int(np.searchsorted(traj.t, t1, side="right")) - 1
        truth, _ = positions_at(rested.gt, traj.t[[i0, i1]])
        moved = float(np.linalg.norm(traj.xy[i1] - traj.xy[i0]))
        added.append(max(moved - float(np.linalg.norm(truth[1] - truth[0])), 0.0))
    base = method(rec) if plain is None else plain
    with_rests = ate(compare(walk_times(traj, spans), rec.gt))
    return RestEffect(tuple(added), ate(compare(base, rec.gt)), with_rests)


def device_stills(
    recordings: list[Recording], others: list[Recording] | None = None
) -> list[StillNoise | None]:
    """The still moments for each recording's rests: its own where it has any, else its
    dataset's (one phone per dataset), pooled over `recordings` and `others`; each recording
    is searched once."""
    own = [still_noise(r.imu) for r in recordings]
    found: dict[str, list[StillNoise]] = {}
    more = [(r, still_noise(r.imu)) for r in others or []]
    for rec, still in [*zip(recordings, own, strict=True), *more]:
        if still is not None:
            found.setdefault(rec.source, []).append(still)
    pool = {src: StillNoise.pooled(parts) for src, parts in found.items()}
    return [still or pool.get(rec.source) for rec, still in zip(recordings, own, strict=True)]
