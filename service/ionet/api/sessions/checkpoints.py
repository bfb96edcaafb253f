"""The only writer of the state store: claims and checkpoints, off every stream's path.

A stream hands its checkpoint here and carries on; one task writes them in order per device,
each write bounded by IONET_STATE_TIMEOUT_S. A newer checkpoint of the same session replaces
one not yet written (the newest state wins), so what waits is bounded by the devices, not by
how long the store is away. A slow, hung or restarting store only delays checkpoints: a write
that fails is retried after a back-off, the store is reported down (`up`, `/readyz`, the
`ionet_state_store_up` gauge) until a write lands, and no pose waits for any of it.
"""

from __future__ import annotations

import asyncio
import logging
from collections import deque
from collections.abc import Awaitable
from dataclasses import dataclass, field
from typing import Any

from ionet.api.checkpoint_store import StateStore
from ionet.api.prometheus import Metrics

log = logging.getLogger(__name__)
BACKOFF_S = 0.5  # first wait after a failed write; doubles up to MAX_BACKOFF_S
MAX_BACKOFF_S = 2.0


def _future() -> asyncio.Future[bool]:
    return asyncio.get_running_loop().create_future()


@dataclass
class Write:
    session: str
    state: dict[str, Any] | None  # None: a claim (the session becomes the device's owner)
    done: asyncio.Future[bool] = field(default_factory=_future)  # saved, or refused (False)


class CheckpointWriter:
    def __init__(self, store: StateStore, timeout_s: float, metrics: Metrics) -> None:
        self.store = store
        self.timeout_s = timeout_s
        self.metrics = metrics
        self.up = True  # the last write landed (or none failed yet)
        self._queues: dict[str, deque[Write]] = {}  # per device, in order
        self._writing: Write | None = None
        self._wake = asyncio.Event()

    def claim(self, device_id: str, session: str) -> None:
        """Make `session` the device's owner. Writes of older sessions still queued (the
        store is slow or away) are dropped: the newest session's state is the one to keep,
        and each device's queue stays at a claim and a save."""
        queue = self._queues.setdefault(device_id, deque())
        for write in [w for w in queue if w is not self._writing]:
            queue.remove(write)
            write.done.cancel()
        queue.append(Write(session, None))
        self._wake.set()

    def save(self, device_id: str, session: str, state: dict[str, Any]) -> Write:
        """Queue `state`; once written, `done` says whether it was saved (False: another
        session owns the device). A queued, unwritten checkpoint of the same session is
        replaced by it (`state` is then the newer one's)."""
        queue = self._queues.setdefault(device_id, deque())
        last = queue[-1] if queue else None
        if last and last is not self._writing and last.session == session and last.state:
            last.state = state
            return last
        write = Write(session, state)
        queue.append(write)
        self._wake.set()
        return write

    def pending(self, device_id: str) -> asyncio.Future[bool] | None:
        """The device's last queued write, if any: a resume loads after it."""
        queue = self._queues.get(device_id)
        return queue[-1].done if queue else None

    async def flush(self, timeout_s: float) -> None:
        """Wait, at most `timeout_s`, for every write queued now (a server stopping)."""
        waits = [queue[-1].done for queue in self._queues.values() if queue]
        if waits:
            await asyncio.wait(waits, timeout=timeout_s)

    @property
    def queued(self) -> int:
        return sum(map(len, self._queues.values()))

    async def run(self) -> None:
        """Write until cancelled: each device's head write in turn, devices round-robin."""
        backoff = BACKOFF_S
        while True:
            await self._wake.wait()
            self._wake.clear()
            for device_id in list(self._queues):
                queue = self._queues[device_id]
                write = self._writing = queue[0]
                try:
                    result = await asyncio.wait_for(self._write(device_id, write), self.timeout_s)
                except Exception as err:  # any store failure: retried after the back-off
                    self._failed(device_id, err)
                    self._writing = None
                    self._wake.set()
                    await asyncio.sleep(backoff)
                    backoff = min(2 * backoff, MAX_BACKOFF_S)
                    break
                self._writing = None
                backoff = BACKOFF_S
                queue.popleft()
                if not queue:
                    del self._queues[device_id]
                if not write.done.done():
                    write.done.set_result(result)
                self._landed(write, result)
            if self._queues:
                self._wake.set()

    def _write(self, device_id: str, write: Write) -> Awaitable[bool]:
        if write.state is None:
            return self._claim(device_id, write.session)
        return self.store.save(device_id, write.session, write.state)

    async def _claim(self, device_id: str, session: str) -> bool:
        await self.store.claim(device_id, session)
        return True

    def _failed(self, device_id: str, err: Exception) -> None:
        self.metrics.checkpoints.labels(result="failed").inc()
        if self.up:
            log.warning("state store unavailable (%r); checkpoints wait and retry", err)
        self.up = False
        self.metrics.state_store_up.set(0)

    def _landed(self, write: Write, result: bool) -> None:
        if write.state is not None:
            self.metrics.checkpoints.labels(result="saved" if result else "refused").inc()
        if not self.up:
            log.info("state store back; %d write(s) queued", self.queued)
        self.up = True
        self.metrics.state_store_up.set(1)
