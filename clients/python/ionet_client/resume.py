"""A stream that survives its server: reconnect with exponential back-off, resume, resend.

When the connection drops (1006), the server restarts (`draining`, 1012), fails (1011) or is
full (1013), `ResumingStream` reconnects with `"resume": true`, resends the samples it kept
that come after the server's `resume_t`, and goes on; poses repeated across the reconnect
(same `t`) are passed on once. Other closes (`replaced`, a refused token, `end`) end it.
Unlike `StreamClient`'s own `backoff` (a new session from the last pose), nothing is lost:
the server's checkpoint (IONET_STATE_URL) carries the track on exactly.
"""

from __future__ import annotations

import asyncio
import json
import random
from collections import deque
from collections.abc import AsyncIterator
from typing import Any

from websockets.exceptions import ConnectionClosed, ConnectionClosedOK
from websockets.frames import CloseCode

from ionet_client.backoff import NO_RETRY, Backoff
from ionet_client.errors import IonetError, ServiceUnavailable, StreamClosed
from ionet_client.stream import Initial, StreamClient, connect
from ionet_client.wire import Rows, rows_of

RECONNECT_CODES = {
    None,
    CloseCode.ABNORMAL_CLOSURE,
    CloseCode.INTERNAL_ERROR,
    CloseCode.SERVICE_RESTART,
    CloseCode.TRY_AGAIN_LATER,
}
# Reconnect attempts: 0.1 s doubling to 5 s at most, 12 in all (about 40 s).
RESUME_BACKOFF = Backoff(initial=0.1, factor=2.0, maximum=5.0, attempts=12)


class ResumingStream:
    def __init__(
        self,
        url: str,
        device_id: str,
        attachment: str = "auto",
        initial: Initial = (0.0, 0.0, 0.0),
        binary: bool = False,
        keep_s: float = 30.0,
        backoff: Backoff = RESUME_BACKOFF,
        token: str | None = None,
        **ws_options: Any,
    ) -> None:
        """`keep_s`: how many seconds of samples are kept for resending (more than the
        server's checkpoint interval); `backoff`: the reconnect attempts; `token`: as for
        `connect`."""
        self.url, self.device_id, self.token = url, device_id, token
        self.attachment, self.initial, self.binary = attachment, initial, binary
        self.keep_s, self.backoff = keep_s, backoff
        self.ws_options = ws_options
        self.readies: list[dict[str, Any]] = []  # one per connection, the latest last
        self._client: StreamClient | None = None
        self._kept: deque[list[list[float]]] = deque()
        self._last_pose_t = float("-inf")
        self._ended = False  # `end` was sent: a reconnect sends it again after the samples
        self._lock = asyncio.Lock()

    async def open(self) -> dict[str, Any]:
        """The first connection: a fresh session (no resume). Returns its `ready`."""
        self._client = await self._connect(resume=False, retries=NO_RETRY)
        return self.readies[-1]

    async def _connect(self, resume: bool, retries: Backoff) -> StreamClient:
        """A connection whose own client never reconnects (this class does, with resume),
        retried with jitter while the service is unreachable or not ready."""
        delays = retries.delays()
        while True:
            try:
                client = await connect(
                    self.url,
                    self.device_id,
                    self.attachment,
                    self.initial,
                    self.binary,
                    NO_RETRY,
                    resume=resume,
                    token=self.token,
                    **self.ws_options,
                )
                break
            except ServiceUnavailable:
                delay = next(delays, None)
                if delay is None:
                    raise
                await asyncio.sleep(delay * (0.5 + random.random()))
        self.readies.append(dict(client.ready))
        return client

    async def _reconnect(self, broken: StreamClient) -> None:
        """Replace `broken` (once, however many callers noticed; the caller holds the lock),
        then resend the kept samples the server's state does not cover."""
        if self._client is not broken:
            return
        code = broken.ws.close_code
        if code not in RECONNECT_CODES:
            raise StreamClosed(code, broken.ws.close_reason or "")
        # Refused, reset, a load balancer's 502/503 while replicas restart, or a server still
        # loading (`not_ready`): all pass, so they are retried per the back-off.
        client = await self._connect(resume=True, retries=self.backoff)
        ready = client.ready
        after = float(ready["resume_t"]) if ready.get("resumed") else None
        for rows in self._kept:
            todo = rows if after is None else [r for r in rows if r[0] > after]
            if todo:
                await client.send(todo)
        if self._ended:
            await client.end()
        self._client = client

    def _keep(self, rows: list[list[float]]) -> None:
        self._kept.append(rows)
        newest = rows[-1][0]
        while len(self._kept) > 1 and self._kept[0][-1][0] < newest - self.keep_s:
            self._kept.popleft()

    async def send(self, samples: Rows) -> None:
        """Send rows [t, ax, ay, az, gx, gy, gz]; kept for resending after a reconnect."""
        rows = rows_of(samples)
        if not rows:
            return
        async with self._lock:  # a reconnect resends either all of these rows or none
            self._keep(rows)
            client = self._current()
            try:
                await client.send(rows)
            except (ConnectionClosed, StreamClosed):
                await self._reconnect(client)

    async def end(self) -> None:
        """Ask for the remaining poses and the `end` summary."""
        async with self._lock:
            self._ended = True
            client = self._current()
            try:
                await client.end()
            except (ConnectionClosed, StreamClosed):
                await self._reconnect(client)

    async def __aiter__(self) -> AsyncIterator[dict[str, Any]]:
        """Server messages across reconnects, each pose once, until the stream ends."""
        while True:
            client = self._current()
            try:
                async for raw in client.ws:
                    msg = json.loads(raw)
                    if msg["type"] == "pose":
                        if msg["t"] <= self._last_pose_t:
                            continue  # sent again after a resume: the same pose
                        self._last_pose_t = msg["t"]
                        msg.setdefault("moving", True)  # as `parse`: an older server's poses
                    elif msg["type"] == "error" and msg["code"] == "draining":
                        continue  # handled here: the reconnect follows the close
                    yield msg
                return
            except ConnectionClosedOK:
                return
            except ConnectionClosed:
                async with self._lock:
                    await self._reconnect(client)

    def _current(self) -> StreamClient:
        if self._client is None:
            raise IonetError("call open() first")
        return self._client

    async def close(self) -> None:
        if self._client is not None:
            await self._client.close()
