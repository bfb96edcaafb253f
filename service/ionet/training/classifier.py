"""The attachment classifier: summary features per window, a tiny MLP, switch hysteresis.

Fitted on train windows with class-balanced weights (pocket and handbag have a few minutes
each, handheld over an hour), stopped on val loss; the number of consecutive windows a switch
needs is the smallest that makes no wrong switch on any val recording.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from ionet.core.attachment import AttachmentDetector
from ionet.core.classifier_features import FEATURE_NAMES, window_features
from ionet.core.readers import find_recordings
from ionet.core.recording import ATTACHMENTS
from ionet.training.data import JOINT, SOURCES, Track, all_windows, load_tracks

log = logging.getLogger("ionet.train")
CHECKPOINT = "classifier.pt"
SUMMARY = "summary.json"
MAX_SWITCH_WINDOWS = 50  # 5 s at one window per 0.1 s: beyond that a switch is too late


@dataclass
class ClassifierConfig:
    sources: tuple[str, ...] = SOURCES
    hidden: int = 32
    epochs: int = 2000
    patience: int = 100
    lr: float = 3e-3
    weight_decay: float = 1e-4
    seed: int = 0
    threads: int = 2


class AttachmentMLP(nn.Module):
    """Standardised features -> class probabilities (softmax inside, as shipped)."""

    def __init__(self, n_features: int, n_classes: int, hidden: int = 32) -> None:
        super().__init__()
        self.net = nn.Sequential(
            nn.Linear(n_features, hidden), nn.ReLU(), nn.Linear(hidden, n_classes)
        )

    def logits(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.softmax(self.net(x), dim=1)


def track_features(tracks: list[Track]) -> list[np.ndarray]:
    """Per-track [K, F] features of every window, in stream order."""
    out = []
    for tr in tracks:
        w = all_windows(tr)
        out.append(
            np.concatenate([window_features(w[i : i + 2048]) for i in range(0, len(w), 2048)])
        )
    return out


def stack(tracks: list[Track], feats: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    y = np.concatenate(
        [
            np.full(len(f), ATTACHMENTS.index(t.attachment))
            for t, f in zip(tracks, feats, strict=True)
        ]
    )
    return np.concatenate(feats), y


def confusion(y: np.ndarray, pred: np.ndarray, n: int) -> list[list[int]]:
    """Rows: true class; columns: predicted class."""
    m = np.zeros((n, n), dtype=np.int64)
    np.add.at(m, (y, pred), 1)
    return m.tolist()


def stream_decisions(proba: np.ndarray, switch_windows: int) -> tuple[np.ndarray, int]:
    """What `core.attachment.AttachmentDetector` decides window by window, and its switches."""
    det = AttachmentDetector(classes=ATTACHMENTS, switch_windows=switch_windows)
    picks = np.array([ATTACHMENTS.index(det.update(p)) for p in proba])
    return picks, det.switches


def wrong_switches(probas: list[np.ndarray], truth: list[int], k: int) -> int:
    """Switches into a class other than the recording's own (each recording is one class)."""
    bad = 0
    for proba, c in zip(probas, truth, strict=True):
        picks, _ = stream_decisions(proba, k)
        changed = np.flatnonzero(np.diff(picks) != 0) + 1
        bad += int(np.sum(picks[changed] != c))
    return bad


def choose_switch_windows(probas: list[np.ndarray], truth: list[int]) -> int:
    for k in range(1, MAX_SWITCH_WINDOWS + 1):
        if wrong_switches(probas, truth, k) == 0:
            return k
    return MAX_SWITCH_WINDOWS


def split_report(
    net: AttachmentMLP,
    tracks: list[Track],
    feats: list[np.ndarray],
    mean: np.ndarray,
    std: np.ndarray,
    switch_windows: int,
) -> dict[str, Any]:
    """Window accuracy and confusion, raw and after the hysteresis, plus wrong switches."""
    with torch.no_grad():
        probas = [net(torch.from_numpy((f - mean) / std)).numpy() for f in feats]
    truth = [ATTACHMENTS.index(t.attachment) for t in tracks]
    y = np.concatenate([np.full(len(p), c) for p, c in zip(probas, truth, strict=True)])
    raw = np.concatenate([p.argmax(axis=1) for p in probas])
    smooth = np.concatenate([stream_decisions(p, switch_windows)[0] for p in probas])
    return {
        "windows": len(y),
        "accuracy": float(np.mean(raw == y)),
        "accuracy_with_hysteresis": float(np.mean(smooth == y)),
        "confusion": confusion(y, raw, len(ATTACHMENTS)),
        "confusion_with_hysteresis": confusion(y, smooth, len(ATTACHMENTS)),
        "wrong_switches": wrong_switches(probas, truth, switch_windows),
        "per_track": {
            t.name: float(np.mean(stream_decisions(p, switch_windows)[0] == c))
            for t, p, c in zip(tracks, probas, truth, strict=True)
        },
    }


