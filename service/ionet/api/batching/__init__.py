"""Micro-batching of windows from all sessions: one queue and one inference thread per model."""

from ionet.api.batching.batcher import Batcher
from ionet.api.batching.model_thread import Model, ModelWorker
from ionet.api.batching.voter import workers_of

__all__ = ["Batcher", "Model", "ModelWorker", "workers_of"]
