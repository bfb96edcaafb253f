"""Odometry and classifier features: geometry, heading modes, batch independence."""

from __future__ import annotations

import numpy as np
import pytest

from ionet.core.classifier_features import FEATURE_NAMES, window_features
from ionet.core.features import (
    FeatureSpec,
    alignment_rotations,
    decode,
    gravity_align,
    model_input,
    up_vectors,
)
from ionet.core.heading import window_yaw_change
from ionet.core.recording import GRAVITY
from ionet.core.synthetic import synthesize
from ionet.core.windows import make_windows


def random_rotations(n: int, rng: np.random.Generator) -> np.ndarray:
    q, _ = np.linalg.qr(rng.normal(size=(n, 3, 3)))
    return q * np.sign(np.linalg.det(q))[:, None, None]


@pytest.fixture(scope="module")
def windows() -> np.ndarray:
    rec = synthesize("pocket", 20.0, seed=3)
    w, _ = make_windows(rec.imu)
    return w[20:52].astype(np.float32)


def test_alignment_takes_up_to_plus_z_for_any_attitude_including_upside_down() -> None:
    rng = np.random.default_rng(0)
    up = np.vstack([rng.normal(size=(200, 3)), [[0, 0, -1.0]], [[1e-3, 0, -1.0]], [[0, 0, 1.0]]])
    up /= np.linalg.norm(up, axis=1, keepdims=True)
    rot = alignment_rotations(up)
    np.testing.assert_allclose(np.einsum("bij,bj->bi", rot, up), [[0, 0, 1.0]] * len(up), atol=1e-9)
    np.testing.assert_allclose(
        np.einsum("bij,bkj->bik", rot, rot), np.tile(np.eye(3), (len(up), 1, 1)), atol=1e-9
    )
    np.testing.assert_allclose(np.linalg.det(rot), 1.0, atol=1e-9)


def test_gravity_frame_removes_tilt_but_keeps_yaw_rate(windows: np.ndarray) -> None:
    rng = np.random.default_rng(1)
    tilt = random_rotations(len(windows), rng)
    tilted = np.concatenate(
        [
            np.einsum("bij,btj->bti", tilt, windows[:, :, :3]),
            np.einsum("bij,btj->bti", tilt, windows[:, :, 3:]),
        ],
        axis=2,
    )
    a, b = gravity_align(windows), gravity_align(tilted)
    np.testing.assert_allclose(up_vectors(a), [[0, 0, 1.0]] * len(a), atol=1e-9)
    # Same vertical components whatever the phone's attitude; yaw rate is the z gyro.
    np.testing.assert_allclose(a[:, :, 2], b[:, :, 2], atol=1e-6)
    np.testing.assert_allclose(a[:, :, 5], b[:, :, 5], atol=1e-6)
    np.testing.assert_allclose(
        a[:, -10:, 5].sum(axis=1) / 100.0, window_yaw_change(windows), atol=1e-9
    )


def test_model_input_normalises_and_checks_shape(windows: np.ndarray) -> None:
    spec = FeatureSpec(frame="device", mean=(1.0,) * 6, std=(2.0,) * 6)
    np.testing.assert_allclose(model_input(windows, spec), (windows - 1.0) / 2.0, rtol=1e-6)
    assert model_input(windows, spec).dtype == np.float32
    with pytest.raises(ValueError, match="windows must be"):
        model_input(windows[:, :100], spec)


@pytest.mark.parametrize("heading", ["learned", "gyro", "gyro_corrected"])
def test_decode_heading_modes(windows: np.ndarray, heading: str) -> None:
    spec = FeatureSpec(heading=heading, output_scale=(0.5, 0.1))
    raw = np.tile([[2.0, 1.0]], (len(windows), 1))
    out = decode(raw, windows, spec)
    gyro = window_yaw_change(windows)
    np.testing.assert_allclose(out[:, 0], 1.0)
    expected = {"learned": 0.1, "gyro": gyro, "gyro_corrected": gyro + 0.1}[heading]
    np.testing.assert_allclose(out[:, 1], expected)


@pytest.mark.parametrize("frame", ["device", "gravity"])
def test_features_of_a_window_do_not_depend_on_its_batch(windows: np.ndarray, frame: str) -> None:
    spec = FeatureSpec(frame=frame, heading="gyro")
    full = model_input(windows, spec)
    alone = np.concatenate([model_input(windows[i : i + 1], spec) for i in range(len(windows))])
    assert np.array_equal(full, alone)
    raw = np.ones((len(windows), 2))
    dec = np.concatenate(
        [decode(raw[i : i + 1], windows[i : i + 1], spec) for i in range(len(windows))]
    )
    assert np.array_equal(decode(raw, windows, spec), dec)
    f = window_features(windows)
    assert np.array_equal(
        f, np.concatenate([window_features(windows[i : i + 1]) for i in range(len(windows))])
    )


def test_spec_round_trips_through_the_manifest_form() -> None:
    spec = FeatureSpec(
        frame="gravity", heading="gyro_corrected", mean=tuple(range(6)), output_scale=(0.03, 0.02)
    )
    d = spec.to_dict()
    assert d["units"][0] == "m/s^2" and d["feature_order"][3] == "gx"
    assert FeatureSpec.from_dict({**d, "unrelated": 1}) == spec
    with pytest.raises(ValueError, match="heading"):
        FeatureSpec(heading="compass")


def test_classifier_features_see_where_gravity_sits() -> None:
    flat = np.zeros((1, 200, 6))
    flat[:, :, 2] = GRAVITY
    upright = np.zeros((1, 200, 6))
    upright[:, :, 1] = GRAVITY
    f = window_features(np.concatenate([flat, upright]))
    assert f.shape == (2, len(FEATURE_NAMES)) and np.isfinite(f).all()
    up = [FEATURE_NAMES.index(n) for n in ("up_x", "up_y", "up_z")]
    np.testing.assert_allclose(f[:, up], [[0, 0, 1], [0, 1, 0]], atol=1e-6)
