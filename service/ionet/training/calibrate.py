"""The filter's stride noise per attachment, calibrated on cross-validated held-out tracks
(`ionet crossval` writes them per fold; docs/uncertainty.md).

For each attachment, every candidate of `GRID` runs the held-out segments recorded with it
(outside the test split: nothing is tuned on test) through the filter
(core.with_fixes.filter_track), without fixes and with the segment's fixes, and pools over
their poses the share of true positions inside the 1- and 2-sigma ellipses. The candidate
whose four shares miss a 2-D Gaussian's 39 % and 86 % by the least (sum of squares) wins,
among those that leave REST's smoothing (core.with_fixes.smooth_track) on the same segments
at most `SMOOTH_SLACK` less accurate than the current noise: a wider prior can buy coverage
by letting the smoother turn whole walks to fit the fixes' noise (a gyro-bias prior of
0.01 rad/s did: handheld ADVIO smoothed 10.8 to 15.6 m). Then, the noise chosen, the factor
on the smoothed covariance (`StrideNoise.smoothed_scale`, one of `SMOOTHED_SCALES`) whose
smoothed poses' two shares miss the Gaussian's by the least: the smoother's covariance,
from strides the noise takes as independent, is narrower than its errors, which carry the
same drift over many strides.
"""

from __future__ import annotations

import itertools
import math
import multiprocessing as mp
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from ionet.core.filter import Fix, StrideNoise
from ionet.core.integrate import Trajectory
from ionet.core.recording import GroundTruth
from ionet.core.with_fixes import (
    COVERAGE_1,
    COVERAGE_2,
    absolute_ate,
    coverage_of,
    filter_track,
    smooth_track,
)

GRID: dict[str, tuple[float, ...]] = {
    "length_rel": (0.05, 0.1, 0.2),
    "heading": (0.003, 0.01, 0.03),
    "bias0": (0.001, 0.003, 0.01, 0.03),
    "scale0": (0.0, 0.05, 0.1, 0.2),
}
CONDITIONS = ("without", "with_fixes")
SMOOTH_SLACK = 0.05  # a candidate's smoothed ATE may exceed the current noise's by this share
SMOOTHED_SCALES = (1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0)


@dataclass(frozen=True)
class HeldOut:
    """One held-out segment: its plain track, truth at the track's times and fixes."""

    name: str
    group: str  # the manifest attachment whose noise it judges
    test: bool  # in the test split: scored, never tuned on
    track: Trajectory
    gt: GroundTruth
    fixes: list[Fix]


def load_held_out(
    run: Path, groups: dict[str, str], split: dict[str, Any], base: Any
) -> list[HeldOut]:
    """Every fold's held-out segments of a crossval run; `groups`: sequence -> attachment
    group; `base`: sequence -> recording name (for the split)."""
    out = []
    for path in sorted(run.glob("fold*/held_out.npz")):
        with np.load(path) as z:
            for i, name in enumerate(z["names"].tolist()):
                t, ok = z[f"{i}.t"], z[f"{i}.ok"]
                out.append(
                    HeldOut(
                        name=name,
                        group=groups[name],
                        test=split.get(base(name)) == "test",
                        track=Trajectory(t=t, xy=z[f"{i}.xy"], psi=z[f"{i}.psi"]),
                        gt=GroundTruth(t=t[ok], xy=z[f"{i}.truth"][ok]),
                        fixes=[Fix(*map(float, row)) for row in z[f"{i}.fixes"]],
                    )
                )
    return out


def coverages(segments: list[HeldOut], noise: StrideNoise) -> dict[str, dict[str, float]]:
    """Pooled 1- and 2-sigma shares (and the pose count) without fixes and with them."""
    sums = {c: np.zeros(3) for c in CONDITIONS}
    for seg in segments:
        for cond, fixes in (("without", []), ("with_fixes", seg.fixes)):
            f = filter_track(seg.track, fixes, noise)
            got = coverage_of(f.track, f.cov, f.known, seg.gt, cond == "with_fixes")
            if got.n:
                sums[cond] += (got.n, got.n * got.one, got.n * got.two)
    return {
        c: {
            "n": int(s[0]),
            "one": s[1] / s[0] if s[0] else math.nan,
            "two": s[2] / s[0] if s[0] else math.nan,
        }
        for c, s in sums.items()
    }


def smoothed_ate(segments: list[HeldOut], noise: StrideNoise) -> float:
    """Mean absolute ATE [m] from the first fix of the segments' smoothed tracks (those whose
    fixes give a heading; nan if none)."""
    ates = []
    for seg in segments:
        smoothed = smooth_track(seg.track, seg.fixes, noise)
        if smoothed is not None:
            ates.append(absolute_ate(smoothed.track, seg.gt, seg.fixes[0].t))
    return float(np.mean(ates)) if ates else math.nan


def smoothed_coverages(
    segments: list[HeldOut], noise: StrideNoise, scales: tuple[float, ...]
) -> list[dict[str, float]]:
    """Pooled 1- and 2-sigma shares of the smoothed poses (and their count) for each factor
    of `scales` on their covariance (the smoothing runs once, at `noise`'s own factor)."""
    sums = np.zeros((len(scales), 3))
    for seg in segments:
        smoothed = smooth_track(seg.track, seg.fixes, replace(noise, smoothed_scale=1.0))
        if smoothed is None:
            continue
        for k, scale in enumerate(scales):
            got = coverage_of(smoothed.track, scale * smoothed.cov, smoothed.known, seg.gt, True)
            if got.n:
                sums[k] += (got.n, got.n * got.one, got.n * got.two)
    return [
        {"n": int(n), "one": one / n if n else math.nan, "two": two / n if n else math.nan}
        for n, one, two in sums
    ]


