"""Blocking streaming client: the asyncio client run on an event loop thread of its own."""

from __future__ import annotations

import asyncio
import threading
from collections.abc import AsyncIterator, Coroutine, Iterator
from types import TracebackType
from typing import Any, TypeVar

from ionet_client.backoff import NO_RETRY, Backoff
from ionet_client.messages import Ready, ServerMessage
from ionet_client.stream import Initial, StreamClient, connect
from ionet_client.wire import Rows

T = TypeVar("T")


class LoopThread:
    """An event loop on a thread of its own, for the blocking clients."""

    def __init__(self) -> None:
        self.loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self.loop.run_forever, daemon=True)
        self._thread.start()

    def run(self, coro: Coroutine[Any, Any, T]) -> T:
        return asyncio.run_coroutine_threadsafe(coro, self.loop).result()

    def iterate(self, items: AsyncIterator[T]) -> Iterator[T]:
        """`items` for a blocking caller: each next item awaited on the loop."""

        async def step() -> T:
            return await anext(items)

        while True:
            try:
                yield self.run(step())
            except StopAsyncIteration:
                return

    def stop(self) -> None:
        self.loop.call_soon_threadsafe(self.loop.stop)
        self._thread.join()
        self.loop.close()


class SyncStreamClient:
    """The blocking twin of `StreamClient`; `connect_sync` opens it. Iterate it for messages."""

    def __init__(self, loop: LoopThread, client: StreamClient) -> None:
        self._loop, self._client = loop, client
        self._closed = False

    @property
    def ready(self) -> Ready:
        return self._client.ready

    @property
    def session(self) -> str:
        return self._client.session

    @property
    def reconnects(self) -> int:
        return self._client.reconnects

    def send(self, samples: Rows) -> None:
        self._loop.run(self._client.send(samples))

    def set_attachment(self, value: str) -> None:
        self._loop.run(self._client.set_attachment(value))

    def send_fix(
        self,
        t: float,
        x: float,
        y: float,
        sigma_m: float,
        heading: float | None = None,
        sigma_heading: float | None = None,
    ) -> None:
        self._loop.run(self._client.send_fix(t, x, y, sigma_m, heading, sigma_heading))

    def send_geo_fix(
        self,
        t: float,
        lat: float,
        lon: float,
        sigma_m: float,
        heading: float | None = None,
        sigma_heading: float | None = None,
    ) -> None:
        self._loop.run(self._client.send_geo_fix(t, lat, lon, sigma_m, heading, sigma_heading))

    def end(self) -> None:
        self._loop.run(self._client.end())

    def recv(self) -> ServerMessage:
        return self._loop.run(self._client.recv())

    def __iter__(self) -> Iterator[ServerMessage]:
        return self._loop.iterate(aiter(self._client))

    def close(self) -> None:
        """Close the stream and its loop thread; closing again does nothing."""
        if self._closed:
            return
        self._closed = True
        try:
            self._loop.run(self._client.close())
        finally:
            self._loop.stop()

    def __enter__(self) -> SyncStreamClient:
        return self

    def __exit__(
        self, kind: type[BaseException] | None, err: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


def connect_sync(
    url: str,
    device_id: str,
    attachment: str = "auto",
    initial: Initial = (0.0, 0.0, 0.0),
    binary: bool = False,
    backoff: Backoff = NO_RETRY,
    token: str | None = None,
    **ws_options: Any,
) -> SyncStreamClient:
    """`connect`, blocking: same arguments, same errors."""
    loop = LoopThread()
    try:
        client = loop.run(
            connect(url, device_id, attachment, initial, binary, backoff, token=token, **ws_options)
        )
    except BaseException:
        loop.stop()
        raise
    return SyncStreamClient(loop, client)
