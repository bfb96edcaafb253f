"""The attachment classifier with its features in the graph: the numpy features' numbers, the
shipped file's probabilities bit for bit those of the numpy path, alone or batched."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
onnx = pytest.importorskip("onnx")

from ionet.core.classifier_features import FEATURE_NAMES, window_features  # noqa: E402
from ionet.core.registry import (  # noqa: E402
    DEFAULT_MODELS_DIR,
    MANIFEST,
    AttachmentClassifier,
    ModelRegistry,
    open_session,
    sha256_of,
)
from ionet.core.synthetic import synthesize  # noqa: E402
from ionet.core.windows import stride_ends, windows_at  # noqa: E402
from ionet.training.classifier import CHECKPOINT, AttachmentMLP  # noqa: E402
from ionet.training.classifier_graph import ClassifierFeatures, InGraphClassifier  # noqa: E402
from ionet.training.export import export_classifier, ort_session  # noqa: E402
from ionet.training.manifest_rules import classifier_entry  # noqa: E402

pytestmark = pytest.mark.torch


@pytest.fixture(scope="module")
def with_still(windows) -> np.ndarray:
    """The shared windows and a phone lying still (no power in any band)."""
    still = np.zeros((1, 200, 6), dtype=np.float32)
    still[:, :, 2] = 9.81
    return np.concatenate([windows, still])


def test_in_graph_features_are_the_numpy_features(with_still) -> None:
    n = len(FEATURE_NAMES)
    got = ClassifierFeatures([0.0] * n, [1.0] * n)(torch.from_numpy(with_still)).numpy()
    np.testing.assert_allclose(got, window_features(with_still), rtol=1e-6, atol=1e-6)


def test_exported_classifier_is_batch_invariant(tmp_path: Path, with_still) -> None:
    n = len(FEATURE_NAMES)
    torch.manual_seed(0)
    net = InGraphClassifier(AttachmentMLP(n, 4), [0.1] * n, [2.0] * n, 200)
    path = tmp_path / "classifier.onnx"
    export_classifier(net, path, 200)
    sess = ort_session(path)
    full = sess.run(None, {"windows": with_still})[0]
    alone = np.concatenate([sess.run(None, {"windows": w[None]})[0] for w in with_still])
    assert np.array_equal(full, alone)
    with torch.no_grad():
        np.testing.assert_allclose(full, net(torch.from_numpy(with_still)).numpy(), atol=1e-6)


def _features_input(classifier: Path, out: Path) -> None:
    """The shipped graph cut after its standardisation: a classifier as exported before the
    features moved into the graph (it takes the standardised features)."""
    model = onnx.load(str(classifier))
    standardised = next(n for n in reversed(model.graph.node) if n.op_type == "Div").output[0]
    onnx.utils.extract_model(str(classifier), str(out), [standardised], ["proba"])
    cut = onnx.load(str(out))
    cut.graph.input[0].name = "features"
    for node in cut.graph.node:
        node.input[:] = ["features" if i == standardised else i for i in node.input]
    onnx.save(cut, str(out))


def test_shipped_classifier_equals_its_numpy_feature_path(tmp_path: Path, windows) -> None:
    """The same MLP served both ways (a models/ folder exported before 21 Dec still loads):
    the probabilities agree bit for bit."""
    old = tmp_path / "models"
    shutil.copytree(DEFAULT_MODELS_DIR, old)
    manifest = json.loads((old / MANIFEST).read_text())
    entry = manifest["classifier"]
    assert entry["input"] == "windows"
    _features_input(DEFAULT_MODELS_DIR / entry["file"], old / entry["file"])
    del entry["input"]
    entry["sha256"] = sha256_of(old / entry["file"])
    (old / MANIFEST).write_text(json.dumps(manifest))
    legacy, shipped = ModelRegistry.load(old).classifier, ModelRegistry.load().classifier
    assert legacy is not None and shipped is not None
    assert not legacy.in_graph and shipped.in_graph
    assert np.array_equal(legacy.predict_proba(windows), shipped.predict_proba(windows))


def test_export_writes_the_classifier_with_its_features_in_the_graph(tmp_path: Path) -> None:
    """`ionet export --classifier RUN`'s entry: raw windows in, and the numpy path's
    probabilities from the run's own MLP and standardisation."""
    n = len(FEATURE_NAMES)
    torch.manual_seed(1)
    mlp = AttachmentMLP(n, 4, 8)
    rng = np.random.default_rng(0)
    mean, std = rng.normal(size=n).tolist(), rng.uniform(0.5, 2.0, size=n).tolist()
    summary = {
        "config": {"hidden": 8},
        "classes": ["handheld", "pocket", "handbag", "trolley"],
        "features": list(FEATURE_NAMES),
        "feature_mean": mean,
        "feature_std": std,
        "switch_windows": 10,
        "best_epoch": 3,
        "train_windows_per_class": {},
        "splits": {},
        "val": {},
        "test": {},
        "train_seconds": 1.0,
    }
    run = tmp_path / "run"
    run.mkdir()
    torch.save({"state_dict": mlp.state_dict(), "summary": summary}, run / CHECKPOINT)
    entry = classifier_entry(run, tmp_path)
    assert entry["input"] == "windows"
    sess = open_session(tmp_path, entry, [None, 200, 6], [None, 4], 1)
    w = synthesize("pocket", 10.0, seed=3)
    windows = windows_at(w.imu, stride_ends(len(w.t))).astype(np.float32)
    got = AttachmentClassifier(entry, sess).predict_proba(windows)
    f = (window_features(windows) - np.float32(mean)) / np.float32(std)
    with torch.no_grad():
        want = mlp(torch.from_numpy(f.astype(np.float32))).numpy()
    np.testing.assert_allclose(got, want, atol=1e-6)
