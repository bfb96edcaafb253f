"""`GET /v1/devices/{id}/poses` and the watch socket `/v1/watch?device_id=ID`.

Both only read a device's poses: with authentication on, a token for that device with the
`watch` scope (the poses endpoint, being HTTP, also takes `rest`: either token a viewer or
a REST client holds reads them)."""

from __future__ import annotations

import asyncio
import contextlib
import json
import math

from fastapi import APIRouter, Depends, Request, WebSocket, WebSocketDisconnect
from fastapi.responses import Response

from ionet.api.auth import Scope, authorized, require
from ionet.api.errors import ApiError, Code
from ionet.api.errors_http import AUTH_CODES, error_responses
from ionet.api.errors_ws import refuse
from ionet.api.service import Service
from ionet.api.sessions.outbox import Close, Outbox
from ionet.api.sessions.pose_log import PoseLog
from ionet.api.sessions.read_pace import WATCH_COST, ReadPace
from ionet.api.wire.messages import pose_text
from ionet.api.wire.protocol import device_id_error

router = APIRouter()
READ_POSES = frozenset({Scope.WATCH, Scope.REST})
# Poses per GET by default, and at most: a page is built in one go (~2.3 ms per 1000), at
# the pace of every log read (sessions/read_pace.py).
PAGE, MAX_PAGE = 1000, 2000
WATCH_PAGE = 200  # poses a watcher's first fill takes from the log at a time
# A watcher's first fill yields the loop after this many sends: 30 watchers filling at once
# then hold a loop turn ~15 ms, not an hour of poses each.
SENDS_PER_TURN = 20


def _limit(value: str | None) -> int:
    if value is None:
        return PAGE
    if not value.isdigit() or not 1 <= int(value) <= MAX_PAGE:
        raise ApiError(Code.BAD_PARAMETER, f"limit must be an integer 1-{MAX_PAGE}: {value!r}")
    return int(value)


def _since(value: str | None) -> float | None:
    if value is None:
        return None
    try:
        t = float(value)
    except ValueError:
        t = math.nan
    if not math.isfinite(t):
        raise ApiError(Code.BAD_PARAMETER, f"since must be a finite number of seconds: {value!r}")
    return t


@router.get(
    "/v1/devices/{device_id}/poses",
    summary="Poses of a device's current session",
    responses=error_responses(*AUTH_CODES, Code.UNKNOWN_DEVICE, Code.BAD_PARAMETER),
    dependencies=[Depends(require(READ_POSES))],
)
async def poses(request: Request, device_id: str) -> Response:
    service: Service = request.app.state.service
    since = _since(request.query_params.get("since"))
    limit = _limit(request.query_params.get("limit"))
    log = service.devices.logs.get(device_id)
    if log is None:
        raise ApiError(Code.UNKNOWN_DEVICE, f"no session of device {device_id!r} is known")
    await service.devices.pace.take(len(log.span(since, limit)))
    # Taken again after the wait: the log may have grown, or been trimmed, meanwhile.
    span = log.span(since, limit)
    more = span.stop < len(log)
    head = {
        "device_id": device_id,
        "session": log.session,
        "evicted": log.evicted,
        "next": log.columns[0][span.stop - 1] if more else None,
    }
    body = json.dumps(head)[:-1] + f', "poses": {log.json_of(span)}}}'
    return Response(body, media_type="application/json")


async def _send(
    ws: WebSocket,
    outbox: Outbox,
    log: PoseLog | None,
    since: float | None,
    until: float | None,
    pace: ReadPace,
) -> None:
    watching = await outbox.get()
    assert isinstance(watching, str)
    await ws.send_text(watching)
    more, after = log is not None, since
    while log is not None and more:  # the log first, at the pace and as the socket takes it
        await pace.take(WATCH_COST * len(log.span(after, WATCH_PAGE, until)))
        page, more = log.page(after, WATCH_PAGE, until)
        texts = [pose_text(p) for p in page]
        for k, text in enumerate(texts, 1):
            await ws.send_text(text)
            if k % SENDS_PER_TURN == 0:
                await asyncio.sleep(0)
        after = page[-1].t if page else after
    while True:
        item = await outbox.get()
        if isinstance(item, Close):
            await ws.close(item.code, item.reason)
            return
        await ws.send_text(item if isinstance(item, str) else item[0])


@router.websocket("/v1/watch")
async def watch(ws: WebSocket) -> None:
    """A device's poses as they are computed (the `pose` messages of /v1/stream)."""
    service: Service = ws.app.state.service
    await ws.accept()
    device = ws.query_params.get("device_id", "")
    if (refused := device_id_error(device)) is not None:
        return await refuse(ws, service.metrics, refused)
    if not await authorized(ws, Scope.WATCH, device):
        return
    try:
        since = _since(ws.query_params.get("since"))
    except ApiError as err:
        return await refuse(ws, service.metrics, err)
    outbox, log, until = service.devices.watch(device)
    sender = asyncio.create_task(_send(ws, outbox, log, since, until, service.devices.pace))
    try:
        with contextlib.suppress(WebSocketDisconnect, OSError):
            while (await ws.receive())["type"] != "websocket.disconnect":
                pass  # a viewer sends nothing; its frames are ignored
    finally:
        sender.cancel()
        service.devices.unwatch(device, outbox)
