"""Following a device's poses over `/v1/watch`, asyncio and blocking (what the page's "watch"
does): the current session's poses first, then each new one as the server computes it,
whoever feeds the device (a stream, Sensor Logger pushes, `ionet bridge`).

A watch does not reconnect: after `StreamClosed`, watch again with `since=` the last pose's
`t` to carry on without repeats (poses of a session started meanwhile may then be missed).
"""

from __future__ import annotations

from collections.abc import AsyncGenerator, Iterator
from types import TracebackType
from typing import Any
from urllib.parse import urlencode, urlsplit, urlunsplit

from websockets.asyncio.client import ClientConnection
from websockets.asyncio.client import connect as ws_connect
from websockets.exceptions import ConnectionClosed, InvalidHandshake
from websockets.frames import CloseCode

from ionet_client.errors import ServiceUnavailable, StreamClosed, StreamRefused
from ionet_client.messages import PoseMessage, Watching, parse_watch
from ionet_client.stream import with_token
from ionet_client.sync_stream import LoopThread

WATCH_PATH = "/v1/watch"


def watch_url(url: str, device_id: str, since: float | None) -> str:
    """The watch URL of a service's base `ws://host:port` (any path is replaced)."""
    parts = urlsplit(url)
    if parts.scheme not in ("ws", "wss") or not parts.netloc:
        raise ValueError(f"watch URLs are ws://HOST:PORT or wss://HOST:PORT, got {url!r}")
    query = {"device_id": device_id} | ({} if since is None else {"since": repr(since)})
    return urlunsplit((parts.scheme, parts.netloc, WATCH_PATH, urlencode(query), ""))


def _closed(err: ConnectionClosed) -> StreamClosed:
    if err.rcvd is None:  # the connection ended without a close frame
        return StreamClosed(CloseCode.ABNORMAL_CLOSURE, "no close frame")
    return StreamClosed(err.rcvd.code, err.rcvd.reason)


class Watcher:
    """One device's poses; `watch` opens it. Iterate it for `pose` messages until the server
    closes normally; `session` is the session the last pose belongs to (None before the
    device's first), `dropped` counts poses the server skipped because they were read too
    slowly (it queues 600)."""

    def __init__(self, ws: ClientConnection, watching: Watching) -> None:
        self.ws = ws
        self.device_id = watching["device_id"]
        self.session = watching["session"]
        self.dropped = 0

    async def __aiter__(self) -> AsyncGenerator[PoseMessage, None]:
        try:
            async for raw in self.ws:
                msg = parse_watch(raw)
                if msg["type"] == "pose":
                    yield msg
                elif msg["type"] == "session":
                    self.session = msg["session"]
                elif msg["type"] == "dropped":
                    self.dropped += msg["poses"]
        except ConnectionClosed as err:  # a normal close just ends the iteration
            raise _closed(err) from err

    async def close(self) -> None:
        await self.ws.close()

    async def __aenter__(self) -> Watcher:
        return self

    async def __aexit__(
        self, kind: type[BaseException] | None, err: BaseException | None, tb: TracebackType | None
    ) -> None:
        await self.close()


async def watch(
    url: str,
    device_id: str,
    since: float | None = None,
    token: str | None = None,
    **ws_options: Any,
) -> Watcher:
    """Open `/v1/watch` for `device_id` on the service at `url` (`ws://host:port`) and wait for
    its `watching` message; the poses after `since` (a pose time [s]) if given.

    `token` (scope `watch`, for `device_id`) is sent as `Authorization: Bearer`. Raises
    `StreamRefused` when the server refuses (a bad device id, a missing or wrong token),
    `ServiceUnavailable` when it cannot be reached. Extra keyword arguments go to
    `websockets.asyncio.client.connect`.
    """
    full = watch_url(url, device_id, since)
    # No ping timeout: a pong waits behind the poses a slow reader has not taken yet.
    options: dict[str, Any] = {
        "compression": None,
        "ping_timeout": None,
        **with_token(ws_options, token),
    }
    try:
        ws = await ws_connect(full, **options)
    except (TimeoutError, OSError, InvalidHandshake) as err:
        raise ServiceUnavailable(f"cannot connect to {full}: {err}") from err
    try:
        first = parse_watch(await ws.recv())
    except ConnectionClosed as err:
        raise _closed(err) from err
    if first["type"] != "watching":
        await ws.close()
        if first["type"] == "error":
            raise StreamRefused(first["code"], first["message"])
        raise StreamRefused(first["type"], str(first))
    return Watcher(ws, first)


class SyncWatcher:
    """The blocking twin of `Watcher`; `watch_sync` opens it. Iterate it for poses."""

    def __init__(self, loop: LoopThread, watcher: Watcher) -> None:
        self._loop, self._watcher = loop, watcher
        self._poses: AsyncGenerator[PoseMessage, None] | None = None
        self._closed = False

    @property
    def device_id(self) -> str:
        return self._watcher.device_id

    @property
    def session(self) -> str | None:
        return self._watcher.session

    @property
    def dropped(self) -> int:
        return self._watcher.dropped

    def __iter__(self) -> Iterator[PoseMessage]:
        self._poses = aiter(self._watcher)
        return self._loop.iterate(self._poses)

    def close(self) -> None:
        """Close the watch and its loop thread; closing again does nothing."""
        if self._closed:
            return
        self._closed = True
        try:
            if self._poses is not None:  # a loop left early: end its generator on its loop
                self._loop.run(self._poses.aclose())
            self._loop.run(self._watcher.close())
        finally:
            self._loop.stop()

    def __enter__(self) -> SyncWatcher:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, err: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


def watch_sync(
    url: str,
    device_id: str,
    since: float | None = None,
    token: str | None = None,
    **ws_options: Any,
) -> SyncWatcher:
    """`watch`, blocking: same arguments, same errors."""
    loop = LoopThread()
    try:
        watcher = loop.run(watch(url, device_id, since, token, **ws_options))
    except BaseException:
        loop.stop()
        raise
    return SyncWatcher(loop, watcher)
