"""uvicorn's WebSocket protocol with small send buffers on each connection.

A client that reads too slowly should lose its *oldest* poses (the session's send queue drops
them). Bytes already handed to the transport or the kernel cannot be dropped, and by default
those buffers hold megabytes, i.e. minutes of stale poses. Capping both keeps a slow
client's backlog in the send queue, where the drop-oldest rule applies; a pose stream needs
a couple of KiB/s, far below what even a small buffer carries.
"""

from __future__ import annotations

import asyncio
import socket

from uvicorn.protocols.websockets.websockets_sansio_impl import WebSocketsSansIOProtocol


def with_send_buffer(nbytes: int) -> type[asyncio.Protocol]:
    """The protocol class for `uvicorn.run(ws=...)`, buffering at most ~`nbytes` per layer."""

    class SmallSendBuffer(WebSocketsSansIOProtocol):
        def connection_made(self, transport: asyncio.BaseTransport) -> None:
            sock = transport.get_extra_info("socket")
            if sock is not None:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, nbytes)
            if isinstance(transport, asyncio.WriteTransport):
                transport.set_write_buffer_limits(high=nbytes)
            super().connection_made(transport)

    return SmallSendBuffer
