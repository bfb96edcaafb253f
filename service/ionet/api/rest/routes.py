"""HTTP routes: trajectory, models, health, readiness and metrics."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Depends, Request, Response
from fastapi.responses import JSONResponse
from prometheus_client import CONTENT_TYPE_LATEST

from ionet.api.auth import Scope, require
from ionet.api.errors import ApiError, Code
from ionet.api.errors_http import AUTH_CODES, error_responses
from ionet.api.http_body import read_body
from ionet.api.jobs.schemas import TrajectoryRequest, TrajectoryResponse, inline_refs
from ionet.api.service import Service

router = APIRouter()

# What /v1/models and /v1/trajectory may answer, for the OpenAPI schema (statuses: errors.py).
ERRORS = error_responses(
    Code.BAD_JSON,
    Code.BAD_SAMPLES,
    *AUTH_CODES,
    Code.BAD_ORIGIN,
    Code.BAD_ATTACHMENT,
    Code.BAD_INITIAL,
    Code.BAD_FIX,
    Code.TOO_LARGE,
    Code.UNSUPPORTED_MEDIA_TYPE,
    Code.NOT_READY,
    Code.OVERLOADED,
)
# Every /v1 HTTP endpoint: a token with the `rest` scope (when IONET_AUTH_SECRET is set).
REST_AUTH = [Depends(require(Scope.REST))]
BODY = {
    "requestBody": {
        "required": True,
        "content": {
            "application/json": {"schema": inline_refs(TrajectoryRequest.model_json_schema())},
            "text/csv": {
                "schema": {"type": "string", "example": "t,ax,ay,az,gx,gy,gz\n0.0,0,0,9.81,0,0,0"}
            },
        },
    }
}


def _service(request: Request) -> Service:
    service: Service = request.app.state.service
    if not service.ready:
        raise ApiError(Code.NOT_READY, service.failure or "models loading")
    return service


@router.get("/healthz", summary="The process is alive (and did not fail to load its models)")
async def healthz(request: Request) -> JSONResponse:
    service: Service = request.app.state.service
    failure = service.failure or service.rest.failure
    if failure:
        return JSONResponse({"status": "failed", "message": failure}, 503)
    return JSONResponse({"status": "ok"})


@router.get("/readyz", summary="Models loaded and warmed at every batch size, REST workers started")
async def readyz(request: Request) -> JSONResponse:
    service: Service = request.app.state.service
    pool = service.rest
    if service.draining:
        return JSONResponse({"status": "draining"}, 503)
    if service.ready and pool.ready:
        # Ready without a state store too: streams run, unresumable until it is back.
        store = "up" if service.checkpoints.up else "down"
        return JSONResponse({"status": "ready", "state_store": store})
    failed = service.failure or pool.failure
    return JSONResponse({"status": "failed" if failed else "loading"}, 503)


@router.get("/v1/models", summary="The model manifest", responses=ERRORS, dependencies=REST_AUTH)
async def models(request: Request) -> dict[str, Any]:
    service = _service(request)
    assert service.registry is not None
    return service.registry.manifest


@router.get("/metrics", summary="Prometheus metrics", response_class=Response)
async def metrics(request: Request) -> Response:
    service: Service = request.app.state.service
    return Response(service.metrics.render(), media_type=CONTENT_TYPE_LATEST)


@router.post(
    "/v1/trajectory",
    summary="Poses for a whole recording (JSON or CSV)",
    response_model=TrajectoryResponse,
    responses=ERRORS,
    openapi_extra=BODY,
    dependencies=REST_AUTH,
)
async def trajectory(request: Request) -> Response:
    service = _service(request)
    body = await read_body(request, service.settings.max_body_bytes)
    content_type = request.headers.get("content-type", "")
    answer = await service.trajectory(body, content_type, dict(request.query_params))
    return Response(answer, media_type="application/json")
