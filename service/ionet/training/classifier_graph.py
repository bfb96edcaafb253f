"""The attachment classifier with its features inside the graph: raw windows in, probabilities
out, one onnxruntime call and no numpy pass (the numpy features were 90 % of a call's time).

`ClassifierFeatures` mirrors `core.classifier_features.window_features` in float64, as that
does, then standardises in float32 as the registry did, so the served probabilities are those
of the numpy path to rounding. As in `training.graph`, every reduction is a MatMul with a
constant (onnxruntime's Reduce ops sum in an order that depends on the batch size, its MatMul
does not), and the spectrum is one too: a cosine and sine basis in place of the FFT.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from ionet.core.classifier_features import BANDS_HZ, FEATURE_NAMES
from ionet.core.windows import RATE_HZ, WINDOW

F64 = torch.float64


def _constant(a: np.ndarray) -> torch.Tensor:
    return torch.tensor(a, dtype=F64)


class ClassifierFeatures(nn.Module):
    """Raw wire-convention windows [B, T, 6] -> standardised float32 features [B, F]."""

    mean: torch.Tensor
    std: torch.Tensor
    avg: torch.Tensor
    triads: torch.Tensor
    blocks: torch.Tensor
    basis: torch.Tensor
    bins: torch.Tensor
    pick: torch.Tensor

    def __init__(
        self, mean: list[float], std: list[float], window: int = WINDOW, rate_hz: float = RATE_HZ
    ) -> None:
        super().__init__()
        self.register_buffer("mean", torch.tensor(mean, dtype=torch.float32))
        self.register_buffer("std", torch.tensor(std, dtype=torch.float32))
        self.register_buffer("avg", _constant(np.full((1, window), 1.0 / window)))
        # Sums of squares of the acc and the gyro triad: [6, 2].
        triads = np.zeros((6, 2))
        triads[:3, 0] = triads[3:, 1] = 1.0
        self.register_buffer("triads", _constant(triads))
        # up [B, 3] @ blocks -> [B, 12], reshaped: [[up, 0], [0, up]] per window, [6, 2].
        blocks = np.zeros((3, 12))
        for i in range(3):
            blocks[i, 2 * i] = blocks[i, 2 * (i + 3) + 1] = 1.0
        self.register_buffer("blocks", _constant(blocks))
        # rfft as a MatMul: real and imaginary parts (sign aside) of every bin, [2K, T].
        freq = np.fft.rfftfreq(window, 1.0 / rate_hz)
        angle = 2 * np.pi * np.outer(np.arange(len(freq)), np.arange(window)) / window
        self.register_buffer("basis", _constant(np.concatenate([np.cos(angle), np.sin(angle)])))
        # Power of the bins per band, and in all but the DC bin: [bands + 1, 2K].
        bands = np.stack([(freq >= lo) & (freq < hi) for lo, hi in BANDS_HZ])
        sel = np.concatenate([bands, (freq > 0)[None]]).astype(np.float64)
        self.register_buffer("bins", _constant(np.concatenate([sel, sel], axis=1)))
        # [means | stds] of the six signals (columns of `sig` in forward) -> the features
        # acc_norm_mean, acc_norm_std, acc_vert_std, acc_horiz_std, gyro_norm_mean,
        # gyro_norm_std, gyro_vert_std, gyro_horiz_mean.
        pick = np.zeros((12, 8))
        for col, src in enumerate((0, 6, 8, 10, 1, 7, 9, 5)):
            pick[src, col] = 1.0
        self.register_buffer("pick", _constant(pick))

    def forward(self, w: torch.Tensor) -> torch.Tensor:
        w = w.to(F64)
        mean_acc = (self.avg @ w)[:, 0, :3]
        norm2 = (mean_acc * mean_acc) @ self.triads[:3, :1]
        up = mean_acc / torch.clamp(torch.sqrt(norm2), min=1e-9)
        norm = torch.sqrt((w * w) @ self.triads)  # [B, T, 2]
        blocks = (up @ self.blocks).reshape(-1, 6, 2)
        vert = w @ blocks  # [B, T, 2]
        horiz = w - vert @ blocks.transpose(1, 2)
        horiz_norm = torch.sqrt((horiz * horiz) @ self.triads)
        # Columns as window_features' rows: acc, gyro norm; acc, gyro vertical; horizontal.
        sig = torch.cat([norm, vert, horiz_norm], dim=2)  # [B, T, 6]
        mean = self.avg @ sig  # [B, 1, 6]
        dev = sig - mean
        std = torch.sqrt(self.avg @ (dev * dev))
        spec = self.basis @ dev[:, :, :2]  # [B, 2K, 2]: the detrended norms' spectra
        power = self.bins @ (spec * spec)  # [B, bands + 1, 2]
        total = power[:, -1:] + 1e-9
        shares = power[:, :-1] / total
        # The eight statistics picked by one MatMul (exact: ones and zeros), not eight Slices.
        stats = torch.cat([mean[:, 0], std[:, 0]], dim=1) @ self.pick
        bands = shares.transpose(1, 2).reshape(-1, 2 * len(BANDS_HZ))  # acc's, then gyro's
        cols = [up, stats, torch.log(total).reshape(-1, 2), bands]
        feats = torch.cat(cols, dim=1).to(torch.float32)
        return (feats - self.mean) / self.std


class InGraphClassifier(nn.Module):
    """Raw windows [B, T, 6] -> class probabilities [B, C]: features, then the MLP."""

    def __init__(self, mlp: nn.Module, mean: list[float], std: list[float], window: int) -> None:
        super().__init__()
        if len(mean) != len(FEATURE_NAMES) or len(std) != len(FEATURE_NAMES):
            raise ValueError(f"expected {len(FEATURE_NAMES)} feature means and stds")
        self.features = ClassifierFeatures(mean, std, window)
        self.mlp = mlp

    def forward(self, w: torch.Tensor) -> torch.Tensor:
        return self.mlp(self.features(w))
