"""The shipped models/: they load, are verified, batch as measured, and fail loudly."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from ionet.core.features import FeatureSpec
from ionet.core.motion import MotionParams
from ionet.core.recording import ATTACHMENTS
from ionet.core.registry import (
    DEFAULT_MODELS_DIR,
    MANIFEST,
    MAX_RUN_BATCH,
    ModelError,
    ModelRegistry,
)
from ionet.core.synthetic import synthesize
from ionet.core.tracker import Tracker
from ionet.core.windows import StreamShape, make_windows

pytestmark = pytest.mark.skipif(
    not (DEFAULT_MODELS_DIR / MANIFEST).is_file(), reason="no shipped models/manifest.json"
)


@pytest.fixture(scope="module")
def manifest() -> dict:
    return json.loads((DEFAULT_MODELS_DIR / MANIFEST).read_text())


@pytest.fixture(scope="module", params=["fp32", "int8"])
def registry(request) -> ModelRegistry:
    return ModelRegistry.load(precision=request.param)


@pytest.fixture(scope="module")
def windows() -> np.ndarray:
    """Windows of different walks and attachments, as the cross-device batcher mixes them."""
    parts = []
    for k, att in enumerate(ATTACHMENTS):
        w, _ = make_windows(synthesize(att, 12.0, seed=k).imu)
        parts.append(w[::12])
    return np.concatenate(parts).astype(np.float32)


def test_every_attachment_has_a_model_with_the_service_contract(registry, windows) -> None:
    assert set(registry.attachments) == set(ATTACHMENTS)
    for att in ATTACHMENTS:
        m = registry.odometry(att)
        assert (m.window, m.stride, m.offset) == (200, 10, 0)
        assert m.precision == registry.precision and m.attachment in (att, "joint")
        out = m.predict(windows)
        assert out.shape == (len(windows), 2) and out.dtype == np.float64
        assert np.isfinite(out).all()
        assert m.predict(windows[:0]).shape == (0, 2)


def test_default_precision_comes_from_the_manifest(manifest) -> None:
    assert ModelRegistry.load().precision == manifest["default_precision"]


def test_unknown_attachment_goes_to_the_fallback_or_fails_clearly(registry) -> None:
    if registry.fallback:
        assert registry.odometry("body").name == registry.fallback
    else:
        with pytest.raises(ModelError, match="no model for attachment 'body'"):
            registry.odometry("body")


def test_classifier_is_tiny_and_gives_probabilities(registry, windows) -> None:
    clf = registry.classifier
    assert clf is not None and clf.classes == ATTACHMENTS and clf.switch_windows >= 1
    p = clf.predict_proba(windows)
    assert p.shape == (len(windows), 4)
    np.testing.assert_allclose(p.sum(axis=1), 1.0, atol=1e-5)
    assert np.array_equal(p[3:4], clf.predict_proba(windows[3:4]))


def test_batched_windows_match_lone_windows_as_the_manifest_states(registry, windows) -> None:
    claim = registry.manifest["batch_invariance"][registry.precision]["bit_identical"]
    for m in registry.served():
        assert m.batch_invariant == claim
        full = m.predict(windows)
        alone = np.concatenate([m.predict(windows[i : i + 1]) for i in range(len(windows))])
        if claim:
            assert np.array_equal(full, alone), m.name
        else:
            # Dynamic int8 quantisation scales inputs over the whole batch: batching leaks.
            assert not np.array_equal(full, alone), m.name


def test_input_spec_is_recorded_for_every_model(manifest) -> None:
    for entry in manifest["models"]:
        spec = FeatureSpec.from_dict(entry["input"])
        assert spec.rate_hz == 100.0 and spec.offset == entry["output"]["offset"] == 0
        assert entry["input"]["units"] == ["m/s^2"] * 3 + ["rad/s"] * 3
        assert entry["data_licences"] and entry["training"]["split_file"]
        if entry["role"] == "candidate":
            assert {"fp32", "int8"} <= set(entry["files"])
        else:  # references (the paper-size networks) are selectable by name, never served
            assert entry["name"] not in manifest["defaults"].values()
            assert entry["name"] != manifest["fallback"]


def test_reference_models_load_and_run(registry, windows) -> None:
    for entry in registry.manifest["models"]:
        m = registry.model(entry["name"])
        own = registry.precision in entry["files"]
        want = registry.precision if own else next(iter(entry["files"]))
        assert m.precision == want
        assert m.predict(windows[:3]).shape == (3, 2)


@pytest.fixture()
def copy(tmp_path: Path) -> Path:
    dst = tmp_path / "models"
    shutil.copytree(DEFAULT_MODELS_DIR, dst)
    return dst


def test_a_corrupted_file_fails_with_the_hash_mismatch(copy: Path, manifest) -> None:
    name = manifest["models"][0]["files"]["fp32"]["file"]
    data = bytearray((copy / name).read_bytes())
    data[len(data) // 2] ^= 0xFF
    (copy / name).write_bytes(bytes(data))
    with pytest.raises(ModelError, match=f"sha256 mismatch for .*{name}"):
        ModelRegistry.load(copy, precision="fp32")


def test_a_missing_file_and_a_missing_manifest_fail_clearly(copy: Path, manifest) -> None:
    name = manifest["models"][0]["files"]["int8"]["file"]
    (copy / name).unlink()
    with pytest.raises(ModelError, match="model file missing"):
        ModelRegistry.load(copy, precision="int8")
    (copy / MANIFEST).unlink()
    with pytest.raises(ModelError, match=r"no manifest\.json"):
        ModelRegistry.load(copy)


def test_a_spec_that_disagrees_with_the_graph_fails(copy: Path, manifest) -> None:
    changed = json.loads(json.dumps(manifest))
    changed["models"][0]["input"]["window"] = 100
    (copy / MANIFEST).write_text(json.dumps(changed))
    with pytest.raises(ModelError, match=r"input shape .* does not match manifest"):
        ModelRegistry.load(copy, precision="fp32")


def test_wrongly_shaped_windows_are_refused(registry) -> None:
    with pytest.raises(ModelError, match="windows must be"):
        registry.odometry("handheld").predict(np.zeros((2, 100, 6), dtype=np.float32))


def test_batches_above_the_run_limit_are_sliced_without_changing_results(registry, windows):
    big = np.concatenate([windows] * (MAX_RUN_BATCH // len(windows) + 2))
    assert len(big) > MAX_RUN_BATCH
    m = registry.odometry("handheld")
    out = m.predict(big)
    assert out.shape == (len(big), 2)
    if m.batch_invariant:
        assert np.array_equal(out, np.concatenate([m.predict(big[:100]), m.predict(big[100:])]))


def test_gyro_bias_is_read_from_the_manifest_and_off_without_it(copy: Path, manifest) -> None:
    assert ModelRegistry.load(copy, precision="fp32").bias_attachments == frozenset(
        (manifest.get("gyro_bias") or {}).get("attachments", ())
    )
    changed = {**manifest, "gyro_bias": {"attachments": ["trolley"], "params": {"memory": 50}}}
    (copy / MANIFEST).write_text(json.dumps(changed))
    reg = ModelRegistry.load(copy, precision="fp32")
    assert reg.bias_attachments == {"trolley"} and reg.bias_params.memory == 50


def test_the_motion_stage_is_on_unless_the_manifest_turns_it_off(copy: Path, manifest) -> None:
    assert ModelRegistry.load(copy, precision="fp32").motion_params == MotionParams(
        **manifest["motion"]["params"]
    )
    (copy / MANIFEST).write_text(json.dumps({**manifest, "motion": None}))
    assert ModelRegistry.load(copy, precision="fp32").motion_params is None


def test_the_stream_shape_comes_from_the_served_models_and_must_agree(copy: Path, manifest) -> None:
    assert ModelRegistry.load(copy, precision="fp32").stream_shape() == StreamShape(200, 10, 100.0)
    changed = json.loads(json.dumps(manifest))
    other = next(m for m in changed["models"] if m["name"] == "handheld-gyro")
    other["input"]["rate_hz"] = 50.0
    changed["defaults"]["handheld"] = "handheld-gyro"
    (copy / MANIFEST).write_text(json.dumps(changed))
    reg = ModelRegistry.load(copy, precision="fp32")
    with pytest.raises(ValueError, match=r"served models differ in \(window, stride, rate_hz\)"):
        reg.stream_shape()
    changed["defaults"] = dict.fromkeys(changed["defaults"], "handheld-gyro")
    changed["fallback"] = "handheld-gyro"
    (copy / MANIFEST).write_text(json.dumps(changed))
    reg = ModelRegistry.load(copy, precision="fp32")
    assert reg.stream_shape().strides_per_s == 5.0
    assert Tracker(reg).resampler.rate_hz == 50.0  # the samples go onto the models' grid
