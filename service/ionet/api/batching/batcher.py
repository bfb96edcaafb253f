"""One worker per model; attachments that map to the same model share its queue."""

from __future__ import annotations

import asyncio
from collections.abc import Iterable

import numpy as np

from ionet.api.batching.model_thread import Model, ModelWorker
from ionet.api.prometheus import Metrics


class Batcher:
    """Per-model micro-batching for every session of the service."""

    def __init__(
        self, models: Iterable[Model], max_batch: int, deadline_s: float, metrics: Metrics
    ) -> None:
        self.workers: dict[str, ModelWorker] = {}
        for model in models:
            if model.name not in self.workers:
                self.workers[model.name] = ModelWorker(model, max_batch, deadline_s, metrics)

    def start(self) -> None:
        for worker in self.workers.values():
            worker.start()

    def stop(self) -> None:
        for worker in self.workers.values():
            worker.stop()

    def submit(
        self, model: str, window: np.ndarray, live: bool = True
    ) -> asyncio.Future[np.ndarray]:
        """Queue one window for the model named `model` (behind the live ones unless `live`);
        resolves to its output [2]."""
        return self.workers[model].submit(window, live)
