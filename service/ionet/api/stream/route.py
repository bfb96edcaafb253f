"""`/v1/stream`: one WebSocket per device; a receive loop feeding its Session, a sender task."""

from __future__ import annotations

import asyncio
import contextlib
import json
import time

from fastapi import APIRouter, WebSocket, WebSocketDisconnect
from starlette.types import Message

from ionet.api.errors import ApiError, Code
from ionet.api.metrics import Metrics
from ionet.api.service import Service
from ionet.api.stream.outbox import Close, Outbox
from ionet.api.stream.protocol import (
    DEVICE_ID,
    End,
    FrameError,
    Hello,
    Imu,
    SetAttachment,
    parse_binary,
    parse_text,
)
from ionet.api.stream.session import Session

router = APIRouter()
# How long a closing connection may take to flush what is queued before it is cut.
FLUSH_TIMEOUT_S = 10.0

UNSUPPORTED, POLICY, TOO_BIG, TRY_LATER = 1003, 1008, 1009, 1013
HELLO_FIRST = "a hello is only allowed as the first frame"


async def _refuse(ws: WebSocket, metrics: Metrics, err: ApiError, close_code: int) -> None:
    metrics.errors.labels(code=err.code).inc()
    await ws.send_text(json.dumps({"type": "error", "code": err.code, "message": err.message}))
    await ws.close(close_code, err.message[:120])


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


async def _handle(session: Session, service: Service, message: Message) -> None:
    """Act on one client frame; errors are reported or end the session, never raised."""
    data, text = message.get("bytes"), message.get("text")
    size = len(data) if data is not None else len(text or "")
    if size > service.settings.max_frame_bytes:
        limit = service.settings.max_frame_bytes
        session.fail(ApiError(Code.FRAME_TOO_BIG, f"{size} bytes over {limit}"), TOO_BIG)
        return
    try:
        msg = parse_binary(data) if data is not None else parse_text(text or "")
    except FrameError as err:
        if err.code is Code.BAD_HELLO:
            if session.started:
                session.fail(ApiError(Code.HELLO_AFTER_START, HELLO_FIRST), POLICY)
            else:
                session.fail(err, UNSUPPORTED)
            return
        if not session.started:
            session.start(None, service.models)
        session.report(err)
        return
    if isinstance(msg, Hello):
        if session.started:
            session.fail(ApiError(Code.HELLO_AFTER_START, HELLO_FIRST), POLICY)
            return
        try:
            session.start(msg, service.models)
        except ApiError as err:
            session.fail(err, UNSUPPORTED)
        return
    if not session.started:
        session.start(None, service.models)
    if isinstance(msg, Imu):
        await session.push(msg)
    elif isinstance(msg, SetAttachment):
        session.set_attachment(msg.value)
    elif isinstance(msg, End):
        await session.finish()


async def _receive(ws: WebSocket, session: Session, service: Service) -> bool:
    """Read frames until the client leaves (False) or the session closes (True)."""
    while not session.outbox.closing:
        message = await ws.receive()
        if message["type"] == "websocket.disconnect":
            return False
        try:
            await _handle(session, service, message)
        except ApiError as err:  # only `overloaded`: the client does not read its errors
            session.fail(err, POLICY)
    return True


@router.websocket("/v1/stream")
async def stream(ws: WebSocket) -> None:
    service: Service = ws.app.state.service
    metrics = service.metrics
    await ws.accept()
    device_id = ws.query_params.get("device_id", "")
    if not DEVICE_ID.fullmatch(device_id):
        err = ApiError(Code.BAD_DEVICE_ID, "device_id must be 1-64 characters of [A-Za-z0-9_.-]")
        return await _refuse(ws, metrics, err, POLICY)
    if not service.ready:
        return await _refuse(ws, metrics, ApiError(Code.NOT_READY, "models loading"), TRY_LATER)
    if len(service.sessions) >= service.settings.max_sessions and device_id not in service.sessions:
        err = ApiError(Code.OVERLOADED, f"{len(service.sessions)} sessions open, the maximum")
        return await _refuse(ws, metrics, err, TRY_LATER)

    session = service.open_session(device_id)
    sender = asyncio.create_task(_send(ws, session.outbox, metrics))
    try:
        if await _receive(ws, session, service):
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(asyncio.shield(sender), FLUSH_TIMEOUT_S)
    finally:
        sender.cancel()
        service.close_session(session)
