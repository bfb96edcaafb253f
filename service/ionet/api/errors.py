"""Stable error codes shared by the WebSocket and REST APIs, and the one table of how each is
answered: its HTTP status and the WebSocket close code of a connection it ends (see
docs/protocol.md, "Every error code"). No call site picks a status or a close code itself.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

from starlette import status as s


class Code(StrEnum):
    # Recoverable on a stream: reported, counted, the session goes on.
    BAD_JSON = "bad_json"
    BAD_FRAME = "bad_frame"
    UNKNOWN_TYPE = "unknown_type"
    BAD_ATTACHMENT = "bad_attachment"
    NON_FINITE = "non_finite"
    TIME_BACKWARDS = "time_backwards"
    DUPLICATE_TIME = "duplicate_time"
    SEQ_GAP = "seq_gap"
    SPARSE_GAP = "sparse_gap"
    OUT_OF_RANGE = "out_of_range"
    BAD_FIX = "bad_fix"
    FIX_REJECTED = "fix_rejected"
    # End a stream.
    BAD_DEVICE_ID = "bad_device_id"
    BAD_HELLO = "bad_hello"
    HELLO_AFTER_START = "hello_after_start"
    FRAME_TOO_BIG = "frame_too_big"
    REPLACED = "replaced"
    OVERLOADED = "overloaded"
    NOT_READY = "not_ready"
    INTERNAL = "internal"
    IDLE_TIMEOUT = "idle_timeout"
    TOO_MANY_SESSIONS = "too_many_sessions"
    DRAINING = "draining"
    # Authentication.
    NO_TOKEN = "no_token"
    BAD_TOKEN = "bad_token"
    TOKEN_EXPIRED = "token_expired"
    WRONG_DEVICE = "wrong_device"
    WRONG_SCOPE = "wrong_scope"
    BAD_ORIGIN = "bad_origin"
    # REST only.
    BAD_SAMPLES = "bad_samples"
    BAD_INITIAL = "bad_initial"
    TOO_LARGE = "too_large"
    UNSUPPORTED_MEDIA_TYPE = "unsupported_media_type"
    # HTTP ingest and device poses.
    BAD_PARAMETER = "bad_parameter"
    UNKNOWN_DEVICE = "unknown_device"
    NOT_FOUND = "not_found"
    METHOD_NOT_ALLOWED = "method_not_allowed"
    BAD_REQUEST = "bad_request"


@dataclass(frozen=True)
class ErrorRow:
    """How a code is answered: `status` on HTTP, `close` on a WebSocket it ends (a code that
    a stream survives, such as bad_json, has the close code of a socket that cannot go on)."""

    status: int
    close: int


_BAD_INPUT = ErrorRow(s.HTTP_400_BAD_REQUEST, s.WS_1008_POLICY_VIOLATION)
_BAD_VALUE = ErrorRow(s.HTTP_422_UNPROCESSABLE_CONTENT, s.WS_1008_POLICY_VIOLATION)
_UNAUTHENTICATED = ErrorRow(s.HTTP_401_UNAUTHORIZED, s.WS_1008_POLICY_VIOLATION)
_FORBIDDEN = ErrorRow(s.HTTP_403_FORBIDDEN, s.WS_1008_POLICY_VIOLATION)
# Refusals that pass with time: "try again later" on both transports.
_LATER = ErrorRow(s.HTTP_503_SERVICE_UNAVAILABLE, s.WS_1013_TRY_AGAIN_LATER)

TABLE: dict[Code, ErrorRow] = {
    Code.BAD_JSON: _BAD_INPUT,
    Code.BAD_FRAME: _BAD_INPUT,
    Code.UNKNOWN_TYPE: _BAD_INPUT,
    Code.BAD_ATTACHMENT: _BAD_VALUE,
    Code.NON_FINITE: _BAD_INPUT,
    Code.TIME_BACKWARDS: _BAD_INPUT,
    Code.DUPLICATE_TIME: _BAD_INPUT,
    Code.SEQ_GAP: _BAD_INPUT,
    Code.SPARSE_GAP: _BAD_INPUT,
    Code.OUT_OF_RANGE: _BAD_INPUT,
    Code.BAD_FIX: _BAD_VALUE,
    Code.FIX_REJECTED: _BAD_VALUE,
    Code.BAD_DEVICE_ID: _BAD_INPUT,
    # 1003 and 1009 name these more precisely than 1008, and clients treat them as fatal.
    Code.BAD_HELLO: ErrorRow(s.HTTP_422_UNPROCESSABLE_CONTENT, s.WS_1003_UNSUPPORTED_DATA),
    Code.HELLO_AFTER_START: _BAD_INPUT,
    Code.FRAME_TOO_BIG: ErrorRow(s.HTTP_413_CONTENT_TOO_LARGE, s.WS_1009_MESSAGE_TOO_BIG),
    Code.REPLACED: ErrorRow(s.HTTP_409_CONFLICT, s.WS_1008_POLICY_VIOLATION),
    Code.OVERLOADED: _LATER,
    Code.NOT_READY: _LATER,
    Code.INTERNAL: ErrorRow(s.HTTP_500_INTERNAL_SERVER_ERROR, s.WS_1011_INTERNAL_ERROR),
    Code.IDLE_TIMEOUT: ErrorRow(s.HTTP_408_REQUEST_TIMEOUT, s.WS_1008_POLICY_VIOLATION),
    Code.TOO_MANY_SESSIONS: ErrorRow(s.HTTP_429_TOO_MANY_REQUESTS, s.WS_1013_TRY_AGAIN_LATER),
    Code.DRAINING: ErrorRow(s.HTTP_503_SERVICE_UNAVAILABLE, s.WS_1012_SERVICE_RESTART),
    Code.NO_TOKEN: _UNAUTHENTICATED,
    Code.BAD_TOKEN: _UNAUTHENTICATED,
    Code.TOKEN_EXPIRED: _UNAUTHENTICATED,
    Code.WRONG_DEVICE: _FORBIDDEN,
    Code.WRONG_SCOPE: _FORBIDDEN,
    Code.BAD_ORIGIN: _FORBIDDEN,
    Code.BAD_SAMPLES: _BAD_INPUT,
    Code.BAD_INITIAL: _BAD_VALUE,
    Code.TOO_LARGE: ErrorRow(s.HTTP_413_CONTENT_TOO_LARGE, s.WS_1009_MESSAGE_TOO_BIG),
    Code.UNSUPPORTED_MEDIA_TYPE: ErrorRow(
        s.HTTP_415_UNSUPPORTED_MEDIA_TYPE, s.WS_1003_UNSUPPORTED_DATA
    ),
    Code.BAD_PARAMETER: _BAD_INPUT,
    Code.UNKNOWN_DEVICE: ErrorRow(s.HTTP_404_NOT_FOUND, s.WS_1008_POLICY_VIOLATION),
    Code.NOT_FOUND: ErrorRow(s.HTTP_404_NOT_FOUND, s.WS_1008_POLICY_VIOLATION),
    Code.METHOD_NOT_ALLOWED: ErrorRow(s.HTTP_405_METHOD_NOT_ALLOWED, s.WS_1008_POLICY_VIOLATION),
    Code.BAD_REQUEST: _BAD_VALUE,
}


class ApiError(Exception):
    """An error with its stable code; `message` is for people and may change. A refusal that
    passes with time carries `retry_after_s`, the wait to suggest to the client."""

    def __init__(self, code: Code, message: str, retry_after_s: float | None = None) -> None:
        super().__init__(message)
        self.code = code
        self.message = message
        self.retry_after_s = retry_after_s

    @property
    def status(self) -> int:
        """The HTTP status that answers it."""
        return TABLE[self.code].status

    @property
    def close_code(self) -> int:
        """The WebSocket close code of a connection it ends."""
        return TABLE[self.code].close

    @property
    def close_reason(self) -> str:
        """The message cut to fit a close frame (123 bytes); the error frame has all of it."""
        return self.message.encode()[:120].decode(errors="ignore")

    def body(self) -> dict[str, object]:
        """The JSON error object of both transports (`type` added on a stream)."""
        out: dict[str, object] = {"code": self.code, "message": self.message}
        if self.retry_after_s is not None:
            out["retry_after_s"] = self.retry_after_s
        return out


def draining() -> ApiError:
    """What a stream is told while this server stops: at its hello, and as its last frame."""
    return ApiError(Code.DRAINING, "the server is restarting: reconnect and resume")