def fit_classifier(cfg: ClassifierConfig, data_root: Path, out_dir: Path) -> dict[str, Any]:
    torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    start = time.monotonic()
    out_dir.mkdir(parents=True, exist_ok=True)
    recs = find_recordings(data_root)
    splits = {
        s: load_tracks(data_root, JOINT, cfg.sources, s, 0, recs) for s in ("train", "val", "test")
    }
    feats = {s: track_features(t) for s, t in splits.items()}
    x_tr, y_tr = stack(splits["train"], feats["train"])
    x_va, y_va = stack(splits["val"], feats["val"])
    mean, std = x_tr.mean(axis=0), np.maximum(x_tr.std(axis=0), 1e-6)
    counts = np.bincount(y_tr, minlength=len(ATTACHMENTS))
    weight = torch.tensor(
        len(y_tr) / (len(ATTACHMENTS) * np.maximum(counts, 1)), dtype=torch.float32
    )
    xt = torch.from_numpy(((x_tr - mean) / std).astype(np.float32))
    yt = torch.from_numpy(y_tr)
    xv = torch.from_numpy(((x_va - mean) / std).astype(np.float32))
    yv = torch.from_numpy(y_va)
    net = AttachmentMLP(len(FEATURE_NAMES), len(ATTACHMENTS), cfg.hidden)
    opt = torch.optim.Adam(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    ce = nn.CrossEntropyLoss(weight=weight)
    best, best_state, best_epoch = float("inf"), None, 0
    for epoch in range(1, cfg.epochs + 1):
        net.train()
        opt.zero_grad()
        loss = ce(net.logits(xt), yt)
        loss.backward()
        opt.step()
        net.eval()
        with torch.no_grad():
            vl = float(ce(net.logits(xv), yv))
        if vl < best:
            best, best_epoch = vl, epoch
            best_state = {k: v.clone() for k, v in net.state_dict().items()}
        elif epoch - best_epoch >= cfg.patience:
            break
        if epoch % 50 == 0:
            log.info("classifier epoch %d  train %.4f  val %.4f", epoch, loss.item(), vl)
    assert best_state is not None
    net.load_state_dict(best_state)
    net.eval()
    with torch.no_grad():
        val_probas = [net(torch.from_numpy((f - mean) / std)).numpy() for f in feats["val"]]
    k = choose_switch_windows(val_probas, [ATTACHMENTS.index(t.attachment) for t in splits["val"]])
    summary = {
        "config": asdict(cfg),
        "classes": list(ATTACHMENTS),
        "features": list(FEATURE_NAMES),
        "feature_mean": mean.astype(np.float32).tolist(),
        "feature_std": std.astype(np.float32).tolist(),
        "switch_windows": k,
        "best_epoch": best_epoch,
        "train_windows_per_class": dict(zip(ATTACHMENTS, counts.tolist(), strict=True)),
        "splits": {s: [t.name for t in tr] for s, tr in splits.items()},
        "val": split_report(net, splits["val"], feats["val"], mean, std, k),
        "test": split_report(net, splits["test"], feats["test"], mean, std, k),
        "train_seconds": time.monotonic() - start,
    }
    log.info(
        "classifier: best epoch %d, switch_windows %d, val acc %.3f, test acc %.3f",
        best_epoch,
        k,
        summary["val"]["accuracy"],
        summary["test"]["accuracy"],
    )
    torch.save({"state_dict": net.state_dict(), "summary": summary}, out_dir / CHECKPOINT)
    (out_dir / SUMMARY).write_text(json.dumps(summary, indent=1))
    return summary


def load_classifier(run_dir: Path) -> tuple[AttachmentMLP, dict[str, Any]]:
    ckpt = torch.load(run_dir / CHECKPOINT, map_location="cpu", weights_only=False)
    s = ckpt["summary"]
    net = AttachmentMLP(len(s["features"]), len(s["classes"]), s["config"]["hidden"])
    net.load_state_dict(ckpt["state_dict"])
    return net.eval(), s
