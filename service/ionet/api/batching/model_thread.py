"""One model's queue and the thread that runs it on micro-batches.

A batch closes when `max_batch` windows are queued or `deadline_s` after its *first* window
was queued, whichever comes first. The deadline counts from that window's arrival, not from
when the thread got to it: windows that queued up while a batch was running go at once.

Windows of streams keeping up with real time (`live`) go first; the rest (a backlog: a
big first frame, a resume resending seconds, a push after a dead spot) fill each batch's
remaining places. So a burst of 60 newcomers' 40 windows each never queues ahead of a
real-time device's one, and those of a client that left meanwhile are still queued when its
session cancels them.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import threading
import time
from collections import defaultdict, deque
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ionet.api.prometheus import Metrics

log = logging.getLogger(__name__)


class Model(Protocol):
    """What the batcher needs of an odometry model (`ionet.core.registry.OdometryModel`)."""

    name: str

    def predict(self, windows: np.ndarray) -> np.ndarray: ...


@dataclass
class _Item:
    window: np.ndarray
    future: asyncio.Future[np.ndarray]
    loop: asyncio.AbstractEventLoop
    queued: float


def _resolve(done: list[tuple[asyncio.Future[np.ndarray], np.ndarray | BaseException]]) -> None:
    for future, result in done:
        if future.done():  # cancelled: its session has gone
            continue
        if isinstance(result, BaseException):
            future.set_exception(result)
        else:
            future.set_result(result)


class ModelWorker:
    """Queue of windows for `model`, drained by a dedicated thread.

    onnxruntime releases the GIL while it runs, so the event loop keeps serving meanwhile;
    results go back to each window's loop with `call_soon_threadsafe`, one call per batch.
    """

    def __init__(self, model: Model, max_batch: int, deadline_s: float, metrics: Metrics) -> None:
        self.model = model
        self.max_batch = max_batch
        self.deadline_s = deadline_s
        self.metrics = metrics
        self._items: deque[_Item] = deque()  # live windows
        self._backlog: deque[_Item] = deque()
        self._cond = threading.Condition()
        self._stopping = False
        self._thread = threading.Thread(
            target=self._run, name=f"ionet-infer-{model.name}", daemon=True
        )

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        """Finish what is queued, then end the thread."""
        with self._cond:
            self._stopping = True
            self._cond.notify()
        self._thread.join()

    def submit(self, window: np.ndarray, live: bool = True) -> asyncio.Future[np.ndarray]:
        """Queue one window [200, 6], ahead of the backlog if `live`; the future resolves to
        its model output [2]."""
        loop = asyncio.get_running_loop()
        future: asyncio.Future[np.ndarray] = loop.create_future()
        with self._cond:
            if self._stopping:
                raise RuntimeError(f"model {self.model.name} is shutting down")
            (self._items if live else self._backlog).append(
                _Item(window, future, loop, time.monotonic())
            )
            # The thread only needs waking to start a deadline or to close a full batch.
            queued = len(self._items) + len(self._backlog)
            if queued == 1 or queued >= self.max_batch:
                self._cond.notify()
        return future

    def _next_batch(self) -> list[_Item] | None:
        with self._cond:
            while True:
                queued = len(self._items) + len(self._backlog)
                if not queued:
                    if self._stopping:
                        return None
                    self._cond.wait()
                    continue
                first = min(q[0].queued for q in (self._items, self._backlog) if q)
                wait = first + self.deadline_s - time.monotonic()
                if queued >= self.max_batch or wait <= 0 or self._stopping:
                    n = min(len(self._items), self.max_batch)
                    batch = [self._items.popleft() for _ in range(n)]
                    n += (more := min(len(self._backlog), self.max_batch - n))
                    batch += [self._backlog.popleft() for _ in range(more)]
                    # A closed session cancelled its futures: nobody waits for those windows.
                    wanted = [item for item in batch if not item.future.cancelled()]
                    if len(wanted) < n:
                        self.metrics.windows_abandoned.labels(model=self.model.name).inc(
                            n - len(wanted)
                        )
                    if wanted:
                        return wanted
                    continue
                self._cond.wait(wait)

    def _run(self) -> None:
        while (batch := self._next_batch()) is not None:
            self._infer(batch)

    def _infer(self, batch: list[_Item]) -> None:
        name = self.model.name
        start = time.monotonic()
        queue_wait = self.metrics.queue_wait.labels(model=name)
        for item in batch:
            queue_wait.observe(start - item.queued)
        results: list[np.ndarray | BaseException]
        try:
            out = np.asarray(self.model.predict(np.stack([item.window for item in batch])))
            results = list(out)
        except Exception as err:  # the sessions waiting on it report it; the thread lives on
            log.exception("model %s failed on a batch of %d", name, len(batch))
            results = [err] * len(batch)
        else:
            self.metrics.inference.labels(model=name).observe(time.monotonic() - start)
            self.metrics.batch_size.labels(model=name).observe(len(batch))
            self.metrics.windows.labels(model=name).inc(len(batch))
        by_loop: dict[asyncio.AbstractEventLoop, list] = defaultdict(list)
        for item, result in zip(batch, results, strict=True):
            by_loop[item.loop].append((item.future, result))
        for loop, done in by_loop.items():
            with contextlib.suppress(RuntimeError):  # that loop has closed: nobody waits
                loop.call_soon_threadsafe(_resolve, done)
