"""An error on HTTP: its `{code, message}` body with the status of its table row."""

from __future__ import annotations

import math
from typing import Any

from fastapi.responses import JSONResponse
from pydantic import BaseModel, Field
from starlette.status import HTTP_401_UNAUTHORIZED

from ionet.api.errors import TABLE, ApiError, Code
from ionet.api.prometheus import Metrics

# Every endpoint that checks a token may answer these (when IONET_AUTH_SECRET is set).
AUTH_CODES = (
    Code.NO_TOKEN,
    Code.BAD_TOKEN,
    Code.TOKEN_EXPIRED,
    Code.WRONG_DEVICE,
    Code.WRONG_SCOPE,
)


class ErrorBody(BaseModel):
    code: str
    message: str
    retry_after_s: float | None = Field(None, description="on a refusal that passes with time")


def error_responses(*codes: Code) -> dict[int | str, dict[str, Any]]:
    """An endpoint's error answers for its OpenAPI `responses`: per status, its codes."""
    return {
        status: {
            "model": ErrorBody,
            "description": " | ".join(c for c in codes if TABLE[c].status == status),
        }
        for status in sorted({TABLE[c].status for c in codes})
    }


def http_error(metrics: Metrics, err: ApiError) -> JSONResponse:
    metrics.errors.labels(code=err.code).inc()
    headers = {}
    if err.status == HTTP_401_UNAUTHORIZED:
        headers["WWW-Authenticate"] = "Bearer"
    if err.retry_after_s is not None:
        headers["Retry-After"] = str(math.ceil(err.retry_after_s))
    return JSONResponse(err.body(), err.status, headers or None)
