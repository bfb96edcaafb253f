"""Metrics on constructed tracks whose scores are known in closed form."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ionet.core.integrate import Trajectory
from ionet.core.metrics import (
    PREFIX_DISTANCE_M,
    PREFIX_MIN_S,
    Alignment,
    Comparison,
    ate,
    compare,
    end_error_pct,
    error_after,
    error_cdf,
    fit_rotation,
    length_error10_pct,
    length_error_pct,
    p90,
    prefix_end,
    relative_error,
    rte,
    score,
)
from ionet.core.recording import GroundTruth

DT = 0.1  # pose interval of every method (one stride at 100 Hz)


def rot(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


def wiggly_walk(duration_s: float = 120.0, speed: float = 1.2) -> tuple[np.ndarray, np.ndarray]:
    """Times and positions of a walk that turns, so rotations are observable."""
    t = np.arange(0.0, duration_s + 1e-9, DT)
    heading = 0.4 * np.sin(t / 7.0) + t / 40.0
    xy = np.cumsum(speed * DT * np.column_stack([np.cos(heading), np.sin(heading)]), axis=0)
    return t, np.vstack([[0.0, 0.0], xy[:-1]]) + np.array([3.0, -2.0])


def straight_walk(duration_s: float, speed: float) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(0.0, duration_s + 1e-9, DT)
    return t, np.column_stack([speed * t, np.zeros_like(t)])


def comparison(t: np.ndarray, est: np.ndarray, gt: np.ndarray) -> Comparison:
    return compare(Trajectory(t=t, xy=est, psi=np.zeros(len(t))), GroundTruth(t=t, xy=gt))


@given(
    angle=st.floats(-math.pi, math.pi),
    shift=st.tuples(st.floats(-1e3, 1e3), st.floats(-1e3, 1e3)),
)
@settings(max_examples=30, deadline=None)
def test_rigidly_moved_copy_scores_zero(angle: float, shift: tuple[float, float]) -> None:
    t, gt = wiggly_walk()
    est = gt @ rot(angle).T + np.array(shift)
    s = score(comparison(t, est, gt))
    values = (s.ate, s.rte60, s.rpe10, s.p90, s.end_pct, s.err50, s.err100, s.length_pct)
    for value in (*values, s.length10_pct):
        assert value == pytest.approx(0.0, abs=1e-6)


@given(angle=st.floats(-math.pi, math.pi), shift=st.tuples(st.floats(-50, 50), st.floats(-50, 50)))
@settings(max_examples=20, deadline=None)
def test_scores_do_not_depend_on_the_estimate_frame(
    angle: float, shift: tuple[float, float]
) -> None:
    t, gt = wiggly_walk(90.0)
    drift = np.column_stack([0.02 * t, 0.001 * t**2])  # an imperfect estimate
    est = gt + drift
    moved = est @ rot(angle).T + np.array(shift)
    a, b = score(comparison(t, est, gt)), score(comparison(t, moved, gt))
    assert b.ate == pytest.approx(a.ate, rel=1e-9)
    assert b.rpe10 == pytest.approx(a.rpe10, rel=1e-9)
    assert b.p90 == pytest.approx(a.p90, rel=1e-9)


def test_constant_offset_gives_that_offset() -> None:
    t, gt = wiggly_walk()
    offset = np.array([3.0, -4.0])  # 5 m
    identity = Alignment(origin_est=np.zeros(2), origin_gt=np.zeros(2), angle=0.0, prefix_s=0.0)
    c = Comparison(t=t, est=gt + offset, gt=gt, alignment=identity)
    assert ate(c) == pytest.approx(5.0)
    assert p90(c) == pytest.approx(5.0)
    assert relative_error(c, 10.0) == pytest.approx(0.0, abs=1e-9)


def test_offset_after_the_prefix_is_kept_and_weighed_by_its_share_of_time() -> None:
    t, gt = wiggly_walk(100.0)
    jump = t >= 60.0
    est = gt + np.where(jump[:, None], [0.0, 2.0], 0.0)
    c = comparison(t, est, gt)
    assert c.alignment.angle == pytest.approx(0.0, abs=1e-12)  # fitted before the jump
    assert ate(c) == pytest.approx(2.0 * math.sqrt(jump.mean()))
    # Only the 10 s windows straddling the jump see it, by exactly 2 m.
    straddle = 10.0 / DT
    assert relative_error(c, 10.0) == pytest.approx(2.0 * math.sqrt(straddle / (len(t) - 100)))


def test_scale_error_on_a_straight_walk() -> None:
    speed, scale, duration = 1.0, 1.1, 150.0
    t, gt = straight_walk(duration, speed)
    c = comparison(t, gt * scale, gt)
    excess = scale - 1.0
    assert ate(c) == pytest.approx(excess * speed * math.sqrt(np.mean(t**2)))
    assert p90(c) == pytest.approx(excess * speed * 0.9 * duration)
    assert relative_error(c, 10.0) == pytest.approx(excess * speed * 10.0)
    assert rte(c) == pytest.approx(excess * speed * 60.0)
    assert end_error_pct(c) == pytest.approx(100.0 * excess)
    # At the first pose past the milestone: up to one pose interval beyond it.
    assert error_after(c, 50.0) == pytest.approx(excess * 50.0, abs=excess * speed * DT * 1.01)
    assert error_after(c, 100.0) == pytest.approx(excess * 100.0, abs=excess * speed * DT * 1.01)


def test_rotation_is_fitted_on_the_prefix_only() -> None:
    """A heading error that grows after the prefix must show up, not be rotated away."""
    t, gt = wiggly_walk(200.0)
    start_angle = 0.7
    drift = np.where(t > 20.0, 0.01 * (t - 20.0), 0.0)  # rad
    rel = gt - gt[0]
    est = np.einsum("nij,nj->ni", np.stack([rot(start_angle + d) for d in drift]), rel)
    c = comparison(t, est, gt)
    assert c.alignment.angle == pytest.approx(-start_angle, abs=1e-9)
    assert c.alignment.prefix_s < 20.0
    assert c.errors[t <= 20.0].max() == pytest.approx(0.0, abs=1e-9)
    # The fitted rotation undoes the initial error only: at the end the error is the chord of
    # the drift angle about the start point.
    expected_end = 2 * np.linalg.norm(rel[-1]) * math.sin(drift[-1] / 2)
    assert c.errors[-1] == pytest.approx(expected_end, rel=1e-9)


@pytest.mark.parametrize(
    ("speed", "expected_s"),
    [(1.0, PREFIX_DISTANCE_M / 1.0), (5.0, PREFIX_MIN_S)],
)
def test_prefix_needs_both_distance_and_time(speed: float, expected_s: float) -> None:
    t, gt = straight_walk(60.0, speed)
    assert t[prefix_end(t, gt)] == pytest.approx(expected_s)


def test_short_track_uses_all_of_itself_for_the_rotation() -> None:
    t, gt = straight_walk(4.0, 1.0)
    assert prefix_end(t, gt) == len(t) - 1


def test_undefined_metrics_are_nan_on_a_short_walk() -> None:
    t, gt = straight_walk(8.0, 1.0)  # 8 m, 8 s
    s = score(comparison(t, gt * 1.2, gt))
    assert math.isnan(s.err50) and math.isnan(s.err100)
    assert math.isnan(s.rte60) and math.isnan(s.rpe10)
    assert s.ate > 0 and s.path_m == pytest.approx(8.0)


def test_standing_still_has_no_end_percentage() -> None:
    t = np.arange(0.0, 20.0, DT)
    gt = np.zeros((len(t), 2))
    assert math.isnan(end_error_pct(comparison(t, gt.copy(), gt)))


def test_invalid_ground_truth_poses_are_skipped() -> None:
    t, gt = wiggly_walk(60.0)
    valid = np.ones(len(t), dtype=bool)
    valid[200:260] = False
    est = gt.copy()
    est[200:260] += 100.0  # the estimate is wildly off exactly where ground truth is bad
    c = compare(Trajectory(t=t, xy=est, psi=np.zeros(len(t))), GroundTruth(t=t, xy=gt, valid=valid))
    assert len(c.t) < len(t) - 60  # the glitch and its safety margin are dropped
    assert ate(c) == pytest.approx(0.0, abs=1e-9)


def test_compare_needs_two_valid_poses() -> None:
    t = np.array([0.0, 0.1, 0.2])
    gt = GroundTruth(t=t + 10.0, xy=np.zeros((3, 2)))  # no overlap with the estimate
    with pytest.raises(ValueError, match="valid ground truth"):
        compare(Trajectory(t=t, xy=np.zeros((3, 2)), psi=np.zeros(3)), gt)


@given(st.lists(st.floats(0, 1e4), min_size=1, max_size=200))
def test_error_cdf_is_a_cdf(errors: list[float]) -> None:
    x, frac = error_cdf(np.array(errors))
    assert np.all(np.diff(x) >= 0) and np.all(np.diff(frac) > 0)
    assert frac[-1] == 1.0 and sorted(errors) == list(x)


@given(st.floats(-math.pi + 1e-6, math.pi - 1e-6))
def test_fit_rotation_recovers_the_angle(angle: float) -> None:
    src = np.random.default_rng(0).normal(size=(50, 2))
    assert fit_rotation(src, src @ rot(angle).T) == pytest.approx(angle, abs=1e-9)


def test_length_error_is_the_distance_walked_against_the_truths() -> None:
    t, gt = wiggly_walk()
    c = comparison(t, gt[0] + 1.2 * (gt - gt[0]), gt)
    assert length_error_pct(c) == pytest.approx(20.0) and length_error10_pct(c) == pytest.approx(
        20.0
    )


def test_length_error_sees_a_room_loop_that_ate_hides() -> None:
    # Round and round a 2 m circle: a track 40 % too long along the true direction stays in
    # the room, so its ATE is under the room's size, while it walked 40 % too far.
    t = np.arange(0.0, 120.0 + 1e-9, DT)
    gt = np.column_stack([np.cos(t / 2.0), np.sin(t / 2.0)])
    step = np.diff(gt, axis=0)
    est = np.vstack([gt[:1], gt[0] + np.cumsum(1.4 * step, axis=0)])
    c = comparison(t, est, gt)
    assert ate(c) < 2.0 * 0.4 * 2.0
    assert length_error_pct(c) == pytest.approx(40.0, rel=1e-3)


def test_length_error10_sees_a_walk_fast_then_slow_that_ends_right() -> None:
    t, gt = straight_walk(120.0, 1.0)
    scale = np.where(t < 60.0, 1.25, 0.75)
    est_x = np.concatenate([[0.0], np.cumsum(scale[:-1] * np.diff(gt[:, 0]))])
    c = comparison(t, np.column_stack([est_x, np.zeros_like(t)]), gt)
    assert length_error_pct(c) == pytest.approx(0.0, abs=1e-6)
    # 25 % off in every pair, less the pairs that straddle the change of pace (about 1 in 22)
    assert length_error10_pct(c) == pytest.approx(25.0 * (1 - 1 / 22), rel=0.01)


def test_length_errors_are_nan_without_travel() -> None:
    t = np.arange(0.0, 30.0, DT)
    still = np.zeros((len(t), 2))
    c = comparison(t, still + 0.01 * np.column_stack([np.sin(t), np.cos(t)]), still)
    assert math.isnan(length_error_pct(c)) and math.isnan(length_error10_pct(c))
