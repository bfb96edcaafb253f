"""The attachment classifier as one more model of the batcher, where every attachment runs
the same odometry model: the tracker then names a window after the model
(`core.tracker.WindowJob`), so its class vote is batched across devices in an inference
thread instead of run on the event loop, one window at a time."""

from __future__ import annotations

import numpy as np

from ionet.api.batching.model_thread import Model
from ionet.core.registry import AttachmentClassifier, ModelRegistry


class Voter:
    """The classifier as a batcher's model: its output is the class probabilities."""

    def __init__(self, classifier: AttachmentClassifier) -> None:
        self.name = classifier.name
        self._classifier = classifier

    def predict(self, windows: np.ndarray) -> np.ndarray:
        return self._classifier.predict_proba(windows)


def workers_of(registry: ModelRegistry) -> list[Model]:
    """What a registry's streams submit to: every served model, and the classifier where
    windows are named after the model."""
    models: list[Model] = list(registry.served())
    if registry.classifier is not None and registry.blind_model() is not None:
        models.append(Voter(registry.classifier))
    return models
