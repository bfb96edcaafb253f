"""Baselines on signals with known answers, the registry, and their behaviour on real walks."""

from __future__ import annotations

import json
import math
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from ionet.core.baselines import get_method, method_names, on_grid, pdr, pose_indices, sins, still
from ionet.core.baselines.methods import Methods
from ionet.core.baselines.pdr import (
    MIN_STEP_S,
    detect_steps,
    fit_weinberg,
    speed_profile,
    weinberg_feature,
    weinberg_k,
)
from ionet.core.baselines.sins import rodrigues
from ionet.core.metrics import compare, score
from ionet.core.readers import find_recordings, load_recording
from ionet.core.recording import GRAVITY, GroundTruth, Recording
from ionet.core.split import select
from ionet.core.synthetic import synthesize

RATE = 100.0


def recording(
    acc: np.ndarray, gyro: np.ndarray | None = None, gt: GroundTruth | None = None
) -> Recording:
    n = len(acc)
    return Recording(
        name="test/constructed",
        t=np.arange(n) / RATE,
        acc=acc,
        gyro=np.zeros((n, 3)) if gyro is None else gyro,
        gt=gt,
    )


def bouncing(duration_s: float, step_hz: float, amp: float, rest_s: float = 0.0) -> np.ndarray:
    """Specific force of a level phone whose magnitude bounces at `step_hz` after `rest_s`."""
    t = np.arange(int(duration_s * RATE)) / RATE
    bounce = np.where(t >= rest_s, amp * np.sin(2 * np.pi * step_hz * (t - rest_s)), 0.0)
    return np.column_stack([np.zeros_like(t), np.zeros_like(t), GRAVITY + bounce])


# --- registry -------------------------------------------------------------------------------


def test_the_baselines_are_registered() -> None:
    assert {"pdr", "sins", "still"} <= set(method_names())
    assert get_method("pdr") is pdr and get_method("sins") is sins and get_method("still") is still


def test_registering_is_one_line_by_function_or_by_lazy_path() -> None:
    reg = Methods()
    reg.register("zero", still)
    reg.register("lazy", "ionet.core.baselines.sins:sins")
    assert reg.names() == ["lazy", "zero"]
    assert reg.get("zero") is still and reg.get("lazy") is sins


def test_registry_rejects_bad_entries() -> None:
    reg = Methods()
    reg.register("a", still)
    with pytest.raises(ValueError, match="already"):
        reg.register("a", pdr)
    with pytest.raises(ValueError, match="comma"):
        reg.register("a,b", pdr)
    with pytest.raises(ValueError, match="module:function"):
        reg.register("b", "no_colon_here")
    with pytest.raises(KeyError, match="one of a"):
        reg.get("missing")


# --- common contract ------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["pdr", "sins", "still"])
def test_methods_report_one_pose_per_stride_even_from_jittery_input(name: str) -> None:
    rec = synthesize("handheld", 20.0, seed=1)
    jitter = np.random.default_rng(0).uniform(-2e-3, 2e-3, len(rec.t))
    jittery = Recording(name="jittery", t=rec.t * 0.98 + jitter, acc=rec.acc, gyro=rec.gyro)
    grid = on_grid(jittery)
    track = get_method(name)(jittery)
    np.testing.assert_allclose(np.diff(grid.t), 1 / RATE, atol=1e-9)
    np.testing.assert_array_equal(track.t, grid.t[pose_indices(len(grid.t))])
    assert track.xy.shape == (len(track.t), 2) and np.isfinite(track.xy).all()


def test_on_grid_keeps_a_uniform_recording_as_is() -> None:
    rec = recording(bouncing(5.0, 1.8, 1.0))
    assert on_grid(rec) is rec


def test_still_never_moves() -> None:
    track = still(recording(bouncing(10.0, 1.8, 3.0)))
    assert not track.xy.any() and not track.psi.any()
    np.testing.assert_allclose(np.diff(track.t), 0.1)


# --- PDR ------------------------------------------------------------------------------------


@pytest.mark.parametrize("step_hz", [1.2, 1.8, 2.4])
def test_one_step_per_bounce(step_hz: float) -> None:
    duration = 30.0
    steps = detect_steps(bouncing(duration, step_hz, 2.0))
    assert abs(len(steps.peak) - step_hz * duration) <= 1


def test_no_steps_at_rest_or_on_a_trolley() -> None:
    rest = bouncing(30.0, 1.8, 0.0) + np.random.default_rng(0).normal(0, 0.05, (3000, 3))
    assert len(detect_steps(rest).peak) == 0
    assert len(detect_steps(synthesize("trolley", 30.0, seed=0).acc).peak) == 0


def test_steps_are_never_closer_than_the_minimum_interval() -> None:
    steps = detect_steps(bouncing(20.0, 5.0, 4.0))  # faster than anyone walks
    assert len(steps.peak) > 0
    assert np.diff(steps.peak).min() >= MIN_STEP_S * RATE


def test_weinberg_length_of_a_pure_bounce() -> None:
    amp, k = 2.0, 0.5
    steps = detect_steps(bouncing(30.0, 1.8, amp))
    lengths = k * weinberg_feature(steps)[1:]  # the first step's span starts at a guess
    # Inside the pass band the filtered bounce keeps its amplitude: range = 2 amp.
    assert np.median(lengths) == pytest.approx(k * (2 * amp) ** 0.25, rel=0.03)


