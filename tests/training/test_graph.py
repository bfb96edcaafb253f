"""The stride network with pre-processing in its graph: same numbers as the numpy path,
one onnxruntime call per batch, batch-invariant, and cheaper than the paper network."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from ionet.core.features import (  # noqa: E402
    REST_FLOOR_MPS,
    FeatureSpec,
    gravity_align,
    gyro_dpsi,
    model_input,
)
from ionet.core.registry import ModelRegistry  # noqa: E402
from ionet.training.export import export_odometry, parity  # noqa: E402
from ionet.training.export_command import export_run  # noqa: E402
from ionet.training.graph import Decode, InGraph, Preprocess  # noqa: E402
from ionet.training.model import IONet, StrideIONet, build_network  # noqa: E402
from ionet.training.train import CHECKPOINT, SUMMARY, torch_predictor  # noqa: E402

pytestmark = pytest.mark.torch
torch.set_num_threads(1)


SPEC = FeatureSpec(
    frame="gravity",
    heading="gyro",
    mean=(0.1, -0.2, 9.7, 0.0, 0.01, -0.01),
    std=(1.0, 1.1, 1.2, 0.4, 0.5, 0.6),
    output_scale=(0.05, 0.01),
    in_graph=True,
)


def test_in_graph_preprocessing_equals_the_numpy_path(windows) -> None:
    assert (gravity_align(windows)[:, :, 2].mean(axis=1) > 5).all()
    got = Preprocess(SPEC)(torch.from_numpy(windows)).numpy()
    np.testing.assert_allclose(got, model_input(windows, SPEC), atol=2e-4)


def test_in_graph_decode_takes_the_gyro_heading(windows) -> None:
    raw = torch.randn(len(windows), 2)
    out = Decode(SPEC)(torch.from_numpy(windows), raw).numpy()
    np.testing.assert_allclose(out[:, 0], raw[:, 0].numpy() * 0.05, rtol=1e-6)
    np.testing.assert_allclose(out[:, 1], gyro_dpsi(windows, SPEC), atol=1e-6)


def test_stride_network_reads_every_stride() -> None:
    net = StrideIONet().eval()
    x = torch.randn(2, 200, 6)
    y = net(x)
    for k in (0, 105, 199):
        x2 = x.clone()
        x2[:, k] += 2.0
        assert (net(x2) - y).abs().max() > 1e-5, k
    assert sum(p.numel() for p in net.parameters()) > 0.5 * sum(
        p.numel() for p in IONet().parameters()
    )


def test_a_chunk_must_divide_the_window() -> None:
    with pytest.raises(ValueError, match="does not divide"):
        build_network("stride", chunk=30)


@pytest.mark.parametrize(("hidden", "chunk"), [(96, 10), (64, 20)])
def test_exported_stride_model_serves_like_torch_and_is_batch_invariant(
    windows, tmp_path, hidden: int, chunk: int
) -> None:
    torch.manual_seed(0)
    # Export rebuilds the network from the checkpoint's config: a size it ignored would not
    # load these weights.
    net = build_network("stride", hidden=hidden, chunk=chunk).eval()
    model = InGraph(net, SPEC).eval()
    path = tmp_path / "m.fp32.onnx"
    export_odometry(model, path, 200, 6)
    assert parity(model, path, windows) < 1e-5
    # Through the registry, as the service runs it: raw windows in, (dl, dpsi) out.
    run = tmp_path / "run"
    run.mkdir()
    cfg = {
        "attachment": "joint",
        "frame": "gravity",
        "heading": "gyro",
        "labels": "smoothed",
        "sources": ["oxiod"],
        "augment": "none",
        "layers": 2,
        "threads": 1,
        "offset": 0,
        "network": "stride",
        "hidden": hidden,
        "dropout": 0.25,
        "embed": 64,
        "chunk": chunk,
    }
    summary = {
        "config": cfg,
        "spec": SPEC.to_dict(),
        "train_tracks": [],
        "val_tracks": [],
        "windows_per_epoch": 0,
        "history": [],
        "best_epoch": 1,
        "train_seconds": 0.0,
        "seconds_per_epoch": 0.0,
        "torch": torch.__version__,
    }
    torch.save({"state_dict": net.state_dict(), "summary": summary}, run / CHECKPOINT)
    (run / SUMMARY).write_text(json.dumps(summary))
    out = tmp_path / "models"
    out.mkdir()
    entry, _ = export_run(run, "m", out)
    # The export writes the floor under the length (docs/motion.md); an untrained network's
    # lengths all lie under it, so it is lifted here to compare them with torch's.
    assert entry["input"]["rest_floor_mps"] == REST_FLOOR_MPS
    entry["input"]["rest_floor_mps"] = 0.0
    manifest = {
        "defaults": {"handheld": "m"},
        "fallback": "m",
        "default_precision": "fp32",
        "models": [entry],
        "classifier": None,
    }
    (out / "manifest.json").write_text(json.dumps(manifest))
    reg = ModelRegistry.load(out, precision="fp32")
    served = reg.model("m").predict(windows)
    np.testing.assert_allclose(served, torch_predictor(model, SPEC)(windows), atol=1e-5)
    alone = np.concatenate([reg.model("m").predict(windows[i : i + 1]) for i in range(9)])
    assert np.array_equal(served[:9], alone)


def test_numpy_and_in_graph_specs_round_trip() -> None:
    d = SPEC.to_dict()
    assert FeatureSpec.from_dict(d) == SPEC
    assert FeatureSpec.from_dict({k: v for k, v in d.items() if k != "in_graph"}) == replace(
        SPEC, in_graph=False
    )
