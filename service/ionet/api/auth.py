"""Tokens bound to one device and a set of scopes (JWT, HS256, signed with IONET_AUTH_SECRET).

Every /v1 endpoint makes the one check `authorize(conn, scope, device_id)`: the browser
Origin (IONET_ALLOWED_ORIGINS), then, when a secret is set, the token's signature, expiry,
scope and device. HTTP routes take it as a dependency, `dependencies=[Depends(require(
Scope.REST))]`, which reads the device from a `device_id` or `id` path parameter, else the
`device_id` query. A WebSocket route accepts, then `if not await authorized(ws, Scope.WATCH,
device_id): return` (the client gets the error message, then close 1008). A route that
learns its device only from the body authorizes with `device_id=None` first, so that no
body is read for a client without a token, then calls `check_device(grant, device)`.
"""

from __future__ import annotations

import logging
import re
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from enum import StrEnum

import jwt
from starlette.requests import HTTPConnection
from starlette.websockets import WebSocket

from ionet.api.errors import ApiError, Code
from ionet.api.errors_ws import refuse
from ionet.api.settings import Settings

ALGORITHM = "HS256"
_TOKEN_IN_URL = re.compile(r"(token=)[^&\s\"']+")


class Scope(StrEnum):
    STREAM = "stream"  # /v1/stream and the other ways of feeding samples (HTTP ingest)
    WATCH = "watch"  # reading a device's poses: /v1/watch (and GET /v1/devices/{id}/poses)
    REST = "rest"  # HTTP endpoints


# What an endpoint accepts: one scope, any of several, or None (any valid token).
Scopes = Scope | frozenset[Scope] | None


@dataclass(frozen=True)
class Grant:
    """What a valid token allows; None from `authorize` when authentication is off."""

    device: str
    scopes: frozenset[str]
    expires: float


def issue(secret: str, device: str, ttl_s: float, scopes: Iterable[Scope | str]) -> str:
    """A token for `device` with `scopes`, valid for `ttl_s` seconds from now."""
    names = sorted({Scope(s).value for s in scopes})
    now = int(time.time())
    claims = {"sub": device, "scope": " ".join(names), "iat": now, "exp": now + int(ttl_s)}
    return jwt.encode(claims, secret, algorithm=ALGORITHM)


def verify(secret: str, token: str, scope: Scopes, device: str | None) -> Grant:
    """The token's grant if it is valid for `scope` (one of them if several; None: any) on
    `device` (None: any)."""
    try:
        claims = jwt.decode(
            token, secret, algorithms=[ALGORITHM], options={"require": ["exp", "sub", "scope"]}
        )
    except jwt.ExpiredSignatureError:
        raise ApiError(Code.TOKEN_EXPIRED, "the token has expired; get a new one") from None
    except jwt.InvalidTokenError as err:
        raise ApiError(Code.BAD_TOKEN, f"invalid token: {err}") from None
    if not isinstance(claims["sub"], str) or not isinstance(claims["scope"], str):
        raise ApiError(Code.BAD_TOKEN, "invalid token: sub and scope must be strings")
    grant = Grant(claims["sub"], frozenset(claims["scope"].split()), float(claims["exp"]))
    wanted = frozenset({scope}) if isinstance(scope, Scope) else scope
    if wanted is not None and not wanted & grant.scopes:
        have = ",".join(sorted(grant.scopes)) or "none"
        need = " or ".join(sorted(wanted))
        raise ApiError(Code.WRONG_SCOPE, f"the token's scopes ({have}) do not include {need}")
    if device is not None:
        check_device(grant, device)
    return grant


def check_device(grant: Grant | None, device: str) -> None:
    """Refuse `grant` (None: authentication is off) for any device but its own."""
    if grant is not None and device != grant.device:
        raise ApiError(Code.WRONG_DEVICE, "the token is for another device")


def token_of(conn: HTTPConnection, in_query: bool) -> str | None:
    """`Authorization: Bearer T`, or with `in_query` also `?token=T`: on a WebSocket (browsers
    cannot set headers there) and on HTTP ingest (Sensor Logger's push sets none). Elsewhere
    a query token is not taken: it would be in access logs (RedactTokens scrubs ours)."""
    header = conn.headers.get("authorization", "")
    scheme, _, value = header.partition(" ")
    if scheme.lower() == "bearer" and value.strip():
        return value.strip()
    if in_query:
        return conn.query_params.get("token") or None
    return None


def check_origin(conn: HTTPConnection, allowed: frozenset[str]) -> None:
    """Refuse a browser whose page is neither listed nor served by this host."""
    origin = conn.headers.get("origin")
    if not allowed or origin is None:  # unchecked, or not a browser
        return
    origin = origin.rstrip("/")
    scheme = {"ws": "http", "wss": "https"}.get(conn.url.scheme, conn.url.scheme)
    own = f"{scheme}://{conn.headers.get('host', '')}"
    if origin != own and origin not in allowed and "*" not in allowed:
        raise ApiError(Code.BAD_ORIGIN, f"origin {origin!r} is not allowed")


def authorize(
    conn: HTTPConnection, scope: Scopes, device_id: str | None, query_token: bool | None = None
) -> Grant | None:
    """The check every /v1 endpoint makes; raises ApiError with the code to answer.
    `query_token`: whether `?token=` counts (default: on WebSockets only)."""
    settings: Settings = conn.app.state.service.settings
    check_origin(conn, settings.origins)
    if settings.auth_secret is None:
        return None
    in_query = conn.scope["type"] == "websocket" if query_token is None else query_token
    token = token_of(conn, in_query)
    if token is None:
        how = "?token= or Authorization: Bearer" if in_query else "Authorization: Bearer"
        raise ApiError(Code.NO_TOKEN, f"a token is required ({how}); see `ionet token`")
    return verify(settings.auth_secret.get_secret_value(), token, scope, device_id)


def require(scope: Scopes) -> Callable[[HTTPConnection], Grant | None]:
    """A FastAPI dependency for HTTP routes: `authorize` for `scope` on the request's device,
    if it names one; a refusal is answered 401/403 with {code, message}."""

    def dependency(conn: HTTPConnection) -> Grant | None:
        params = conn.path_params
        device = params.get("device_id") or params.get("id") or conn.query_params.get("device_id")
        return authorize(conn, scope, device)

    return dependency


async def authorized(ws: WebSocket, scope: Scopes, device_id: str | None) -> bool:
    """On an accepted WebSocket: whether `authorize` passes; if not, the client has been
    sent the error and the socket closed."""
    try:
        authorize(ws, scope, device_id)
        return True
    except ApiError as err:
        await refuse(ws, ws.app.state.service.metrics, err)
        return False


class RedactTokens(logging.Filter):
    """Log records with `?token=` values replaced: uvicorn logs each WebSocket's URL (and the
    access log each request's)."""

    def filter(self, record: logging.LogRecord) -> bool:
        if isinstance(record.msg, str):
            record.msg = _TOKEN_IN_URL.sub(r"\1REDACTED", record.msg)
        if isinstance(record.args, tuple):  # formatters may need the args, so keep them
            record.args = tuple(
                _TOKEN_IN_URL.sub(r"\1REDACTED", a) if isinstance(a, str) else a
                for a in record.args
            )
        return True
