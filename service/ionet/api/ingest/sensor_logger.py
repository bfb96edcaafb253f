"""Sensor Logger's HTTP push body -> wire rows [t, ax, ay, az, gx, gy, gz].

A push is `{"messageId", "sessionId", "deviceId", "payload": [{"name", "time", "values":
{"x", "y", "z"}}, ...]}` with `time` in ns since the epoch (an int or a string). Used
sensors: `totalacceleration` (with gravity), else `accelerometer` (without gravity) plus
`gravity`; `gyroscope` in rad/s; `location` entries become geodetic fixes (`ingest.location`).
Other sensors in the payload are ignored. Rows are at the acceleration's times; the gyroscope
(and gravity) are interpolated to them within the push, held at its edges.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from ionet.api.errors import ApiError, Code
from ionet.api.ingest.convention import Convention, detect
from ionet.api.ingest.location import LOCATION, Located, located
from ionet.api.jobs.process import Refusal

USED = ("accelerometer", "totalacceleration", "gravity", "gyroscope")


class _Entry(BaseModel):
    name: str
    time: int | str | None = None
    values: dict[str, object] = Field(default_factory=dict)


class Push(BaseModel):
    model_config = ConfigDict(populate_by_name=True)

    message_id: int | str | None = Field(None, alias="messageId")
    session_id: str | int | None = Field(None, alias="sessionId")
    device_id: str | None = Field(None, alias="deviceId")
    payload: list[_Entry] = Field(default_factory=list)

    @property
    def is_test(self) -> bool:
        """The app's "test" button: an empty payload, or entries named `test`."""
        return all(e.name == "test" for e in self.payload)


class PushError(ApiError):
    """A push whose sensor entries cannot be used; `rows` of them are dropped."""

    def __init__(self, message: str, rows: int) -> None:
        super().__init__(Code.BAD_SAMPLES, message)
        self.rows = rows


def parse(body: bytes) -> Push:
    try:
        return Push.model_validate_json(body)
    except ValidationError as err:
        e = err.errors()[0]
        code = Code.BAD_JSON if e["type"] == "json_invalid" else Code.BAD_SAMPLES
        where = ".".join(str(p) for p in e["loc"]) or "body"
        raise ApiError(code, f"{where}: {e['msg']}") from None


NS_LIMIT = 1 << 63  # times are int64 nanoseconds


@dataclass
class Series:
    ns: np.ndarray  # int64, sorted
    xyz: np.ndarray  # [N, 3]


def _series(push: Push) -> dict[str, Series]:
    found: dict[str, tuple[list[int], list[list[float]]]] = {}
    entries = [e for e in push.payload if e.name in USED]
    for i, e in enumerate(entries):
        try:
            ns = int(e.time)  # type: ignore[arg-type]
            xyz = [float(e.values[k]) for k in ("x", "y", "z")]  # type: ignore[arg-type]
            if not -NS_LIMIT < ns < NS_LIMIT:
                raise ValueError("beyond int64 nanoseconds")
        except (KeyError, TypeError, ValueError):
            raise PushError(
                f"payload entry {i} ({e.name}) needs an integer time in ns and numbers x, y, z",
                len(entries),
            ) from None
        if not np.isfinite(xyz).all():
            raise PushError(f"payload entry {i} ({e.name}) holds a non-finite value", len(entries))
        ts, vs = found.setdefault(e.name, ([], []))
        ts.append(ns)
        vs.append(xyz)
    out = {}
    for name, (ts, vs) in found.items():
        ns_arr = np.array(ts, dtype=np.int64)
        order = np.argsort(ns_arr, kind="stable")
        out[name] = Series(ns_arr[order], np.array(vs, dtype=np.float64)[order])
    return out


def _at(series: Series, ns: np.ndarray) -> np.ndarray:
    """`series` linearly interpolated at times `ns` (exact where they coincide), held at edges."""
    origin = ns[0]
    x = (ns - origin).astype(np.float64)
    xp = (series.ns - origin).astype(np.float64)
    return np.column_stack([np.interp(x, xp, series.xyz[:, k]) for k in range(3)])


@dataclass
class Converted:
    rows: np.ndarray  # [N, 7] wire rows, by time
    convention: Convention | None
    ignored: int  # entries of sensors the service does not use
    located: Located  # the location entries' fixes, and those skipped


def merge(
    series: dict[str, Series], convention: Convention | None, frame: str | None
) -> tuple[np.ndarray, Convention | None]:
    """Wire rows from the sensors' series, and the convention (detected if not given, from
    the first second of gravity or acceleration)."""
    used = sum(len(s.ns) for s in series.values())
    gyro = series.get("gyroscope")
    total = series.get("totalacceleration")
    acc, gravity = series.get("accelerometer"), series.get("gravity")
    if gyro is None and total is None and acc is None:
        if used:  # gravity alone: not enough for a pose
            raise PushError("gravity without accelerometer and gyroscope", used)
        return np.zeros((0, 7)), convention
    if gyro is None:
        raise PushError("no gyroscope: enable it in Sensor Logger", used)
    if total is None and acc is None:
        raise PushError("no accelerometer: enable Accelerometer and Gravity in Sensor Logger", used)
    if total is not None:
        ns, f = total.ns, total.xyz
    elif acc is not None and gravity is not None:
        ns, f = acc.ns, acc.xyz + _at(gravity, acc.ns)
    else:
        raise PushError(
            "accelerometer without gravity: enable Gravity (or Total Acceleration) too", used
        )
    if convention is None:
        ref_ns, ref = (gravity.ns, gravity.xyz) if gravity is not None else (ns, f)
        try:
            convention = detect(ref[ref_ns < ref_ns[0] + 10**9].mean(axis=0), frame)
        except ApiError as err:
            raise PushError(err.message, used) from None
    return np.column_stack([ns / 1e9, f * convention.factor, _at(gyro, ns)]), convention


@dataclass
class Pushed:
    """A push read: its identifiers and its sensors' series, all that `convert` needs."""

    message_id: int | str | None
    session_id: str | int | None
    device_id: str | None
    is_test: bool
    ignored: int  # entries of sensors the service does not use
    series: dict[str, Series]
    unusable: tuple[str, int] | None  # why its entries cannot be used, and how many
    located: Located


def read(body: bytes) -> Pushed:
    """A push body read (ApiError for one that is not a push). Entries that cannot be used
    are noted, not raised: the device and dedupe checks come first."""
    push = parse(body)
    try:
        series, unusable = _series(push), None
    except PushError as err:
        series, unusable = {}, (err.message, err.rows)
    ignored = sum(e.name not in (*USED, LOCATION) for e in push.payload)
    fixes = located((e.time, e.values) for e in push.payload if e.name == LOCATION)
    return Pushed(
        push.message_id,
        push.session_id,
        push.device_id,
        push.is_test,
        ignored,
        series,
        unusable,
        fixes,
    )


def read_apart(body: bytes) -> Pushed | Refusal:
    """`read` in a REST worker process (a big push would hold the event loop): a refusal
    comes back as data."""
    try:
        return read(body)
    except ApiError as err:
        return Refusal(err.code, err.message)


def convert(pushed: Pushed, convention: Convention | None, frame: str | None) -> Converted:
    """Wire rows of a push; `convention` is the session's, detected here from its first push."""
    if pushed.unusable is not None:
        raise PushError(*pushed.unusable)
    rows, convention = merge(pushed.series, convention, frame)
    return Converted(rows, convention, pushed.ignored, pushed.located)
