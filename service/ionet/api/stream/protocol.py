"""Parsing of client messages (docs/protocol.md); no I/O, no session state.

Binary frames: little-endian header `uint32 seq, uint16 count, uint16 flags=0`, then `count`
records of `float64 t` and 6 x `float32` (ax, ay, az, gx, gy, gz), 32 bytes each.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from ionet.api.errors import ApiError, Code

DEVICE_ID = re.compile(r"[A-Za-z0-9_.-]{1,64}")
HEADER = np.dtype([("seq", "<u4"), ("count", "<u2"), ("flags", "<u2")])
RECORD = np.dtype([("t", "<f8"), ("imu", "<f4", (6,))])
SEQ_MOD = 1 << 32


class FrameError(ApiError):
    """A rejected message; `seq` and `rows` are known when the frame got that far."""

    def __init__(self, code: Code, message: str, seq: int | None = None, rows: int = 0) -> None:
        super().__init__(code, message)
        self.seq = seq
        self.rows = rows


class Initial(BaseModel):
    """Starting pose: metres and radians (psi counter-clockwise from +x)."""

    model_config = ConfigDict(strict=True, allow_inf_nan=False)

    x: float = 0.0
    y: float = 0.0
    psi: float = 0.0

    def as_tuple(self) -> tuple[float, float, float]:
        return (self.x, self.y, self.psi)


class Hello(BaseModel):
    model_config = ConfigDict(strict=True)

    type: Literal["hello"]
    attachment: str = "auto"
    initial: Initial = Field(default_factory=Initial)


class SetAttachment(BaseModel):
    model_config = ConfigDict(strict=True)

    type: Literal["attachment"]
    value: str


class End(BaseModel):
    type: Literal["end"]


class _ImuJson(BaseModel):
    model_config = ConfigDict(strict=True)

    type: Literal["imu"]
    seq: int = Field(ge=0, lt=SEQ_MOD)
    samples: list[list[float]]


@dataclass
class Imu:
    """Samples of one frame: device times t [N] s and values x [N, 6] (acc m/s^2, gyro rad/s)."""

    seq: int
    t: np.ndarray
    x: np.ndarray


Message = Hello | SetAttachment | End | Imu
_MODELS: dict[str, type[BaseModel]] = {
    "hello": Hello, "attachment": SetAttachment, "end": End, "imu": _ImuJson,
}  # fmt: skip


def _first_error(err: ValidationError) -> str:
    e = err.errors()[0]
    where = ".".join(str(p) for p in e["loc"]) or "message"
    return f"{where}: {e['msg']}"


def parse_text(text: str) -> Message:
    """One JSON text frame; raises FrameError with the code to report."""
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as err:
        raise FrameError(Code.BAD_JSON, f"invalid JSON: {err}") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("type"), str):
        raise FrameError(Code.BAD_FRAME, 'a message is a JSON object with a string "type"')
    model = _MODELS.get(doc["type"])
    if model is None:
        raise FrameError(
            Code.UNKNOWN_TYPE, f"unknown message type {doc['type']!r}; one of {sorted(_MODELS)}"
        )
    seq = doc.get("seq")
    if type(seq) is not int or not 0 <= seq < SEQ_MOD:  # bool is an int subclass: excluded
        seq = None
    rows = len(doc["samples"]) if isinstance(doc.get("samples"), list) else 0
    try:
        msg = model.model_validate(doc)
    except ValidationError as err:
        code = Code.BAD_HELLO if model is Hello else Code.BAD_FRAME
        raise FrameError(code, _first_error(err), seq, rows) from None
    if not isinstance(msg, _ImuJson):
        return msg  # type: ignore[return-value]
    if any(len(row) != 7 for row in msg.samples):
        raise FrameError(Code.BAD_FRAME, "samples must be rows [t,ax,ay,az,gx,gy,gz]", seq, rows)
    arr = np.array(msg.samples, dtype=np.float64).reshape(-1, 7)
    return Imu(msg.seq, arr[:, 0], arr[:, 1:])


def parse_binary(data: bytes) -> Imu:
    """One binary samples frame; raises FrameError (bad_frame) on a bad header or length."""
    if len(data) < HEADER.itemsize:
        raise FrameError(Code.BAD_FRAME, f"binary frame of {len(data)} bytes has no 8-byte header")
    head = np.frombuffer(data, HEADER, count=1)[0]
    seq, count, flags = int(head["seq"]), int(head["count"]), int(head["flags"])
    if flags != 0:
        raise FrameError(Code.BAD_FRAME, f"binary flags must be 0, got {flags}", seq, count)
    expected = HEADER.itemsize + count * RECORD.itemsize
    if len(data) != expected:
        raise FrameError(
            Code.BAD_FRAME,
            f"binary frame of {len(data)} bytes; a header saying {count} records needs {expected}",
            seq, count,
        )  # fmt: skip
    rec = np.frombuffer(data, RECORD, count=count, offset=HEADER.itemsize)
    return Imu(seq, rec["t"].astype(np.float64), rec["imu"].astype(np.float64))
