"""Micro-batching: a batch closes at B windows or D after its first window, per model."""

from __future__ import annotations

import asyncio
import threading
import time
from collections.abc import Iterator

import numpy as np
import pytest

from ionet.api.batching import Batcher
from ionet.api.prometheus import Metrics
from ionet.api.sessions.fairness import RealTime


class SumModel:
    """A deterministic stand-in for an ONNX model that records the batches it ran."""

    def __init__(self, name: str, delay_s: float = 0.0) -> None:
        self.name = name
        self.delay_s = delay_s
        self.batches: list[list[float]] = []

    def predict(self, windows: np.ndarray) -> np.ndarray:
        time.sleep(self.delay_s)
        ids = windows[:, 0, 0].astype(float)
        self.batches.append(ids.tolist())
        return np.column_stack([ids, windows.sum(axis=(1, 2))])


def window(i: float) -> np.ndarray:
    w = np.zeros((200, 6), dtype=np.float32)
    w[0, 0] = i
    return w


@pytest.fixture
def metrics() -> Metrics:
    return Metrics()


@pytest.fixture
def batcher(metrics: Metrics) -> Iterator[tuple[Batcher, SumModel, SumModel]]:
    a, b = SumModel("a"), SumModel("b")
    batcher = Batcher([a, b, SumModel("a")], max_batch=4, deadline_s=0.05, metrics=metrics)
    batcher.start()
    yield batcher, a, b
    batcher.stop()


def test_results_go_to_their_windows(batcher: tuple[Batcher, SumModel, SumModel]) -> None:
    b, _, _ = batcher

    async def go() -> list[np.ndarray]:
        return await asyncio.gather(*(b.submit("a", window(i)) for i in range(10)))

    out = asyncio.run(go())
    assert [o[0] for o in out] == list(range(10))


def test_batch_closes_at_max_size(batcher: tuple[Batcher, SumModel, SumModel]) -> None:
    b, a, _ = batcher

    async def go() -> float:
        start = time.monotonic()
        await asyncio.gather(*(b.submit("a", window(i)) for i in range(4)))
        return time.monotonic() - start

    assert asyncio.run(go()) < 0.04  # well before the 50 ms deadline
    assert a.batches == [[0, 1, 2, 3]]


def test_deadline_counts_from_the_first_window(
    batcher: tuple[Batcher, SumModel, SumModel], metrics: Metrics
) -> None:
    b, a, _ = batcher

    async def go() -> tuple[float, float]:
        start = time.monotonic()
        first = b.submit("a", window(0))
        await asyncio.sleep(0.03)
        second = b.submit("a", window(1))
        await first
        t1 = time.monotonic() - start
        await second
        return t1, time.monotonic() - start

    t_first, t_second = asyncio.run(go())
    # One batch of both, closed 50 ms after the first window, not 50 ms after the second.
    assert a.batches == [[0, 1]]
    assert 0.045 <= t_first < 0.075 and t_second - t_first < 0.01
    wait = metrics.registry.get_sample_value("ionet_queue_wait_seconds_sum", {"model": "a"})
    assert wait is not None and 0.06 < wait < 0.11  # ~50 ms for the first, ~20 ms for the second


def test_models_have_their_own_queues(
    batcher: tuple[Batcher, SumModel, SumModel], metrics: Metrics
) -> None:
    b, a, m = batcher

    async def go() -> None:
        await asyncio.gather(
            *(b.submit("a", window(i)) for i in range(3)),
            *(b.submit("b", window(10 + i)) for i in range(2)),
        )

    asyncio.run(go())
    assert a.batches == [[0, 1, 2]] and m.batches == [[10, 11]]
    size = metrics.registry.get_sample_value
    assert size("ionet_batch_size_sum", {"model": "a"}) == 3
    assert size("ionet_batch_size_sum", {"model": "b"}) == 2
    assert size("ionet_windows_total", {"model": "b"}) == 2


