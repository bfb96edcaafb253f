"""Asyncio streaming client over `websockets`: hello, sample frames, server messages.

With a `Backoff`, opening retries while the service is unreachable or not ready, and a stream
that breaks (server restart, network) is reopened: a new session that starts at the last pose
received, with the same attachment setting. Poses of samples not yet answered when it broke
are lost with the old session (the new one refills its window first).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
from collections.abc import AsyncIterator
from types import TracebackType
from typing import Any
from urllib.parse import urlencode, urlsplit, urlunsplit

from websockets.asyncio.client import ClientConnection
from websockets.asyncio.client import connect as ws_connect
from websockets.datastructures import Headers
from websockets.exceptions import ConnectionClosed, ConnectionClosedOK, InvalidHandshake
from websockets.frames import CloseCode

from ionet_client.backoff import NO_RETRY, Backoff
from ionet_client.errors import ServiceUnavailable, StreamClosed, StreamRefused
from ionet_client.messages import Ready, ServerMessage, parse
from ionet_client.wire import Rows, binary_frame, json_frame

STREAM_PATH = "/v1/stream"
# Refusals that may pass: models still loading, or the session limit reached.
# Refusals that pass with time: loading, full, or restarting (a rolling update's next replica,
# or this one once restarted, takes the stream).
RETRY_CODES = frozenset({"not_ready", "overloaded", "draining"})
# Closes that a reconnect may cure: going away, abnormal, internal, restart, try again, gateway.
RETRY_CLOSES = frozenset(
    {
        CloseCode.GOING_AWAY,
        CloseCode.ABNORMAL_CLOSURE,
        CloseCode.INTERNAL_ERROR,
        CloseCode.SERVICE_RESTART,
        CloseCode.TRY_AGAIN_LATER,
        CloseCode.BAD_GATEWAY,
    }
)
Initial = tuple[float, float, float]


def stream_url(url: str, device_id: str) -> str:
    """`url` (a base `ws://host:port` or the full stream URL) with the device id query."""
    parts = urlsplit(url)
    if parts.scheme not in ("ws", "wss") or not parts.netloc:
        raise ValueError(f"stream URLs are ws://HOST:PORT or wss://HOST:PORT, got {url!r}")
    path = parts.path if parts.path not in ("", "/") else STREAM_PATH
    return urlunsplit((parts.scheme, parts.netloc, path, urlencode({"device_id": device_id}), ""))


def with_token(ws_options: dict[str, Any], token: str | None) -> dict[str, Any]:
    """`ws_options` with `Authorization: Bearer token` among its handshake headers (a header
    rather than `?token=`, which would end up in proxies' access logs)."""
    if token is None:
        return ws_options
    headers = Headers(ws_options.get("additional_headers") or {})
    if "Authorization" in headers:
        raise ValueError("give either token= or an Authorization header, not both")
    headers["Authorization"] = f"Bearer {token}"
    return {**ws_options, "additional_headers": headers}


async def open_stream(
    url: str, hello: dict[str, Any], backoff: Backoff, ws_options: dict[str, Any]
) -> tuple[ClientConnection, Ready]:
    """Connect, send the hello, and wait for `ready`, retrying per `backoff`."""
    delays = backoff.delays()
    # The server reads a stream sending faster than real time at its own pace, and our pong
    # waits behind the frames we sent before it: a late pong is no sign of a dead server.
    options: dict[str, Any] = {"compression": None, "ping_timeout": None, **ws_options}
    while True:
        hint = 0.0  # the wait an `overloaded` refusal asks for
        try:
            ws = await ws_connect(url, **options)
        except (TimeoutError, OSError, InvalidHandshake) as err:
            why = f"cannot connect to {url}: {err}"
        else:
            try:
                # A refusal (a token, the device id) may come before the server reads the
                # hello: the send then fails, but the error message is there to be read.
                with contextlib.suppress(ConnectionClosed):
                    await ws.send(json.dumps(hello))
                first = parse(await ws.recv())
            except ConnectionClosed as err:
                why = f"{url} closed the stream before it was ready: {err}"
            else:
                if first["type"] == "ready":
                    return ws, first
                await ws.close()
                if first["type"] != "error" or first["code"] not in RETRY_CODES:
                    code = first["code"] if first["type"] == "error" else first["type"]
                    message = first["message"] if first["type"] == "error" else str(first)
                    raise StreamRefused(code, message)
                why = f"{url} refused the stream: {first['code']}: {first['message']}"
                hint = float(first.get("retry_after_s") or 0.0)
        delay = next(delays, None)
        if delay is None:
            raise ServiceUnavailable(why)
        await asyncio.sleep(max(delay, hint))


class StreamClient:
    """One device's stream; `connect` opens it. Iterate it for the server's messages."""

    def __init__(
        self,
        ws: ClientConnection,
        ready: Ready,
        url: str,
        hello: dict[str, Any],
        binary: bool,
        backoff: Backoff,
        ws_options: dict[str, Any],
    ) -> None:
        self.ws = ws
        self.ready = ready
        self.binary = binary
        self.seq = 0
        self.reconnects = 0
        self._url, self._hello, self._backoff, self._ws_options = url, hello, backoff, ws_options
        self._lock = asyncio.Lock()
        self._ended = False

    @property
    def session(self) -> str:
        return self.ready["session"]

    async def send(self, samples: Rows) -> None:
        """Send rows [t, ax, ay, az, gx, gy, gz] as one frame (binary: IMU values as float32)."""
        frame = (binary_frame if self.binary else json_frame)(self.seq, samples)
        await self._send(frame)
        self.seq = (self.seq + 1) % (1 << 32)

    async def set_attachment(self, value: str) -> None:
        """Override attachment detection ("auto" returns to it); kept across reconnects."""
        self._hello["attachment"] = value
        await self._send(json.dumps({"type": "attachment", "value": value}))

    async def send_fix(
        self,
        t: float,
        x: float,
        y: float,
        sigma_m: float,
        heading: float | None = None,
        sigma_heading: float | None = None,
    ) -> None:
        """A position fix at device time `t`: metres east (`x`) and north (`y`) of the app's
        origin, 1-sigma `sigma_m`; optionally a heading (rad CCW from east). From the first
        one on, poses are in that world frame (docs/protocol.md, "Fixes"). Send it before the
        samples of its time for the poses REST would give."""
        await self._send_fix({"t": t, "x": x, "y": y}, sigma_m, heading, sigma_heading)

    async def send_geo_fix(
        self,
        t: float,
        lat: float,
        lon: float,
        sigma_m: float,
        heading: float | None = None,
        sigma_heading: float | None = None,
    ) -> None:
        """A geodetic fix (WGS84 degrees): the session's world frame is then metres east and
        north of its first one (a `frame_anchor` message says where)."""
        await self._send_fix({"t": t, "lat": lat, "lon": lon}, sigma_m, heading, sigma_heading)

    async def _send_fix(
        self,
        where: dict[str, float],
        sigma_m: float,
        heading: float | None,
        sigma_heading: float | None,
    ) -> None:
        fix: dict[str, Any] = {"type": "fix", **where, "sigma_m": sigma_m}
        if heading is not None:
            fix |= {"heading": heading, "sigma_heading": sigma_heading or 0.1}
        await self._send(json.dumps(fix))

    async def end(self) -> None:
        """Ask for the remaining poses, an `end` summary, then a normal close."""
        self._ended = True
        await self._send(json.dumps({"type": "end"}))

    async def recv(self) -> ServerMessage:
        """The next server message; a normal close raises `StreamClosed`."""
        while True:
            ws = self.ws
            try:
                return self._seen(parse(await ws.recv()))
            except ConnectionClosedOK as err:
                raise StreamClosed(err.rcvd.code if err.rcvd else None, "closed normally") from err
            except ConnectionClosed as err:
                await self._recover(ws, err)

    async def __aiter__(self) -> AsyncIterator[ServerMessage]:
        """Server messages until the server closes normally (after `end`)."""
        while True:
            ws = self.ws
            try:
                async for raw in ws:
                    yield self._seen(parse(raw))
                return
            except ConnectionClosed as err:
                await self._recover(ws, err)

    async def close(self) -> None:
        self._ended = True
        await self.ws.close()

    async def __aenter__(self) -> StreamClient:
        return self

    async def __aexit__(
        self, kind: type[BaseException] | None, err: BaseException | None, tb: TracebackType | None
    ) -> None:
        await self.close()

    def _seen(self, msg: ServerMessage) -> ServerMessage:
        if msg["type"] == "pose":  # a reopened stream starts where this one got to
            self._hello["initial"] = {"x": msg["x"], "y": msg["y"], "psi": msg["psi"]}
        return msg

    async def _send(self, data: str | bytes) -> None:
        while True:
            ws = self.ws
            try:
                await ws.send(data)
                return
            except ConnectionClosed as err:
                await self._recover(ws, err)

    async def _recover(self, broken: ClientConnection, err: ConnectionClosed) -> None:
        """Reopen the stream after `broken` closed abnormally, or raise `StreamClosed`."""
        code = err.rcvd.code if err.rcvd else CloseCode.ABNORMAL_CLOSURE
        reason = err.rcvd.reason if err.rcvd else "no close frame"
        if self._ended or self._backoff.attempts == 0 or code not in RETRY_CLOSES:
            raise StreamClosed(code, reason) from err
        async with self._lock:
            if self.ws is broken:  # else the sender or the reader reopened it already
                self.ws, self.ready = await open_stream(
                    self._url, self._hello, self._backoff, self._ws_options
                )
                self.reconnects += 1


async def connect(
    url: str,
    device_id: str,
    attachment: str = "auto",
    initial: Initial = (0.0, 0.0, 0.0),
    binary: bool = False,
    backoff: Backoff = NO_RETRY,
    resume: bool = False,
    token: str | None = None,
    **ws_options: Any,
) -> StreamClient:
    """Open a stream, send the hello, and wait for `ready`.

    `token` (from `ionet token`; needed when the server has IONET_AUTH_SECRET set) is sent as
    `Authorization: Bearer`, on every reconnect too.

    With `resume`, the server carries on from the device's last checkpoint if it has one:
    `ready["resumed"]` says so, and the samples after `ready["resume_t"]` are to be resent
    (`ResumingStream` does that for you).

    Raises `StreamRefused` when the server answers with an error, `ServiceUnavailable` when it
    cannot be reached (after `backoff`'s retries; by default none). Extra keyword arguments go
    to `websockets.asyncio.client.connect`.
    """
    full = stream_url(url, device_id)
    x, y, psi = initial
    hello: dict[str, Any] = {
        "type": "hello",
        "attachment": attachment,
        "initial": {"x": x, "y": y, "psi": psi},
        "resume": resume,
    }
    options = with_token(ws_options, token)
    ws, ready = await open_stream(full, hello, backoff, options)
    return StreamClient(ws, ready, full, hello, binary, backoff, options)
