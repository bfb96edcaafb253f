"""A Session in-process on the real models: its checkpoint is small JSON, and a session
resumed from it carries on bit for bit where the uninterrupted one would be."""

from __future__ import annotations

import asyncio
import json
from collections.abc import Iterator
from dataclasses import asdict

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import walk
from ionet.api.batching import Batcher, workers_of
from ionet.api.checkpoint_store import MemoryStore
from ionet.api.prometheus import Metrics
from ionet.api.sessions.checkpoints import CheckpointWriter
from ionet.api.sessions.outbox import Close
from ionet.api.sessions.session import Session, SessionConfig
from ionet.api.wire.protocol import Imu
from ionet.core.registry import ModelRegistry

ROWS = walk("handheld", 12.0, seed=3)
FRAME = 7  # frames that end mid-stride, so a checkpoint holds a partial stride


@pytest.fixture(scope="module")
def parts() -> Iterator[tuple[ModelRegistry, Batcher, Metrics]]:
    registry = ModelRegistry.load()
    metrics = Metrics()
    batcher = Batcher(workers_of(registry), 8, 0.001, metrics)
    batcher.start()
    yield registry, batcher, metrics
    batcher.stop()


class Store(MemoryStore):
    """A memory store behind the service's CheckpointWriter, running (make it in the loop)."""

    def __init__(self, metrics: Metrics) -> None:
        super().__init__(60)
        self.writer = CheckpointWriter(self, 1.0, metrics)
        self.task = asyncio.create_task(self.writer.run())


def session(parts: tuple[ModelRegistry, Batcher, Metrics], store: Store) -> Session:
    registry, batcher, metrics = parts
    config = SessionConfig(send_queue=10_000, max_inflight=16, checkpoint_every=10)
    return Session("dev", registry, batcher, metrics, store.writer, config)


async def feed(s: Session, rows: np.ndarray, seq0: int = 0, frame: int = FRAME) -> None:
    for k, lo in enumerate(range(0, len(rows), frame)):
        part = rows[lo : lo + frame]
        await s.push(Imu(seq0 + k, part[:, 0], part[:, 1:]))


async def claimed(parts: tuple[ModelRegistry, Batcher, Metrics], store: Store) -> Session:
    s = session(parts, store)
    store.writer.claim("dev", s.id)
    return s


def test_checkpoint_is_small_json(parts: tuple[ModelRegistry, Batcher, Metrics]) -> None:
    async def go() -> dict:
        store = Store(parts[2])
        s = await claimed(parts, store)
        s.start(None, {"models": []})
        await feed(s, ROWS[:500])
        await s.checkpoint(wait=True)
        s.cancel()
        state = await store.load("dev")
        assert state is not None
        return state

    state = asyncio.run(go())
    assert len(json.dumps(state)) < 64_000  # dominated by the 199-sample window tail
    assert state["resume_t"] == ROWS[499, 0]  # the last sample it covers
    assert state["tracker"]["issued"] == state["tracker"]["completed"] == 49
    assert len(state["unsent"]) == 49  # nothing read the outbox: every pose is still to send


def test_checkpoint_keeps_moving_and_reads_older_states(
    parts: tuple[ModelRegistry, Batcher, Metrics],
) -> None:
    async def go() -> tuple[dict, list[bool]]:
        store = Store(parts[2])
        s = await claimed(parts, store)
        s.start(None, {"models": []})
        await feed(s, ROWS[:100])
        await s.checkpoint(wait=True)
        s.cancel()
        state = await store.load("dev")
        assert state is not None
        unsent = state["unsent"]
        assert {type(p["moving"]) for p in unsent} == {bool}
        unsent[0]["moving"] = False  # as the motion detector sets it
        del unsent[1]["moving"]  # a checkpoint from before the flag
        resumed = await claimed(parts, store)
        resumed.resume(state, {"models": []})
        moving = [p.moving for p in resumed.outbox.queued()]
        resumed.cancel()
        return state, moving

    state, moving = asyncio.run(go())
    assert len(moving) == len(state["unsent"]) == 9
    assert moving[:2] == [False, True]


async def interrupted(
    parts: tuple[ModelRegistry, Batcher, Metrics], cut: int, frame: int
) -> tuple[list[dict], list[dict], dict]:
    """Poses of ROWS streamed whole, and streamed to `cut`, checkpointed, resumed by a new
    session (which gets the samples after `resume_t`); and the checkpoint."""
    store = Store(parts[2])
    whole = await claimed(parts, store)
    whole.start(None, {"models": []})
    await feed(whole, ROWS, frame=frame)
    await whole.finish()
    expected = [asdict(p) for p in whole.outbox.queued()]
    whole.cancel()

    first = await claimed(parts, store)
    first.start(None, {"models": []})
    await feed(first, ROWS[:cut], frame=frame)
    await first.checkpoint(wait=True)  # then the connection drops
    first.cancel()
    state = await store.load("dev")
    assert state is not None
    second = await claimed(parts, store)
    second.resume(state, {"models": []})
    await feed(second, ROWS[ROWS[:, 0] > state["resume_t"]], seq0=500, frame=frame)
    await second.finish()
    got = [asdict(p) for p in second.outbox.queued()]
    second.cancel()
    return expected, got, state


@pytest.mark.parametrize("cut", [203, 504, 777])
def test_resume_continues_bit_for_bit(
    parts: tuple[ModelRegistry, Batcher, Metrics], cut: int
) -> None:
    expected, got, state = asyncio.run(interrupted(parts, cut, FRAME))
    assert len(expected) == (len(ROWS) - 1) // 10
    assert got == expected  # same floats, not merely close
    assert state["tracker"]["resampler"]["accepted"] < len(ROWS)


@settings(max_examples=10, deadline=None)
@given(cut=st.integers(1, len(ROWS) - 1), frame=st.integers(1, 60))
def test_resume_anywhere_is_bit_for_bit(
    parts: tuple[ModelRegistry, Batcher, Metrics], cut: int, frame: int
) -> None:
    expected, got, _ = asyncio.run(interrupted(parts, cut, frame))
    assert got == expected


def test_a_replaced_session_cannot_overwrite_the_new_state(
    parts: tuple[ModelRegistry, Batcher, Metrics],
) -> None:
    async def go() -> tuple[bool, Close, bool]:
        store = Store(parts[2])
        old = await claimed(parts, store)
        old.start(None, {"models": []})
        await feed(old, ROWS[:300])
        before = await store.load("dev")
        new = await claimed(parts, store)  # e.g. the device reconnected through another replica
        await feed(old, ROWS[300:400], seq0=100)
        await old.checkpoint(wait=True)
        after = await store.load("dev")
        new.cancel()
        old.cancel()
        while not isinstance(item := await old.outbox.get(), Close):
            pass
        return old.retired, item, before == after

    retired, close, unchanged = asyncio.run(go())
    assert retired and unchanged
    assert close.code == 1008 and json.loads(close.final or "{}")["code"] == "replaced"