def _smoothed_miss(c: dict[str, float]) -> float:
    return (c["one"] - COVERAGE_1) ** 2 + (c["two"] - COVERAGE_2) ** 2 if c["n"] else 0.0


def miss(cov: dict[str, dict[str, float]]) -> float:
    """Squared distance of the four shares from the Gaussian's (a share not measured: 0)."""
    total = 0.0
    for c in CONDITIONS:
        if cov[c]["n"]:
            total += (cov[c]["one"] - COVERAGE_1) ** 2 + (cov[c]["two"] - COVERAGE_2) ** 2
    return total


def calibrate_group(
    segments: list[HeldOut],
    current: StrideNoise,
    grid: dict[str, tuple[float, ...]] = GRID,
    slack: float = SMOOTH_SLACK,
) -> dict[str, Any]:
    """The best candidate of `grid` for one attachment (its smoothed ATE within `slack` of
    the current noise's), with coverage before (`current`) and after, on the segments
    outside the test split (tuned) and on those in it (reported)."""
    tune = [s for s in segments if not s.test]
    test = [s for s in segments if s.test]
    best, best_miss = current, miss(coverages(tune, current))
    bound = smoothed_ate(tune, current) * (1.0 + slack)  # nan: nothing to smooth
    for values in itertools.product(*grid.values()):
        cand = replace(current, **dict(zip(grid, values, strict=True)))
        m = miss(coverages(tune, cand))
        if m < best_miss and not smoothed_ate(tune, cand) > bound:
            best, best_miss = cand, m
    shares = smoothed_coverages(tune, best, SMOOTHED_SCALES)
    if any(c["n"] for c in shares):
        misses = [_smoothed_miss(c) for c in shares]
        best = replace(best, smoothed_scale=SMOOTHED_SCALES[misses.index(min(misses))])

    def judged(noise: StrideNoise) -> dict[str, Any]:
        scale = (noise.smoothed_scale,)
        return {
            "noise": asdict(noise),
            "tuned": coverages(tune, noise)
            | {"smoothed": smoothed_coverages(tune, noise, scale)[0]},
            "test": coverages(test, noise)
            | {"smoothed": smoothed_coverages(test, noise, scale)[0]},
            "smoothed_m": smoothed_ate(tune, noise),
        }

    return {
        "segments": {"tuned": len(tune), "test": len(test)},
        "before": judged(current),
        "after": judged(best),
    }


def calibrate(
    segments: list[HeldOut], current: dict[str, StrideNoise], jobs: int = 2
) -> dict[str, dict[str, Any]]:
    """Per attachment group (those with a held-out segment outside test), side by side."""
    groups = sorted({s.group for s in segments if not s.test})
    with ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("spawn")) as pool:
        futures = {
            g: pool.submit(calibrate_group, [s for s in segments if s.group == g], current[g])
            for g in groups
        }
        return {g: fut.result() for g, fut in futures.items()}


def uncertainty_block(result: dict[str, dict[str, Any]]) -> dict[str, dict[str, float]]:
    """The manifest's `uncertainty.attachments`: the calibrated noise, the defaults left out."""
    keep = (*GRID, "smoothed_scale")
    return {g: {k: r["after"]["noise"][k] for k in keep} for g, r in result.items()}


def markdown(result: dict[str, dict[str, Any]]) -> str:
    """Coverage before and after, tuned and test segments, without and with fixes."""

    def cell(c: dict[str, float]) -> str:
        return "-" if not c["n"] else f"{c['one']:.0%} / {c['two']:.0%}"

    lines = [
        "\nStride noise calibrated on the held-out tracks outside test (1- / 2-sigma coverage; "
        f"a 2-D Gaussian gives {COVERAGE_1:.0%} / {COVERAGE_2:.0%})\n",
        "| attachment | segments tuned / test | noise (length_rel, heading, bias0, scale0; "
        "smoothed_scale) | tuned, without fixes | with fixes | smoothed | tuned, smoothed ATE m "
        "| test, without fixes | with fixes | smoothed |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for g, r in result.items():
        for when in ("before", "after"):
            d = r[when]
            n = d["noise"]
            lines.append(
                f"| {g} ({when}) | {r['segments']['tuned']} / {r['segments']['test']} | "
                f"{n['length_rel']:g}, {n['heading']:g}, {n['bias0']:g}, {n['scale0']:g}; "
                f"{n.get('smoothed_scale', 1.0):g} | "
                f"{cell(d['tuned']['without'])} | {cell(d['tuned']['with_fixes'])} | "
                f"{cell(d['tuned']['smoothed'])} | {d.get('smoothed_m', math.nan):.2f} | "
                f"{cell(d['test']['without'])} | {cell(d['test']['with_fixes'])} | "
                f"{cell(d['test']['smoothed'])} |"
            )
    return "\n".join(lines) + "\n"
