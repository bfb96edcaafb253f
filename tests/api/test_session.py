"""A Session in-process on the real models: its state stays small and JSON-able."""

from __future__ import annotations

import asyncio
import json

import numpy as np

from conftest import walk
from ionet.api.batching import Batcher
from ionet.api.metrics import Metrics
from ionet.api.stream.protocol import Imu
from ionet.api.stream.session import Session
from ionet.core.registry import ModelRegistry


def test_state_is_small_json_and_complete_after_end() -> None:
    registry = ModelRegistry.load()
    metrics = Metrics()
    batcher = Batcher(registry.models.values(), 8, 0.001, metrics)
    batcher.start()
    rows = walk("handheld", 5.0)

    async def go() -> dict:
        session = Session("state", registry, batcher, metrics, send_queue=4, max_inflight=16)
        session.start(None, [])
        for seq, lo in enumerate(range(0, len(rows), 50)):
            await session.push(Imu(seq, rows[lo : lo + 50, 0], rows[lo : lo + 50, 1:]))
        await session.finish()
        state = session.state_dict()
        session.cancel()
        return state

    try:
        state = asyncio.run(go())
    finally:
        batcher.stop()
    text = json.dumps(state)
    assert len(text) < 64_000  # dominated by the 199-sample window tail
    back = json.loads(text)
    # Nothing drained the 4-message outbox: all but the newest 4 of 50 poses were dropped.
    assert back["next_seq"] == 11 and back["dropped_poses"] == 50 - 4
    tracker = back["tracker"]
    assert tracker["issued"] == tracker["completed"] == 50
    np.testing.assert_array_equal(np.array(tracker["tail"])[-1], rows[-1, 1:])