def test_windows_queued_during_a_run_go_at_once(metrics: Metrics) -> None:
    slow = SumModel("slow", delay_s=0.1)
    b = Batcher([slow], max_batch=8, deadline_s=0.02, metrics=metrics)
    b.start()

    async def go() -> float:
        first = b.submit("slow", window(0))
        await asyncio.sleep(0.03)  # the first batch is running now
        rest = [b.submit("slow", window(i)) for i in (1, 2)]
        await first
        done = time.monotonic()
        await asyncio.gather(*rest)
        return time.monotonic() - done

    try:
        # Their deadline passed while the first batch ran: no second wait before their run.
        assert asyncio.run(go()) < 0.1 + 0.015
        assert slow.batches == [[0], [1, 2]]
    finally:
        b.stop()


def test_a_failing_model_fails_its_windows_only(metrics: Metrics) -> None:
    class Broken(SumModel):
        def predict(self, windows: np.ndarray) -> np.ndarray:
            raise RuntimeError("boom")

    b = Batcher([Broken("x"), SumModel("ok")], max_batch=2, deadline_s=0.0, metrics=metrics)
    b.start()

    async def go() -> None:
        with pytest.raises(RuntimeError, match="boom"):
            await b.submit("x", window(0))
        assert (await b.submit("ok", window(5)))[0] == 5
        with pytest.raises(RuntimeError, match="boom"):  # the worker thread survived
            await b.submit("x", window(1))

    try:
        asyncio.run(go())
    finally:
        b.stop()


def test_windows_of_a_closed_session_are_skipped_and_counted(metrics: Metrics) -> None:
    slow = SumModel("slow", delay_s=0.2)
    b = Batcher([slow], max_batch=2, deadline_s=0.0, metrics=metrics)
    b.start()

    async def go() -> list[float]:
        first = b.submit("slow", window(0))  # its batch runs 0.2 s: the rest queue meanwhile
        await asyncio.sleep(0.05)
        gone = [b.submit("slow", window(i)) for i in range(1, 7)]
        kept = b.submit("slow", window(7))
        for future in gone:
            future.cancel()  # what Session.cancel does when the connection is lost
        return [float((await first)[0]), float((await kept)[0])]

    try:
        assert asyncio.run(go()) == [0.0, 7.0]
    finally:
        b.stop()
    assert [i for batch in slow.batches for i in batch] == [0.0, 7.0]
    assert metrics.windows_abandoned.labels(model="slow")._value.get() == 6


class GatedModel(SumModel):
    """Holds its first batch until `release` is set, so that windows queue behind it."""

    def __init__(self, name: str) -> None:
        super().__init__(name)
        self.entered, self.release = threading.Event(), threading.Event()

    def predict(self, windows: np.ndarray) -> np.ndarray:
        self.entered.set()
        self.release.wait(10)
        return super().predict(windows)


def test_live_windows_go_ahead_of_a_backlog_and_fill_its_batches(metrics: Metrics) -> None:
    gated = GatedModel("gated")
    b = Batcher([gated], max_batch=4, deadline_s=0.0, metrics=metrics)
    b.start()

    async def go() -> None:
        first = b.submit("gated", window(0))
        await asyncio.to_thread(gated.entered.wait, 10)  # the thread is busy with it
        backlog = [b.submit("gated", window(i), live=False) for i in range(1, 7)]
        live = [b.submit("gated", window(i)) for i in (7, 8)]
        gated.release.set()
        await asyncio.gather(first, *backlog, *live)

    try:
        asyncio.run(go())
    finally:
        b.stop()
    assert gated.batches == [[0.0], [7.0, 8.0, 1.0, 2.0], [3.0, 4.0, 5.0, 6.0]]


class Clock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def test_windows_beyond_real_time_since_the_stream_opened_are_backlog() -> None:
    clock = Clock()
    rt = RealTime(slack=20, per_s=10.0, clock=clock)
    assert not rt.keeps_up(1)  # a newcomer's first frame: as old as the stream, no older
    clock.now += 2.0  # 20 windows' worth of real time
    assert not rt.keeps_up(41)  # a big frame's burst is backlog, and spends nothing ...
    assert rt.keeps_up(20)  # ... so the stream is live again at once
    assert not rt.keeps_up(1)
    clock.now += 0.125  # 1.25 windows' worth (a binary fraction: no rounding below 1)
    assert rt.keeps_up(1)
    clock.now += 60.0  # idle: no more than the slack saved up
    assert rt.keeps_up(20) and not rt.keeps_up(1)
