"""Stable error codes shared by the WebSocket and REST APIs (see docs/protocol.md)."""

from __future__ import annotations

from enum import StrEnum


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
    # End a stream (close code in docs/protocol.md).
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
    # Authentication (WebSocket: close 1008; REST: 401 for the first three, else 403).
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


class ApiError(Exception):
    """An error with its stable code; `message` is for people and may change. A refusal that
    passes with time carries `retry_after_s`, the wait to suggest to the client."""

    def __init__(self, code: Code, message: str, retry_after_s: float | None = None) -> None:
        super().__init__(message)
        self.code = code
        self.message = message
        self.retry_after_s = retry_after_s

    def body(self) -> dict[str, object]:
        """The JSON error object of both transports (`type` added on a stream)."""
        out: dict[str, object] = {"code": self.code, "message": self.message}
        if self.retry_after_s is not None:
            out["retry_after_s"] = self.retry_after_s
        return out
