"""The stride noise calibration: it moves coverage towards a Gaussian's and never tunes on test."""

from __future__ import annotations

import math

import numpy as np

from ionet.core.filter import Fix, StrideNoise
from ionet.core.integrate import Trajectory
from ionet.core.recording import GroundTruth
from ionet.core.with_fixes import COVERAGE_1, COVERAGE_2
from ionet.training.calibrate import (
    SMOOTHED_SCALES,
    HeldOut,
    calibrate_group,
    coverages,
    miss,
    smoothed_coverages,
)

# A small grid: the search is exhaustive, so its size is only time here.
GRID = {"heading": (1e-4, 0.003, 0.01), "bias0": (1e-4, 0.001, 0.003), "scale0": (0.0, 0.1)}


def segment(name: str, bias: float, test: bool = False, seconds: float = 120.0) -> HeldOut:
    """A straight 1 m/s walk east; the track turns at `bias` rad/s; a fix every 30 s."""
    t = np.arange(0.1, seconds, 0.1)
    truth = np.column_stack([t, np.zeros_like(t)])
    psi = bias * t
    xy = np.cumsum(0.1 * np.column_stack([np.cos(psi), np.sin(psi)]), axis=0)
    rng = np.random.default_rng(len(name))
    fixes = [
        Fix(float(s), float(s + rng.normal(0, 2)), float(rng.normal(0, 2)), 2.0)
        for s in np.arange(0.1, seconds, 30.0)
    ]
    return HeldOut(
        name, "handheld", test, Trajectory(t=t, xy=xy, psi=psi), GroundTruth(t=t, xy=truth), fixes
    )


def test_miss_is_zero_at_a_gaussians_shares_only() -> None:
    exact = {"n": 10, "one": COVERAGE_1, "two": COVERAGE_2}
    assert miss({"without": exact, "with_fixes": exact}) == 0.0
    off = {"n": 10, "one": 0.1, "two": 0.5}
    assert miss({"without": off, "with_fixes": {"n": 0, "one": math.nan, "two": math.nan}}) > 0.1


def test_an_overconfident_noise_grows_and_coverage_nears_the_gaussians() -> None:
    segments = [segment(f"walk{k}", b) for k, b in enumerate((0.002, -0.004, 0.006, -0.001))]
    tiny = StrideNoise(length_rel=0.01, heading=1e-4, bias0=1e-4)
    before = coverages(segments, tiny)
    assert before["without"]["one"] < 0.2  # far too sure of itself
    got = calibrate_group(segments, tiny, GRID)
    after = got["after"]["noise"]
    assert after["heading"] > tiny.heading or after["bias0"] > tiny.bias0
    assert miss(got["after"]["tuned"]) < miss(before) / 2


def test_segments_of_the_test_split_are_scored_but_never_tuned_on() -> None:
    tune = [segment(f"walk{k}", b) for k, b in enumerate((0.002, -0.004, 0.006))]
    wild = [segment(f"test{k}", b, test=True) for k, b in enumerate((0.05, -0.08))]
    noise = StrideNoise(length_rel=0.01, heading=1e-4, bias0=1e-4)
    alone, mixed = calibrate_group(tune, noise, GRID), calibrate_group(tune + wild, noise, GRID)
    assert mixed["after"]["noise"] == alone["after"]["noise"]
    assert mixed["segments"] == {"tuned": 3, "test": 2} and mixed["after"]["test"]["without"]["n"]


def test_no_noise_is_chosen_whose_smoothing_misses_the_bound() -> None:
    """The noise chosen keeps REST's smoothing on the tuned segments within `slack` of the
    current noise's: with no room (a candidate would have to halve the smoothed error, none
    does) the current noise stays, though coverage alone would change it."""
    segments = [segment(f"walk{k}", b) for k, b in enumerate((0.002, -0.004, 0.006, -0.001))]
    tiny = StrideNoise(length_rel=0.01, heading=1e-4, bias0=1e-4)
    free = calibrate_group(segments, tiny, GRID, slack=math.inf)
    assert free["after"]["noise"] | {"smoothed_scale": 1.0} != free["before"]["noise"]
    held = calibrate_group(segments, tiny, GRID, slack=-0.5)
    # The stride noise stays; only the smoothed covariance's factor is chosen apart.
    assert held["after"]["noise"] | {"smoothed_scale": 1.0} == held["before"]["noise"]
    guarded = calibrate_group(segments, tiny, GRID)
    assert guarded["after"]["smoothed_m"] <= 1.05 * guarded["before"]["smoothed_m"]


def test_the_smoothed_covariance_gets_the_factor_whose_shares_lie_nearest() -> None:
    segments = [segment(f"walk{k}", b) for k, b in enumerate((0.002, -0.004, 0.006, -0.001))]
    noise = StrideNoise(length_rel=0.05, heading=0.003, bias0=0.001)
    scales = (1.0, 2.0, 4.0, 8.0)
    shares = smoothed_coverages(segments, noise, scales)
    assert all(c["n"] for c in shares)
    assert [c["one"] for c in shares] == sorted(c["one"] for c in shares)  # wider holds more
    got = calibrate_group(segments, noise, {"heading": (0.003,)})
    chosen = got["after"]["noise"]["smoothed_scale"]
    assert chosen in SMOOTHED_SCALES
    after = got["after"]["tuned"]["smoothed"]
    assert after["n"] == shares[0]["n"]
    nearest = min(
        (COVERAGE_1 - c["one"]) ** 2 + (COVERAGE_2 - c["two"]) ** 2
        for c in smoothed_coverages(segments, noise, SMOOTHED_SCALES)
    )
    assert (after["one"] - COVERAGE_1) ** 2 + (after["two"] - COVERAGE_2) ** 2 == nearest