def test_pdr_walks_straight_and_as_far_as_its_steps_without_rotation() -> None:
    k = 0.5
    acc = bouncing(40.0, 1.8, 2.0, rest_s=5.0)
    track = pdr(recording(acc), k=k)
    steps = detect_steps(acc)
    last = pose_indices(len(acc))[-1]
    done = steps.peak <= last
    assert np.all(track.xy[:, 1] == 0.0) and np.all(np.diff(track.xy[:, 0]) >= 0)
    assert track.xy[-1, 0] == pytest.approx(k * weinberg_feature(steps)[done].sum())
    assert track.xy[track.t < 4.0, 0].max() == 0.0  # no motion before the first step


def test_pdr_heading_is_the_integrated_rotation_about_up() -> None:
    omega = 0.2
    acc = bouncing(30.0, 1.8, 2.0)
    gyro = np.tile([0.0, 0.0, omega], (len(acc), 1))
    track = pdr(recording(acc, gyro), k=0.5)
    idx = pose_indices(len(acc))
    np.testing.assert_allclose(track.psi, omega * (idx + 1) / RATE, atol=1e-9)


def test_weinberg_fit_recovers_a_known_constant() -> None:
    k_true = 0.43
    acc = bouncing(60.0, 1.7, 2.5, rest_s=3.0)
    steps = detect_steps(acc)
    dist = speed_profile(steps, k_true * weinberg_feature(steps), len(acc))
    t = np.arange(len(acc)) / RATE
    gt = GroundTruth(t=t, xy=np.column_stack([np.cumsum(dist), np.zeros(len(acc))]))
    fit = fit_weinberg([recording(acc, gt=gt)])
    assert fit.k == pytest.approx(k_true, rel=1e-9)
    assert fit.rms_residual_m == pytest.approx(0.0, abs=1e-9)
    assert fit.steps == len(steps.peak) - 1  # all but the first (its start is a guess)


# --- SINS -----------------------------------------------------------------------------------


def test_sins_stays_put_at_rest_whatever_the_tilt() -> None:
    n = 3000
    tilt = rodrigues(np.array([[0.3, -0.5, 0.1]]))[0]  # device -> world
    acc = np.tile(tilt.T @ [0.0, 0.0, GRAVITY], (n, 1))
    track = sins(recording(acc))
    assert np.abs(track.xy).max() < 1e-9


def test_sins_spinning_in_place_turns_without_moving() -> None:
    omega, n = 0.5, 2000
    gyro = np.tile([0.0, 0.0, omega], (n, 1))
    track = sins(recording(np.tile([0.0, 0.0, GRAVITY], (n, 1)), gyro))
    assert np.abs(track.xy).max() < 1e-9
    np.testing.assert_allclose(track.psi, omega * track.t, atol=1e-9)


def test_sins_double_integrates_a_constant_acceleration() -> None:
    a, rest_s, n = 0.3, 1.0, 3000
    acc = np.tile([0.0, 0.0, GRAVITY], (n, 1))
    acc[int(rest_s * RATE) :, 0] = a
    track = sins(recording(acc))
    moving = track.t[-1] - rest_s
    assert track.xy[-1, 0] == pytest.approx(a * moving**2 / 2, rel=1e-2)
    assert abs(track.xy[-1, 1]) < 1e-9


def test_sins_follows_a_perfect_imu_and_drifts_with_a_real_one() -> None:
    """Noise-free synthetic sensors are exact derivatives of the motion: SINS must track them,
    which checks the frames and signs; the same walk with phone-grade noise must drift."""

    def error_at_30s(noise: bool) -> float:
        rec = synthesize("handheld", 31.0, seed=2, noise=noise)
        assert rec.gt is not None
        c = compare(sins(rec), rec.gt)
        return float(c.errors[np.argmin(np.abs(c.t - 30.0))])

    assert error_at_30s(noise=False) < 1.0
    assert error_at_30s(noise=True) > 10.0


# --- real walks -----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def real(data_root: Path) -> dict[str, Recording]:
    """Two short test-split walks where the methods separate (ADVIO, RIDI), on the 100 Hz grid."""
    paths = {"advio": "advio/advio-09", "ridi": "ridi_ethanjiang_subset/ds_Ridi/dan_handheld2"}
    return {k: on_grid(load_recording(data_root / p)) for k, p in paths.items()}


@pytest.mark.parametrize("source", ["advio", "ridi"])
def test_pdr_beats_standing_still(real: dict[str, Recording], source: str) -> None:
    rec = real[source]
    assert rec.gt is not None
    ours = score(compare(pdr(rec), rec.gt))
    floor = score(compare(still(rec), rec.gt))
    assert ours.ate < 0.8 * floor.ate
    assert ours.rpe10 < 0.8 * floor.rpe10


@pytest.mark.parametrize("source", ["advio", "ridi"])
def test_sins_diverges_on_a_real_walk(real: dict[str, Recording], source: str) -> None:
    rec = real[source]
    assert rec.gt is not None
    c = compare(sins(rec), rec.gt)

    def error_near(t: float) -> float:
        return float(np.median(c.errors[np.abs(c.t - t) <= 1.0]))

    # Linear growth would double the error from 20 s to 40 s; SINS grows far faster.
    assert error_near(40.0) > 2.5 * error_near(20.0)
    assert score(c).ate > 10.0 * score(compare(pdr(rec), rec.gt)).ate


def test_packaged_weinberg_k_is_the_training_split_fit(data_root: Path) -> None:
    """weinberg.json must be current, and must come from training sequences only."""
    packaged = json.loads(
        resources.files("ionet.core.baselines").joinpath("weinberg.json").read_text()
    )
    train = [on_grid(r) for r in select(find_recordings(data_root), "train")]
    assert set(packaged["sequences"]) == {r.name for r in train}
    fit = fit_weinberg(train)
    assert fit.k == pytest.approx(packaged["k"], rel=1e-9)
    assert weinberg_k() == packaged["k"]
    assert 0.3 < fit.k < 0.7 and math.isfinite(fit.rms_residual_m)
