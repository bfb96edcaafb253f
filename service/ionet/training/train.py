"""Fit one IONet model: train split for the weights, val split for early stopping only."""

from __future__ import annotations

import json
import logging
import time
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from ionet.core.features import FeatureSpec, decode, model_input
from ionet.core.readers import find_recordings
from ionet.core.recording import Recording
from ionet.training.config import TrainConfig
from ionet.training.data import (
    Augment,
    Sampler,
    Track,
    input_stats,
    load_tracks,
    output_scale,
    targets,
)
from ionet.training.graph import InGraph
from ionet.training.model import IONet, build_network
from ionet.training.selection_scores import Predictor, evaluate

log = logging.getLogger("ionet.train")
CHECKPOINT = "checkpoint.pt"
SUMMARY = "summary.json"


def spec_for(cfg: TrainConfig, train: list[Track], rng: np.random.Generator) -> FeatureSpec:
    """The feature spec with normalisation fitted on the training windows."""
    spec = FeatureSpec(
        frame=cfg.frame, heading=cfg.heading, offset=cfg.offset, in_graph=cfg.network == "stride"
    )
    mean, std = input_stats(train, spec, rng)
    spec = replace(spec, mean=mean, std=std)
    return replace(spec, output_scale=output_scale(train, cfg.labels, spec))


Servable = IONet | InGraph  # what `load_checkpoint` returns and `export` writes out


def servable(net: IONet, spec: FeatureSpec) -> Servable:
    """The module that is exported: the network, wrapped with its pre-processing if in-graph."""
    return InGraph(net, spec) if spec.in_graph else net


def scaled_output(model: Servable, w: np.ndarray, spec: FeatureSpec) -> torch.Tensor:
    """[B,2] unit-scaled outputs (the loss's space) for raw windows w [B,T,6]."""
    if isinstance(model, InGraph):
        return model.scaled(torch.from_numpy(w.astype(np.float32)))
    return model(torch.from_numpy(model_input(w, spec)))


