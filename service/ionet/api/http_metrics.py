"""Count and time every HTTP request by the route that answered it (ASGI middleware).

Labels are the route's template (`/v1/devices/{device_id}/poses`), never the raw path, and one
of a few methods, so that no client can grow the number of series: a request that no route
matched is `unmatched`, an unusual method `other`. WebSockets are measured by the stream's own
metrics.
"""

from __future__ import annotations

import time

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from ionet.api.prometheus import Metrics

METHODS = frozenset({"GET", "HEAD", "POST", "PUT", "PATCH", "DELETE", "OPTIONS"})
UNMATCHED = "unmatched"


class HttpMetrics:
    def __init__(self, app: ASGIApp, metrics: Metrics) -> None:
        self.app = app
        self.metrics = metrics

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        # An exception that escapes the app is answered 500 further out (Starlette's
        # ServerErrorMiddleware), after this middleware has seen no answer start.
        status = 500

        async def answer(message: Message) -> None:
            nonlocal status
            if message["type"] == "http.response.start":
                status = message["status"]
            await send(message)

        start = time.perf_counter()
        try:
            await self.app(scope, receive, answer)
        finally:
            # The router put the matched route into the scope (FastAPI's routes do).
            route = getattr(scope.get("route"), "path", UNMATCHED)
            method = scope["method"] if scope["method"] in METHODS else "other"
            self.metrics.http_requests.labels(route, method, str(status)).inc()
            self.metrics.http_duration.labels(route, method).observe(time.perf_counter() - start)
