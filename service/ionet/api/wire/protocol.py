"""Parsing of client messages (docs/protocol.md); no I/O, no session state.

Binary frames have the layout of `ionet.api.wire.layout`.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from ionet.api.errors import ApiError, Code
from ionet.api.wire.layout import HEADER, RECORD, SEQ_MOD
from ionet.core.filter import Fix
from ionet.core.geodetic import GeoFix

DEVICE_ID = re.compile(r"[A-Za-z0-9_.-]{1,64}")
DEVICE_ID_RULE = "1-64 characters of [A-Za-z0-9_.-]"


def device_id_error(value: str, given_as: str = "device_id") -> ApiError | None:
    """The refusal of a device id that breaks the rule (None where it keeps it)."""
    if DEVICE_ID.fullmatch(value):
        return None
    return ApiError(Code.BAD_DEVICE_ID, f"{given_as} must be {DEVICE_ID_RULE}, got {value[:80]!r}")


# Far beyond any phone (±16 g, ±35 rad/s) yet small enough that no window or pose overflows:
# rows outside are dropped (`out_of_range`) rather than turned into non-finite poses.
T_MAX, ACC_MAX, GYRO_MAX = 1e10, 1e3, 1e2
POSITION_MAX, PSI_MAX = 1e7, 1e3  # m (any local frame on Earth), rad
# A message nests 3 deep; numbers have at most 17 significant digits, written out in <= 40.
MAX_DEPTH, MAX_NUMBER_CHARS = 8, 40


class FrameError(ApiError):
    """A rejected message; `seq` and `rows` are known when the frame got that far."""

    def __init__(self, code: Code, message: str, seq: int | None = None, rows: int = 0) -> None:
        super().__init__(code, message)
        self.seq = seq
        self.rows = rows


class Initial(BaseModel):
    """Starting pose: metres and radians (psi counter-clockwise from +x), within POSITION_MAX
    and PSI_MAX: a pose beyond them would lose the centimetres to float rounding."""

    model_config = ConfigDict(strict=True, allow_inf_nan=False)

    x: float = Field(default=0.0, ge=-POSITION_MAX, le=POSITION_MAX)
    y: float = Field(default=0.0, ge=-POSITION_MAX, le=POSITION_MAX)
    psi: float = Field(default=0.0, ge=-PSI_MAX, le=PSI_MAX)

    def as_tuple(self) -> tuple[float, float, float]:
        return (self.x, self.y, self.psi)


class FixIn(BaseModel):
    """A position fix at device time `t` with its 1-sigma radius: metres east `x` and north `y`
    of the app's world frame, or `lat`, `lon` (degrees, WGS84; the world frame is then east,
    north of the first such fix), exactly one of the two pairs; optionally a heading (rad CCW
    from east) and its sigma (docs/protocol.md, "Fixes")."""

    model_config = ConfigDict(strict=True, allow_inf_nan=False)

    t: float = Field(ge=-1e10, le=1e10, description="device time [s], the samples' clock")
    x: float | None = Field(
        None, ge=-POSITION_MAX, le=POSITION_MAX, description="metres east of the origin"
    )
    y: float | None = Field(
        None, ge=-POSITION_MAX, le=POSITION_MAX, description="metres north of the origin"
    )
    lat: float | None = Field(None, ge=-90.0, le=90.0, description="degrees north (WGS84)")
    lon: float | None = Field(None, ge=-180.0, le=180.0, description="degrees east (WGS84)")
    sigma_m: float = Field(gt=0.0, le=1e4, description="1-sigma radius of the fix [m]")
    heading: float | None = Field(None, ge=-PSI_MAX, le=PSI_MAX, description="rad CCW from east")
    sigma_heading: float | None = Field(None, gt=0.0, le=10.0, description="1-sigma [rad]")

    @model_validator(mode="after")
    def _one_pair(self) -> FixIn:
        metric = (self.x is not None, self.y is not None)
        geodetic = (self.lat is not None, self.lon is not None)
        if {metric, geodetic} != {(True, True), (False, False)}:
            raise ValueError("give x and y (metres) or lat and lon (degrees): exactly one pair")
        return self

    def as_fix(self) -> Fix | GeoFix:
        if self.lat is not None and self.lon is not None:
            return GeoFix(
                self.t, self.lat, self.lon, self.sigma_m, self.heading, self.sigma_heading
            )
        assert self.x is not None and self.y is not None  # one pair: _one_pair
        return Fix(self.t, self.x, self.y, self.sigma_m, self.heading, self.sigma_heading)


class FixMessage(FixIn):
    type: Literal["fix"]


class Hello(BaseModel):
    model_config = ConfigDict(strict=True)

    type: Literal["hello"]
    attachment: str = "auto"
    initial: Initial = Field(default_factory=Initial)
    # Carry on from this device's last checkpoint (docs/protocol.md, "Resume").
    resume: bool = False


class SetAttachment(BaseModel):
    model_config = ConfigDict(strict=True)

    type: Literal["attachment"]
    value: str


class End(BaseModel):
    type: Literal["end"]


class NewSegment(BaseModel):
    """The next sample starts a new segment whatever its time (after a clock jump)."""

    type: Literal["new_segment"]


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


Message = Hello | SetAttachment | End | NewSegment | FixMessage | Imu
_MODELS: dict[str, type[BaseModel]] = {
    "hello": Hello,
    "attachment": SetAttachment,
    "end": End,
    "new_segment": NewSegment,
    "fix": FixMessage,
    "imu": _ImuJson,
}


def out_of_range(t: np.ndarray, x: np.ndarray) -> np.ndarray | None:
    """Rows [N] holding a finite value beyond T_MAX, ACC_MAX or GYRO_MAX, or None where no row
    does. NaN and ±inf are not such values: the tracker drops and counts those rows as
    `non_finite`."""
    at, a = np.abs(t), np.abs(x)
    # The usual frame, in few numpy calls (each is most of a 10-row frame's cost): every value
    # within its limit. NaN compares False, so a frame holding one takes the full test.
    if (at <= T_MAX).all() and (a <= _LIMITS).all():
        return None
    # NaN compares False without a warning; inf is excluded by name.
    bad = ((at > T_MAX) & (at != np.inf)) | ((a > _LIMITS) & (a != np.inf)).any(axis=1)
    return bad if bad.any() else None


_LIMITS = np.array([ACC_MAX] * 3 + [GYRO_MAX] * 3)


def range_text() -> str:
    return f"|t| <= {T_MAX:g} s, |a| <= {ACC_MAX:g} m/s^2, |g| <= {GYRO_MAX:g} rad/s"


def _number(text: str) -> float | int:
    if len(text) > MAX_NUMBER_CHARS:
        raise ValueError(f"a number of {len(text)} characters; at most {MAX_NUMBER_CHARS}")
    return float(text) if any(c in text for c in ".eE") else int(text)


def _depth(doc: object) -> int:
    if isinstance(doc, dict):
        return 1 + max(map(_depth, doc.values()), default=0)
    if isinstance(doc, list):
        return 1 + max(map(_depth, doc), default=0)
    return 0


def load_json(text: str | bytes) -> object:
    """JSON with numbers and nesting bounded; raises FrameError(bad_json) otherwise."""
    try:
        doc = json.loads(text, parse_int=_number, parse_float=_number)
    except json.JSONDecodeError as err:
        raise FrameError(Code.BAD_JSON, f"invalid JSON: {err}") from None
    except (ValueError, RecursionError) as err:  # a huge number, or nesting past the stack
        raise FrameError(Code.BAD_JSON, f"invalid JSON: {err or 'nested too deep'}") from None
    except UnicodeDecodeError:
        raise FrameError(Code.BAD_JSON, "invalid JSON: not UTF-8") from None
    if _depth(doc) > MAX_DEPTH:
        raise FrameError(Code.BAD_JSON, f"invalid JSON: nested deeper than {MAX_DEPTH}")
    return doc


def _first_error(err: ValidationError) -> str:
    e = err.errors()[0]
    where = ".".join(str(p) for p in e["loc"]) or "message"
    return f"{where}: {e['msg']}"


def parse_text(text: str) -> Message:
    """One JSON text frame; raises FrameError with the code to report."""
    doc = load_json(text)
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
        code = {Hello: Code.BAD_HELLO, FixMessage: Code.BAD_FIX}.get(model, Code.BAD_FRAME)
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
    # Only the records the payload holds count as received, whatever `count` claims.
    held = min(count, (len(data) - HEADER.itemsize) // RECORD.itemsize)
    if flags != 0:
        raise FrameError(Code.BAD_FRAME, f"binary flags must be 0, got {flags}", seq, held)
    expected = HEADER.itemsize + count * RECORD.itemsize
    if len(data) != expected:
        raise FrameError(
            Code.BAD_FRAME,
            f"binary frame of {len(data)} bytes; a header saying {count} records needs {expected}",
            seq,
            held,
        )
    rec = np.frombuffer(data, RECORD, count=count, offset=HEADER.itemsize)
    return Imu(seq, rec["t"].astype(np.float64), rec["imu"].astype(np.float64))
