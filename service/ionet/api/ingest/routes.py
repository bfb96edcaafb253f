"""`POST /v1/ingest/sensor-logger`: the URL a user pastes into Sensor Logger's HTTP push.

With authentication on, a token with the `stream` scope for the device fed. The app's push
sends a URL and a body, no header of the user's choosing, so `?token=` is taken here too."""

from __future__ import annotations

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse

from ionet.api.auth import Scope, authorize, check_device
from ionet.api.drops import MALFORMED
from ionet.api.errors import ApiError, Code
from ionet.api.errors_http import AUTH_CODES, error_responses
from ionet.api.http_body import read_body
from ionet.api.ingest.convention import FRAMES
from ionet.api.ingest.feed import Feeds
from ionet.api.ingest.sensor_logger import Pushed, PushError, convert, read, read_apart
from ionet.api.service import Service
from ionet.api.wire.protocol import device_id_error

router = APIRouter()
# Bodies up to this are read here (~20 ms of the event loop); bigger ones in a REST worker.
INLINE_BYTES = 256 << 10
# What a push may answer, for the OpenAPI schema (starting its session: not ready, overloaded).
ERRORS = error_responses(
    *AUTH_CODES,
    Code.BAD_JSON,
    Code.BAD_SAMPLES,
    Code.BAD_PARAMETER,
    Code.BAD_DEVICE_ID,
    Code.TOO_LARGE,
    Code.NOT_READY,
    Code.OVERLOADED,
)


@router.post(
    "/v1/ingest/sensor-logger",
    summary="Samples pushed by the Sensor Logger app (poses: GET /v1/devices/{id}/poses)",
    responses=ERRORS,
)
async def sensor_logger(request: Request) -> JSONResponse:
    service: Service = request.app.state.service
    # The token first, so that no body is read for a client without one; the device it must
    # be for may come from the body.
    grant = authorize(request, Scope.STREAM, None, query_token=True)
    push = await _read(service, await read_body(request, service.settings.max_body_bytes))
    if push.is_test:
        return JSONResponse({"status": "ok", "test": True})
    frame = request.query_params.get("frame")
    if frame is not None and frame not in FRAMES:
        raise ApiError(Code.BAD_PARAMETER, f"frame must be one of {sorted(FRAMES)}, not {frame!r}")
    device = request.query_params.get("device_id") or push.device_id or ""
    if (refused := device_id_error(device, "?device_id= (or the push's deviceId)")) is not None:
        raise refused
    check_device(grant, device)
    feeds: Feeds = request.app.state.ingest
    key = "" if push.session_id is None else str(push.session_id)
    feed = await feeds.get(device, key, request.client.host if request.client else "")
    if feed.seen(push.message_id):
        return JSONResponse({"status": "duplicate", "session": feed.session.id})
    try:
        converted = convert(push, feed.convention, frame)
    except PushError as err:
        service.metrics.samples.inc(err.rows)
        service.metrics.samples_dropped.labels(reason=MALFORMED).inc(err.rows)
        raise
    feed.convention = converted.convention
    feed.put(push.message_id, converted.rows, converted.located.fixes)
    return JSONResponse(
        {
            "status": "ok",
            "session": feed.session.id,
            "samples": len(converted.rows),
            "fixes": len(converted.located.fixes),
            "fixes_skipped": converted.located.skipped,
            "ignored": converted.ignored,
            "frame": converted.convention.frame if converted.convention else None,
        }
    )


async def _read(service: Service, body: bytes) -> Pushed:
    if len(body) <= INLINE_BYTES:
        return read(body)
    pushed: Pushed = await service.rest.run(read_apart, body)
    return pushed
