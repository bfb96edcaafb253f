"""`/v1/stream`: one WebSocket per device; a receive loop feeding its Session, a sender task."""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import Callable

from fastapi import APIRouter, WebSocket, WebSocketDisconnect
from starlette.types import Message

from ionet.api import stream_face
from ionet.api.auth import Scope, authorized
from ionet.api.errors import ApiError, Code
from ionet.api.errors_ws import refuse
from ionet.api.prometheus import Metrics
from ionet.api.service import Service
from ionet.api.sessions.outbox import Close, Outbox
from ionet.api.sessions.session import Session
from ionet.api.wire.protocol import device_id_error

router = APIRouter()
# How long a closing connection may take to flush what is queued before it is cut.
FLUSH_TIMEOUT_S = 10.0


async def _send(ws: WebSocket, outbox: Outbox, metrics: Metrics) -> None:
    """The only writer of the socket: drains the outbox until its Close."""
    with contextlib.suppress(WebSocketDisconnect, OSError):
        while True:
            item = await outbox.get()
            if isinstance(item, Close):
                if item.final is not None:
                    await ws.send_text(item.final)
                await ws.close(item.code, item.reason)
                return
            if isinstance(item, str):
                await ws.send_text(item)
                continue
            text, stamp = item
            await ws.send_text(text)
            metrics.pose_latency.observe(time.monotonic() - stamp)


async def _receive(
    ws: WebSocket, session: Session, service: Service, opened: Callable[[], None]
) -> bool:
    """Handle frames until the client leaves (False) or the session closes (True); the
    stream's place among those opening is given back (`opened`) after its first frame.

    A reader task stays one frame ahead of the handler, so a departure is seen while a frame
    is still being handled (throttled, or waiting for room): the session stops work for it
    at once. Holding one frame keeps TCP back-pressure on a client that sends too fast.
    """
    inbox: asyncio.Queue[Message | None] = asyncio.Queue(maxsize=1)

    async def read() -> None:
        with contextlib.suppress(WebSocketDisconnect):
            while (message := await ws.receive())["type"] != "websocket.disconnect":
                await inbox.put(message)
        session.depart()
        with contextlib.suppress(asyncio.QueueFull):
            inbox.put_nowait(None)  # wakes the handler if it waits for a frame

    reader = asyncio.create_task(read())
    try:
        while not session.outbox.closing:
            message = await inbox.get()
            if message is None or session.gone.is_set():
                return False
            try:
                data, text = message.get("bytes"), message.get("text")
                await stream_face.handle_frame(session, service, data, text)
            except ApiError as err:  # only `overloaded`: the client does not read its errors
                session.fail(err)
            opened()
        return True
    finally:
        reader.cancel()


async def _close_when_idle(session: Session, idle_s: float) -> None:
    """Close a stream that has sent no samples for `idle_s` (IONET_IDLE_TIMEOUT_S)."""
    while (left := session.last_active + idle_s - time.monotonic()) > 0:
        await asyncio.sleep(left)
    session.fail(ApiError(Code.IDLE_TIMEOUT, f"no samples for {idle_s:g} s"))


@router.websocket("/v1/stream")
async def stream(ws: WebSocket) -> None:
    service: Service = ws.app.state.service
    opened = await service.openings.enter()  # before the handshake is answered
    try:
        await _stream(ws, service, opened)
    finally:
        opened()


async def _stream(ws: WebSocket, service: Service, opened: Callable[[], None]) -> None:
    metrics = service.metrics
    await ws.accept()
    device_id = ws.query_params.get("device_id", "")
    if (refused := device_id_error(device_id)) is not None:
        return await refuse(ws, metrics, refused)
    if not await authorized(ws, Scope.STREAM, device_id):
        return
    try:
        session = await stream_face.open_stream(
            service, device_id, ws.client.host if ws.client else ""
        )
    except ApiError as err:
        return await refuse(ws, metrics, err)
    sender = asyncio.create_task(_send(ws, session.outbox, metrics))
    idle_s = service.settings.idle_timeout_s
    watchdog = asyncio.create_task(_close_when_idle(session, idle_s)) if idle_s else None
    try:
        if await _receive(ws, session, service, opened):
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(asyncio.shield(sender), FLUSH_TIMEOUT_S)
    finally:
        sender.cancel()
        if watchdog is not None:
            watchdog.cancel()
        await stream_face.close(service, session)
