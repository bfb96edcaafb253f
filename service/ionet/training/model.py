"""The odometry networks: the paper's Bi-LSTM over samples, and the cheaper one over strides."""

from __future__ import annotations

import torch
from torch import nn

from ionet.core.windows import STRIDE, WINDOW
from ionet.training.config import NETWORKS


class IONet(nn.Module):
    """[B, T, C] normalised window -> [B, 2] raw outputs (scaled dl and dpsi, see features).

    The head reads the final hidden state of both directions of the last layer: the forward
    state has seen the whole window ending at its last sample, the backward state the whole
    window from its first sample, so neither direction's summary is cut short.
    """

    def __init__(
        self, channels: int = 6, hidden: int = 96, layers: int = 2, dropout: float = 0.25
    ) -> None:
        super().__init__()
        self.lstm = nn.LSTM(
            channels,
            hidden,
            num_layers=layers,
            batch_first=True,
            bidirectional=True,
            dropout=dropout,
        )
        self.drop = nn.Dropout(dropout)
        self.head = nn.Linear(2 * hidden, 2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        _, (h_n, _) = self.lstm(x)
        # h_n: [layers * 2, B, hidden]; the last two rows are the last layer's fwd and bwd.
        return self.head(self.drop(torch.cat([h_n[-2], h_n[-1]], dim=1)))


class StrideIONet(IONet):
    """The same Bi-LSTM and head over chunk embeddings instead of 200 samples.

    Each `stride`-sample chunk (stride x C values; 10 by default, the serving stride) is mapped
    by one linear layer to `embed` features, so the recurrence runs window / stride steps
    instead of 200: at 10, about a tenth of the paper network's cost per window at the same
    width and depth.
    """

    def __init__(
        self,
        channels: int = 6,
        hidden: int = 96,
        layers: int = 2,
        dropout: float = 0.25,
        stride: int = STRIDE,
        embed: int = 64,
        window: int = WINDOW,
    ) -> None:
        if stride < 1 or window % stride:
            raise ValueError(f"a chunk of {stride} samples does not divide {window} samples")
        super().__init__(embed, hidden, layers, dropout)
        self.stride, self.channels, self.steps = stride, channels, window // stride
        self.embed = nn.Linear(stride * channels, embed)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        # -1 for the batch: a static stride shape keeps shape arithmetic out of the graph.
        strides = x.reshape(-1, self.steps, self.stride * self.channels)
        return super().forward(self.embed(strides))


def build_network(
    network: str,
    hidden: int = 96,
    layers: int = 2,
    dropout: float = 0.25,
    embed: int = 64,
    chunk: int = 10,
) -> IONet:
    """The network named in a run's config (`TrainConfig.network`)."""
    if network == "ionet":
        return IONet(6, hidden, layers, dropout)
    if network == "stride":
        return StrideIONet(6, hidden, layers, dropout, stride=chunk, embed=embed)
    raise ValueError(f"unknown network {network!r}; one of {NETWORKS}")
