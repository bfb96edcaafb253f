"""HTTP status of each error code the ingest and device routes answer with."""

from __future__ import annotations

import math

from fastapi.responses import JSONResponse

from ionet.api.errors import ApiError, Code
from ionet.api.service import Service

STATUS = {
    Code.BAD_JSON: 400,
    Code.BAD_SAMPLES: 400,
    Code.BAD_DEVICE_ID: 400,
    Code.BAD_PARAMETER: 400,
    Code.UNKNOWN_DEVICE: 404,
    Code.TOO_LARGE: 413,
    Code.TOO_MANY_SESSIONS: 429,
    Code.OVERLOADED: 503,
    Code.DRAINING: 503,
    Code.NOT_READY: 503,
}


def http_error(service: Service, err: ApiError) -> JSONResponse:
    service.metrics.errors.labels(code=err.code).inc()
    headers = None
    if err.retry_after_s is not None:
        headers = {"Retry-After": str(math.ceil(err.retry_after_s))}
    return JSONResponse(err.body(), STATUS.get(err.code, 500), headers)
