"""The FastAPI application: routes, error handling, and model loading in the background."""

from __future__ import annotations

import asyncio
import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.middleware.cors import CORSMiddleware
from fastapi.openapi.utils import get_openapi
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException

from ionet import __version__
from ionet.api.devices.routes import router as devices_router
from ionet.api.errors import TABLE, ApiError, Code
from ionet.api.errors_http import http_error
from ionet.api.http_metrics import HttpMetrics
from ionet.api.ingest.feed import Feeds
from ionet.api.ingest.routes import router as ingest_router
from ionet.api.page import router as page_router
from ionet.api.rest.routes import router as rest_router
from ionet.api.service import Service
from ionet.api.settings import Settings
from ionet.api.stream.route import router as stream_router

log = logging.getLogger(__name__)
# The framework's own refusals, named by the code whose status they have.
HTTP_CODES = {TABLE[c].status: c for c in (Code.NOT_FOUND, Code.METHOD_NOT_ALLOWED, Code.TOO_LARGE)}


def create_app(settings: Settings | None = None) -> FastAPI:
    """An app that starts answering at once; /readyz turns 200 once models are warm."""
    service = Service(settings or Settings())

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        # Loading and warming take seconds: /healthz answers meanwhile, /readyz says 503. The
        # REST workers (processes of their own) load their models at the same time.
        loading = asyncio.create_task(asyncio.to_thread(service.load))
        workers = asyncio.create_task(asyncio.to_thread(service.rest.start))
        claims = asyncio.create_task(service.store.watch_claims(service.on_claim))
        writer = asyncio.create_task(service.checkpoints.run())
        load = asyncio.create_task(service.watch_load())
        try:
            yield
        finally:
            load.cancel()
            claims.cancel()
            # The sessions' last checkpoints (drained or closed) are written before it stops.
            await service.checkpoints.flush(service.settings.state_timeout_s)
            writer.cancel()
            await loading
            await workers
            await asyncio.to_thread(service.rest.stop)
            service.stop()
            await service.aclose()

    app = FastAPI(
        title="ionet",
        version=__version__,
        summary="Real-time inertial odometry (IONet): IMU samples in, poses out",
        description="WebSocket protocol: see docs/protocol.md (`/v1/stream`).",
        lifespan=lifespan,
    )
    app.state.service = service
    app.state.ingest = Feeds(service)

    @app.exception_handler(ApiError)
    async def api_error(request: Request, err: ApiError) -> JSONResponse:
        return http_error(service.metrics, err)

    # Errors raised by the framework get the same {code, message} body as the API's own, with
    # the status the framework chose (any other than those of HTTP_CODES is `bad_request`).
    @app.exception_handler(HTTPException)
    async def framework_error(request: Request, err: HTTPException) -> JSONResponse:
        code = HTTP_CODES.get(err.status_code, Code.BAD_REQUEST)
        service.metrics.errors.labels(code=code).inc()
        body = {"code": code, "message": str(err.detail)}
        return JSONResponse(body, err.status_code, getattr(err, "headers", None))

    @app.exception_handler(RequestValidationError)
    async def validation_error(request: Request, err: RequestValidationError) -> JSONResponse:
        first = err.errors()[0] if err.errors() else {}
        where = ".".join(str(p) for p in first.get("loc", ())) or "request"
        message = f"{where}: {first.get('msg', 'invalid')}"
        return http_error(service.metrics, ApiError(Code.BAD_REQUEST, message))

    @app.exception_handler(Exception)
    async def internal_error(request: Request, err: Exception) -> JSONResponse:
        log.exception("%s %s failed", request.method, request.url.path)
        return http_error(service.metrics, ApiError(Code.INTERNAL, "internal error; see the log"))

    def openapi() -> dict[str, Any]:
        """The schema, with the attachments the loaded models accept as an enum."""
        if app.openapi_schema is not None:
            return app.openapi_schema
        schema = get_openapi(
            title=app.title,
            version=app.version,
            summary=app.summary,
            description=app.description,
            routes=app.routes,
        )
        if not service.ready:
            return schema  # computed again once the models are loaded
        names = ["auto", *(m["attachment"] for m in service.models)]
        body = schema["paths"]["/v1/trajectory"]["post"]["requestBody"]["content"]
        body["application/json"]["schema"]["properties"]["attachment"]["enum"] = names
        app.openapi_schema = schema
        return schema

    app.openapi = openapi  # type: ignore[method-assign]

    if service.settings.cors:
        # Preflights and answers for web apps on other origins (IONET_CORS_ORIGINS); the
        # stream socket checks its Origin itself (IONET_ALLOWED_ORIGINS).
        app.add_middleware(
            CORSMiddleware,
            allow_origins=service.settings.cors,
            allow_methods=["GET", "POST"],
            allow_headers=["Authorization", "Content-Type"],
            max_age=600,
        )
    # Outermost: requests answered by CORS or an exception handler are counted too.
    app.add_middleware(HttpMetrics, metrics=service.metrics)
    app.include_router(rest_router)
    app.include_router(stream_router)
    app.include_router(ingest_router)
    app.include_router(devices_router)
    app.include_router(page_router)
    return app
