"""What `ionet train` and `ionet crossval` are configured with, importable without torch.

The commands' argument parsers read their defaults from here, so `--help` works where the
train extra (torch) is not installed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

# "ionet": the paper's Bi-LSTM over 200 samples; "stride": over 20 stride embeddings.
NETWORKS: tuple[str, ...] = ("ionet", "stride")


@dataclass
class TrainConfig:
    """Everything that determines a run; stored in the checkpoint and the manifest."""

    attachment: str = "handheld"
    sources: tuple[str, ...] = ("oxiod", "advio", "ridi")
    # Validation always spans every dataset, so formulations trained on different sources
    # are selected on the same recordings.
    val_sources: tuple[str, ...] = ("oxiod", "advio", "ridi")
    frame: str = "gravity"
    heading: str = "gyro"
    labels: str = "smoothed"
    augment: str = "none"
    offset: int = 0
    epochs: int = 20
    patience: int = 4
    max_minutes: float = 30.0
    batch: int = 128
    train_stride: int = 30
    lr: float = 1.5e-3
    kappa: float = 1.0
    # "ionet": the paper's Bi-LSTM over 200 samples (numpy pre-processing at serving);
    # "stride": the same Bi-LSTM over 20 stride embeddings, pre-processing inside the graph.
    network: str = "ionet"
    embed: int = 64
    chunk: int = 10  # samples per embedding of the stride network (window / chunk LSTM steps)
    hidden: int = 96
    layers: int = 2
    dropout: float = 0.25
    weight_decay: float = 0.0
    seed: int = 0
    threads: int = 2
    extra: dict[str, Any] = field(default_factory=dict)
