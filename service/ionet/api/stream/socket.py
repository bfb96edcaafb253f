"""uvicorn's WebSocket protocol with small send buffers and a patient keep-alive.

A client that reads too slowly should lose its *oldest* poses (the session's send queue drops
them). Bytes already handed to the transport or the kernel cannot be dropped, and by default
those buffers hold megabytes, i.e. minutes of stale poses. Capping both keeps a slow
client's backlog in the send queue, where the drop-oldest rule applies; a pose stream needs
a couple of KiB/s, far below what even a small buffer carries.

Keep-alive: a peer's pong travels behind the frames it sent before it. While the server is
not reading a stream (it is throttled, or its windows are queued) or the peer is still
sending, a late pong means a busy connection, not a dead one: the ping is written off and
the next one scheduled. Only a peer that is read from and sends nothing, pong included, for a
whole ping timeout is closed (1011).
"""

from __future__ import annotations

import asyncio
import socket

from uvicorn._types import ASGISendEvent
from uvicorn.protocols.utils import ClientDisconnected
from uvicorn.protocols.websockets.websockets_sansio_impl import WebSocketsSansIOProtocol
from websockets.exceptions import PayloadTooBig
from websockets.frames import Frame, Opcode

from ionet.api.errors import ApiError, Code
from ionet.api.wire import messages

# Messages up to SMALL bytes, up to QUEUED of them, wait for the app without pausing reading.
SMALL = 16384
QUEUED = 4


def with_send_buffer(nbytes: int) -> type[asyncio.Protocol]:
    """The protocol class for `uvicorn.run(ws=...)`, buffering at most ~`nbytes` per layer."""

    class SmallSendBuffer(WebSocketsSansIOProtocol):
        def connection_made(self, transport: asyncio.BaseTransport) -> None:
            self.heard_at = 0.0  # loop time the peer last sent anything
            sock = transport.get_extra_info("socket")
            if sock is not None:  # Linux doubles what is set (its bookkeeping): ask for half
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, max(nbytes // 2, 2048))
            if isinstance(transport, asyncio.WriteTransport):
                transport.set_write_buffer_limits(high=nbytes)
            super().connection_made(transport)

        def data_received(self, data: bytes) -> None:
            self.heard_at = self.loop.time()
            super().data_received(data)

        def send_receive_event_to_app(self) -> None:
            # uvicorn pauses reading after every message until the app takes it: two epoll
            # calls a frame, and more of them the further the loop falls behind. Small
            # messages queue up to QUEUED without a pause; any other pauses reading, so what a
            # client the app is not reading (throttled, or its windows queued) can have
            # buffered stays bounded.
            small = sum(map(len, self.frames)) <= SMALL
            if self.read_paused or self.queue.qsize() >= QUEUED - 1 or not small:
                super().send_receive_event_to_app()
                return
            self.read_paused = True  # what uvicorn checks before pausing
            try:
                super().send_receive_event_to_app()
            finally:
                self.read_paused = False

        async def send(self, message: ASGISendEvent) -> None:
            if self.close_sent and self.transport.is_closing():
                # Closed under the app (keep-alive, protocol error): a disconnect, which the
                # app handles, not the RuntimeError uvicorn raises for an app's own mistake.
                raise ClientDisconnected
            await super().send(message)

        def handle_parser_exception(self) -> None:
            # A message over ws_max_size is never buffered whole, so the app cannot answer
            # it; the client still gets its `frame_too_big` error before the 1009.
            if isinstance(self.conn.parser_exc, PayloadTooBig):
                limit = self.config.ws_max_size
                err = ApiError(Code.FRAME_TOO_BIG, f"a message over {limit} bytes")
                text = Frame(Opcode.TEXT, messages.error_text(err).encode())
                self.transport.write(text.serialize(mask=False))
            super().handle_parser_exception()

        def keepalive_timeout(self) -> None:
            if self.read_paused or self.heard_at > self.ping_sent_at:
                self.pong_timer = None
                self.pending_ping_payload = None  # its pong, when it comes, is ignored
                self.schedule_ping()
                return
            super().keepalive_timeout()

    return SmallSendBuffer
