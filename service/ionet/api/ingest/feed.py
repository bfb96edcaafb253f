"""One HTTP-fed device: its stream Session, fed from pushes through a reorder buffer.

The HTTP handler converts a push and queues its rows (so the app gets its answer at once);
the feed's task releases them in time order through the stream face (`api.stream_face`) into
the same `Session` a WebSocket stream uses, so the poses are the ones a stream or REST gives
for the same samples. Nobody reads the session's send queue over a socket: a drain task
empties it, and the feed keeps the errors the session reports. A feed with no push for
`FLUSH_IDLE_S` releases what it holds; one with none for `CLOSE_IDLE_S` ends its session
(its poses stay readable).
"""

from __future__ import annotations

import asyncio
import contextlib
import math
from collections import deque
from collections.abc import Callable
from typing import Any

import numpy as np

from ionet.api import stream_face
from ionet.api.errors import ApiError, Code
from ionet.api.ingest.convention import Convention
from ionet.api.ingest.reorder import Reorder
from ionet.api.service import Service
from ionet.api.sessions.outbox import Close
from ionet.api.sessions.session import Session
from ionet.api.wire.protocol import SEQ_MOD, Imu
from ionet.core.geodetic import GeoFix
from ionet.core.windows import RATE_HZ

REORDER_S = 2.0  # device time a push may arrive late and still be put in order
FLUSH_IDLE_S = 1.5
CLOSE_IDLE_S = 300.0
SEEN_IDS = 4096  # message ids remembered for dedupe
ERRORS_KEPT = 20
CLOSE_TIMEOUT_S = 30.0


class Feed:
    def __init__(
        self,
        service: Service,
        session: Session,
        key: str,
        on_end: Callable[[Feed], None],
    ) -> None:
        self.service = service
        self.device_id = session.device_id
        self.key = key  # the app's sessionId
        self.convention: Convention | None = None
        self.duplicates = 0
        self.errors: deque[dict[str, Any]] = deque(maxlen=ERRORS_KEPT)
        session.error_listeners.append(self.errors.append)
        self.session = session
        self._reorder = Reorder(REORDER_S)
        self._queue: asyncio.Queue[np.ndarray | None] = asyncio.Queue()
        self._queued = 0  # samples in _queue
        self._seen: deque[str] = deque()
        self._seen_set: set[str] = set()
        self._seq = 0
        self._on_end = on_end
        self._run_task = asyncio.create_task(self._run())
        self._drain_task = asyncio.create_task(self._drain())

    @property
    def alive(self) -> bool:
        return not self.session.outbox.closing and not self._drain_task.done()

    def seen(self, message_id: object) -> bool:
        """Whether `message_id` came before (then the push is a duplicate: counted, skipped)."""
        if message_id is None:
            return False
        key = str(message_id)
        if key in self._seen_set:
            self.duplicates += 1
            return True
        return False

    def put(self, message_id: object, rows: np.ndarray, fixes: list[GeoFix]) -> None:
        """Queue a push's rows; its fixes go to the session at once (the tracker holds each
        until the stride of its time, so the reorder buffer does not delay them)."""
        s = self.service.settings
        bound = round(s.ingest_queue_s * RATE_HZ)
        excess = self._queued + len(rows) - bound
        if excess > 0 and self._queued:
            # Retry once enough has been worked off, at the pace a backlog is worked.
            rate = RATE_HZ * max(s.ingest_rate, 1.0)
            raise ApiError(
                Code.OVERLOADED,
                f"{self._queued} samples of this device still queued (at most {bound})",
                float(math.ceil(excess / rate)),
            )
        if message_id is not None:
            self._seen.append(str(message_id))
            self._seen_set.add(self._seen[-1])
            if len(self._seen) > SEEN_IDS:
                self._seen_set.discard(self._seen.popleft())
        for fix in fixes:
            stream_face.fix(self.session, self.service, fix)
        if len(rows):
            self._queued += len(rows)
            self._queue.put_nowait(rows)

    async def close(self) -> None:
        """Release every held row, complete every window, then end the session."""
        await self._queue.put(None)
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(asyncio.shield(self._drain_task), CLOSE_TIMEOUT_S)

    async def _push(self, rows: np.ndarray) -> None:
        if len(rows):
            imu = Imu(self._seq, rows[:, 0], rows[:, 1:])
            await stream_face.push(self.session, self.service, imu)
            self._seq = (self._seq + 1) % SEQ_MOD

    async def _run(self) -> None:
        while True:
            idle = FLUSH_IDLE_S if self._reorder.held else CLOSE_IDLE_S
            try:
                rows = await asyncio.wait_for(self._queue.get(), idle)
            except TimeoutError:
                if self._reorder.held:
                    await self._push(self._reorder.flush())
                    continue
                rows = None
            if rows is None:  # closing, or idle for CLOSE_IDLE_S
                await self._push(self._reorder.flush())
                await stream_face.end(self.session, self.service)
                return
            self._queued -= len(rows)
            await self._push(self._reorder.add(rows))

    async def _drain(self) -> None:
        """Take the session's send queue (nobody reads it over a socket) until its close."""
        try:
            while True:
                item = await self.session.outbox.get()
                if isinstance(item, Close):
                    return
        finally:
            self._run_task.cancel()
            await stream_face.close(self.service, self.session)
            self._on_end(self)


class Feeds:
    """The HTTP-fed devices of a service: one feed (one session) per (device, sessionId)."""

    def __init__(self, service: Service) -> None:
        self.service = service
        self.feeds: dict[str, Feed] = {}

    async def get(self, device_id: str, key: str, client: str) -> Feed:
        """The device's feed for the app's sessionId `key`; `client` is the pushing address
        (counted against the per-client session cap like a socket's)."""
        feed = self.feeds.get(device_id)
        if feed is not None and feed.alive and feed.key == key:
            return feed
        if feed is not None and feed.alive:  # a new recording: the old one is complete
            await feed.close()
        service = self.service
        # A push is often a backlog (a phone after a dead spot): worked at IONET_INGEST_RATE
        # times real time, not a live stream's share.
        rate = service.settings.ingest_rate
        session = await stream_face.open_stream(service, device_id, client, rate)
        feed = Feed(service, session, key, self._ended)
        self.feeds[device_id] = feed
        return feed

    def _ended(self, feed: Feed) -> None:
        if self.feeds.get(feed.device_id) is feed:
            del self.feeds[feed.device_id]