def torch_predictor(model: Servable, spec: FeatureSpec) -> Predictor:
    """Raw windows -> (dl, dpsi) through the torch network and the serving decode path."""

    def predict(w: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            if isinstance(model, InGraph):
                return model(torch.from_numpy(w.astype(np.float32))).numpy().astype(np.float64)
            raw = model(torch.from_numpy(model_input(w, spec))).numpy()
        return decode(raw, w, spec)

    return predict


def init_head_bias(net: IONet, train: list[Track], label_kind: str, spec: FeatureSpec) -> None:
    """Start the head at the mean target: dl's mean is several of its stds away from zero,
    which Adam at the paper's learning rate would need thousands of steps to walk to."""
    y = np.concatenate([t.labels(label_kind)[t.valid] for t in train])
    with torch.no_grad():
        net.head.bias[0] = float(np.mean(y[:, 0]) / spec.output_scale[0])


def loss_fn(out: torch.Tensor, y: torch.Tensor, kappa: float) -> torch.Tensor:
    """The paper's ||dl - dl~||^2 + kappa ||dpsi - dpsi~||^2, on unit-scaled targets."""
    return ((out[:, 0] - y[:, 0]) ** 2).mean() + kappa * ((out[:, 1] - y[:, 1]) ** 2).mean()


def val_loss(model: Servable, tracks: list[Track], spec: FeatureSpec, cfg: TrainConfig) -> float:
    sampler = Sampler(tracks, cfg.labels, 10, Augment())
    kappa = 0.0 if cfg.heading == "gyro" else cfg.kappa
    total, n = 0.0, 0
    with torch.no_grad():
        for w, y in sampler.epoch(np.random.default_rng(0), 1024):
            t = torch.from_numpy(targets(w, y, spec).astype(np.float32))
            total += float(loss_fn(scaled_output(model, w, spec), t, kappa)) * len(w)
            n += len(w)
    return total / max(n, 1)


def fit(
    cfg: TrainConfig,
    data_root: Path,
    out_dir: Path,
    recordings: list[Recording] | None = None,
    progress: bool = True,
    table: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Train, keep the epoch with the lowest val loss, write checkpoint + summary to out_dir."""
    # Denormal floats made the first epochs' backward passes about 6x slower. Flushing them
    # is the process's floating-point state: it is undone after, or what runs next in the
    # process (scoring, a test's float strategies) would run with it.
    torch.set_flush_denormal(True)
    try:
        return _fit(cfg, data_root, out_dir, recordings, progress, table)
    finally:
        torch.set_flush_denormal(False)


def _fit(
    cfg: TrainConfig,
    data_root: Path,
    out_dir: Path,
    recordings: list[Recording] | None,
    progress: bool,
    table: dict[str, Any] | None,
) -> dict[str, Any]:
    torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    out_dir.mkdir(parents=True, exist_ok=True)
    recs = find_recordings(data_root) if recordings is None else recordings
    train = load_tracks(data_root, cfg.attachment, cfg.sources, "train", cfg.offset, recs, table)
    val = load_tracks(data_root, cfg.attachment, cfg.val_sources, "val", cfg.offset, recs, table)
    if not train or not val:
        raise ValueError(f"{cfg.attachment} from {cfg.sources}: no train or no val recordings")
    spec = spec_for(cfg, train, rng)
    augment = Augment.parse(cfg.augment)
    sampler = Sampler(train, cfg.labels, cfg.train_stride, augment, cfg.offset)
    net = build_network(cfg.network, cfg.hidden, cfg.layers, cfg.dropout, cfg.embed, cfg.chunk)
    init_head_bias(net, train, cfg.labels, spec)
    model = servable(net, spec)
    opt = torch.optim.AdamW(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    kappa = 0.0 if cfg.heading == "gyro" else cfg.kappa
    log.info(
        "%s: %d train tracks (%d windows/epoch), %d val tracks",
        cfg.attachment,
        len(train),
        sampler.count(),
        len(val),
    )

    history: list[dict[str, Any]] = []
    best: dict[str, Any] = {"val_loss": float("inf")}
    best_state = {k: v.clone() for k, v in net.state_dict().items()}
    start = time.monotonic()
    for epoch in range(1, cfg.epochs + 1):
        t0 = time.monotonic()
        net.train()
        bar = tqdm(
            sampler.epoch(rng, cfg.batch),
            total=-(-sampler.count() // cfg.batch),
            desc=f"epoch {epoch}",
            disable=not progress,
            leave=False,
        )
        losses = _train_epoch(model, opt, bar, spec, kappa)
        train_s = time.monotonic() - t0
        net.eval()
        vl = val_loss(model, val, spec, cfg)
        metrics = evaluate(torch_predictor(model, spec), val)
        row = {
            "epoch": epoch,
            "train_loss": float(np.mean(losses)),
            "val_loss": vl,
            "val_ate": metrics["ate"],
            "val_rpe10": metrics["rpe10"],
            "val_distance_ratio": metrics["distance_ratio"],
            "train_s": train_s,
            "epoch_s": time.monotonic() - t0,
        }
        history.append(row)
        _log_epoch(row)
        if vl < best["val_loss"]:
            best = {**row, "val": metrics}
            best_state = {k: v.clone() for k, v in net.state_dict().items()}
        elif epoch - best["epoch"] >= cfg.patience:
            log.info("early stop: val loss has not improved for %d epochs", cfg.patience)
            break
        if time.monotonic() - start > 60 * cfg.max_minutes:
            log.info("time budget of %.0f min reached", cfg.max_minutes)
            break
    net.load_state_dict(best_state)
    summary = {
        "config": asdict(cfg),
        "spec": spec.to_dict(),
        "train_tracks": [t.name for t in train],
        "val_tracks": [t.name for t in val],
        "windows_per_epoch": sampler.count(),
        "history": history,
        "best_epoch": best["epoch"],
        "val": best["val"],
        "train_seconds": time.monotonic() - start,
        "seconds_per_epoch": float(np.mean([h["train_s"] for h in history])),
        "torch": torch.__version__,
    }
    torch.save({"state_dict": net.state_dict(), "summary": summary}, out_dir / CHECKPOINT)
    (out_dir / SUMMARY).write_text(json.dumps(summary, indent=1))
    return summary


def _train_epoch(
    model: Servable,
    opt: torch.optim.Optimizer,
    bar: tqdm,
    spec: FeatureSpec,
    kappa: float,
) -> list[float]:
    """One pass over the epoch's batches (`bar` yields them); each batch's loss, the last
    ones' mean shown on the bar."""
    losses = []
    for w, y in bar:
        t = torch.from_numpy(targets(w, y, spec).astype(np.float32))
        opt.zero_grad()
        loss = loss_fn(scaled_output(model, w, spec), t, kappa)
        loss.backward()
        opt.step()
        losses.append(loss.item())
        bar.set_postfix(loss=f"{np.mean(losses[-20:]):.3f}")
    return losses


def _log_epoch(row: dict[str, Any]) -> None:
    log.info(
        "epoch %d  train %.4f  val %.4f  val ATE %.2f m  RPE10 %.2f m  dist x%.2f  "
        "(%.0f s train, %.0f s total)",
        row["epoch"],
        row["train_loss"],
        row["val_loss"],
        row["val_ate"],
        row["val_rpe10"],
        row["val_distance_ratio"],
        row["train_s"],
        row["epoch_s"],
    )


def load_checkpoint(run_dir: Path) -> tuple[Servable, dict[str, Any]]:
    """The trained model as it is exported (eval mode) and its summary from a run directory."""
    ckpt = torch.load(run_dir / CHECKPOINT, map_location="cpu", weights_only=False)
    cfg = ckpt["summary"]["config"]
    net = build_network(
        cfg.get("network", "ionet"),
        cfg["hidden"],
        cfg["layers"],
        cfg["dropout"],
        cfg.get("embed", 64),
        cfg.get("chunk", 10),
    )
    net.load_state_dict(ckpt["state_dict"])
    return servable(net, FeatureSpec.from_dict(ckpt["summary"]["spec"])).eval(), ckpt["summary"]
