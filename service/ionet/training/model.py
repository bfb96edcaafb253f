"""The IONet network (Chen et al., AAAI 2018): a 2-layer bidirectional LSTM regressor."""

from __future__ import annotations

import torch
from torch import nn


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
