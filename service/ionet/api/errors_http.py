"""An error on HTTP: its `{code, message}` body with the status of its table row."""

from __future__ import annotations

import math

from fastapi.responses import JSONResponse
from starlette.status import HTTP_401_UNAUTHORIZED

from ionet.api.errors import ApiError
from ionet.api.metrics import Metrics


def http_error(metrics: Metrics, err: ApiError) -> JSONResponse:
    metrics.errors.labels(code=err.code).inc()
    headers = {}
    if err.status == HTTP_401_UNAUTHORIZED:
        headers["WWW-Authenticate"] = "Bearer"
    if err.retry_after_s is not None:
        headers["Retry-After"] = str(math.ceil(err.retry_after_s))
    return JSONResponse(err.body(), err.status, headers or None)
