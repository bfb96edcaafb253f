"""Training pipeline: labels, augmentation, a short fit, ONNX parity and int8 quantisation."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from ionet.core.features import FeatureSpec, model_input, up_vectors  # noqa: E402
from ionet.core.heading import window_yaw_change  # noqa: E402
from ionet.core.integrate import integrate  # noqa: E402
from ionet.core.metrics import ate, compare  # noqa: E402
from ionet.core.motion import MotionDetector  # noqa: E402
from ionet.core.readers import find_recordings  # noqa: E402
from ionet.core.synthetic import synthesize  # noqa: E402
from ionet.training.config import TrainConfig  # noqa: E402
from ionet.training.data import (  # noqa: E402
    Augment,
    Sampler,
    build_track,
    jitter_track,
    load_tracks,
)
from ionet.training.export import (  # noqa: E402
    QUANTIZED_LSTM,
    export_odometry,
    op_types,
    parity,
    quantize_int8,
)
from ionet.training.model import IONet  # noqa: E402
from ionet.training.train import fit, load_checkpoint, loss_fn  # noqa: E402

pytestmark = pytest.mark.torch
torch.set_num_threads(1)


@pytest.fixture(scope="module")
def track():
    return build_track(synthesize("handheld", 40.0, seed=1))


def test_both_label_kinds_integrate_back_to_the_track(track) -> None:
    path = float(np.sum(np.linalg.norm(np.diff(track.gt.xy, axis=0), axis=1)))
    # Travel labels reproduce the track; smoothed ones cut corners a little (their heading
    # lags half a second in turns) but stay within 2 % of the path.
    for kind, tol in (("travel", 0.05), ("smoothed", 0.02 * path)):
        lab = track.labels(kind)
        traj = integrate(track.t[track.ends], lab[:, 0], lab[:, 1])
        assert ate(compare(traj, track.gt)) < tol, kind


def test_smoothed_heading_sways_less_than_the_stride_heading(track) -> None:
    assert np.std(track.smoothed[:, 1]) < 0.7 * np.std(track.travel[:, 1])


def test_rotation_about_gravity_keeps_up_and_yaw_rate(track) -> None:
    w = Sampler([track], "travel", 10, Augment()).epoch(np.random.default_rng(0), 32)
    raw, _ = next(w)
    rot = Augment(rotation=True).apply(raw, np.random.default_rng(1))
    np.testing.assert_allclose(up_vectors(rot), up_vectors(raw), atol=1e-9)
    np.testing.assert_allclose(window_yaw_change(rot), window_yaw_change(raw), atol=1e-9)
    assert np.abs(rot[:, :, 0] - raw[:, :, 0]).max() > 0.1
    np.testing.assert_allclose(
        np.linalg.norm(rot[:, :, :3], axis=2), np.linalg.norm(raw[:, :, :3], axis=2), rtol=1e-6
    )


def test_rest_windows_stop_or_set_off_at_the_devices_own_rest(track) -> None:
    sampler = Sampler([track], "smoothed", 10, Augment(rest=True))
    assert sampler.still["synthetic"] is not None  # from the walk's still start
    raw, y = next(Sampler([track], "smoothed", 10, Augment()).epoch(np.random.default_rng(0), 512))
    got, labels = sampler.rest_windows(raw, y, ["synthetic"] * len(raw), np.random.default_rng(1))
    rows = np.any(got != raw, axis=2)  # [B, T]: the samples made rest
    changed = rows.any(axis=1)
    assert 0.1 * len(raw) < changed.sum() < 0.3 * len(raw)
    assert (labels[~changed] == y[~changed]).all()
    det = MotionDetector()
    starts = 0
    for w, rest, lab, orig in zip(
        got[changed], rows[changed], labels[changed], y[changed], strict=True
    ):
        if not rest[-1]:  # setting off: rest first, then the walk with its own label
            starts += 1
            assert rest[0] and (lab == orig).all()
            continue
        n = int(np.argmin(rest[::-1])) if not rest.all() else len(w)
        if n >= 10:  # the stride wholly at rest: no motion, and it reads as rest
            assert (lab == 0).all()
            det.restart()
            assert not det.update(w[-10:], 10)
        else:  # stopped within the stride: its walked share
            np.testing.assert_allclose(lab, orig * (10 - n) / 10)
        assert np.linalg.norm(w[-5:, :3].mean(axis=0)) == pytest.approx(9.8, abs=0.3)
    assert 0 < starts < changed.sum()


def test_clock_jitter_goes_through_the_resampler_and_keeps_labels(track) -> None:
    j = jitter_track(track, np.random.default_rng(0))
    assert abs(len(j.t) - len(track.t)) <= 2
    np.testing.assert_allclose(np.diff(j.t), 0.01, atol=1e-9)
    assert not np.array_equal(j.imu[: len(track.imu) - 2], track.imu[: len(j.imu) - 2])
    ok = j.valid[: len(track.valid)] & track.valid[: len(j.valid)]
    n = ok.sum()
    assert abs(j.travel[: len(ok)][ok, 0].sum() - track.travel[: len(ok)][ok, 0].sum()) < 0.01 * n


def test_network_reads_the_final_state_of_both_directions() -> None:
    net = IONet().eval()
    x = torch.randn(3, 200, 6)
    out, (h_n, _) = net.lstm(x)
    assert torch.allclose(h_n[-2], out[:, -1, :96]) and torch.allclose(h_n[-1], out[:, 0, 96:])
    # The backward summary makes the first sample matter as much as the last one.
    y = net(x)
    x2 = x.clone()
    x2[:, 0] += 3.0
    assert (net(x2) - y).abs().max() > 1e-4


def test_a_few_steps_reduce_the_loss_on_a_fixed_batch(track) -> None:
    torch.manual_seed(0)
    raw, y = next(Sampler([track], "smoothed", 10, Augment()).epoch(np.random.default_rng(0), 32))
    spec = FeatureSpec(frame="gravity", heading="learned", output_scale=(0.05, 0.05))
    x = torch.from_numpy(model_input(raw, spec))
    t = torch.from_numpy((y / 0.05).astype(np.float32))
    net = IONet()
    opt = torch.optim.Adam(net.parameters(), lr=3e-3)
    losses = []
    for _ in range(8):
        opt.zero_grad()
        loss = loss_fn(net(x), t, 1.0)
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert losses[-1] < 0.7 * losses[0]


def _smoke_recordings(data_root: Path | None):
    """Real pocket data when the datasets exist, else synthetic pocket walks."""
    if data_root is not None:
        recs = [r for r in find_recordings(data_root / "oxiod" / "pocket")]
        return recs, None, ("oxiod",)
    recs = [synthesize("pocket", 40.0, seed=s) for s in (0, 1)]
    table = {recs[0].name: "train", recs[1].name: "val"}
    return recs, table, ("synthetic",)


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    # The same location tests/conftest.py resolves; None falls back to synthetic walks.
    data = Path(
        os.environ.get("IONET_DATA", Path(__file__).resolve().parents[3] / "shared" / "datasets")
    )
    root = data if data.is_dir() else None
    recs, table, sources = _smoke_recordings(root)
    cfg = TrainConfig(
        attachment="pocket",
        sources=sources,
        val_sources=sources,
        frame="gravity",
        heading="gyro",
        augment="rotation,bias,scale",
        epochs=1,
        train_stride=200,
        batch=64,
        threads=1,
    )
    out = tmp_path_factory.mktemp("run")
    summary = fit(cfg, root or Path("."), out, recordings=recs, progress=False, table=table)
    return out, summary


def test_training_smoke_writes_a_usable_checkpoint(smoke_run) -> None:
    out, summary = smoke_run
    assert (out / "checkpoint.pt").is_file() and (out / "summary.json").is_file()
    assert len(summary["history"]) == 1 and summary["best_epoch"] == 1
    row = summary["history"][0]
    assert np.isfinite(row["val_loss"]) and np.isfinite(summary["val"]["ate"])
    assert summary["spec"]["frame"] == "gravity" and summary["spec"]["offset"] == 0
    _net, again = load_checkpoint(out)
    assert again["config"] == summary["config"]
    # Training flushes denormals for its own run only: the process computes them again after.
    tiny = torch.tensor([1e-310], dtype=torch.float64)
    assert (tiny * 0.5).item() > 0.0


def test_onnx_export_matches_torch_and_int8_has_a_quantized_lstm(smoke_run, tmp_path) -> None:
    out, _summary = smoke_run
    net, _ = load_checkpoint(out)
    fp32, int8 = tmp_path / "m.fp32.onnx", tmp_path / "m.int8.onnx"
    export_odometry(net, fp32, 200, 6)
    x = np.random.default_rng(0).normal(size=(5, 200, 6)).astype(np.float32)
    assert parity(net, fp32, x) < 1e-5
    assert parity(net, fp32, x[:1]) < 1e-5  # dynamic batch axis
    quantize_int8(fp32, int8)
    ops = op_types(int8)
    assert ops.count(QUANTIZED_LSTM) == 2 and "LSTM" not in ops
    assert int8.stat().st_size < 0.4 * fp32.stat().st_size


def test_load_tracks_splits_by_the_split_file(data_root: Path) -> None:
    recs = find_recordings(data_root / "oxiod" / "pocket")
    parts = {
        s: load_tracks(data_root, "pocket", ("oxiod",), s, recordings=recs)
        for s in ("train", "val", "test")
    }
    dur = {s: sum(t.t[-1] - t.t[0] for t in tr) for s, tr in parts.items()}
    assert dur["train"] > 2.5 * dur["val"] and dur["val"] > 0.8 * dur["test"] > 0
    assert parts["train"][0].t[-1] < parts["val"][0].t[0] < parts["test"][0].t[0]


def test_train_options_default_to_the_config() -> None:
    from dataclasses import fields

    from ionet.cli import build_parser
    from ionet.training.train_command import CONFIG_OPTIONS

    args = build_parser(["train"]).parse_args(["train", "--out", "x"])
    default = TrainConfig()
    assert set(CONFIG_OPTIONS) <= {f.name for f in fields(TrainConfig)}
    assert {k: getattr(args, k) for k in CONFIG_OPTIONS} == {
        k: getattr(default, k) for k in CONFIG_OPTIONS
    }
    assert tuple(args.sources.split(",")) == default.sources
