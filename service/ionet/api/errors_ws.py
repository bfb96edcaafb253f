"""An error on a WebSocket: the `error` message, then the close code of its table row."""

from __future__ import annotations

from starlette.websockets import WebSocket

from ionet.api.errors import ApiError
from ionet.api.prometheus import Metrics
from ionet.api.wire import messages


async def refuse(ws: WebSocket, metrics: Metrics, err: ApiError) -> None:
    """End an accepted socket that never got a session (the client can tell why)."""
    metrics.errors.labels(code=err.code).inc()
    await ws.send_text(messages.error_text(err))
    await ws.close(err.close_code, err.close_reason)
