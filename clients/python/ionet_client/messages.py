"""What the server sends (docs/protocol.md), as typed dicts: `msg["type"]` tells them apart."""

from __future__ import annotations

import json
from typing import Literal, NotRequired, TypedDict, cast


class ModelInfo(TypedDict):
    attachment: str
    model: str


class Ready(TypedDict):
    type: Literal["ready"]
    session: str
    models: list[ModelInfo]
    # Streams the server admits at once (beyond it a stream is refused with `overloaded`).
    capacity: NotRequired[int]
    # "down" while the server cannot save checkpoints (its Redis is slow or away): the stream
    # runs, but a reconnect may not resume it until it is "up" again.
    state_store: NotRequired[Literal["up", "down"]]
    # With `"resume": true` in the hello: whether a checkpoint was restored, and the device
    # time of the last sample it covers (resend the samples after it).
    resumed: NotRequired[bool]
    resume_t: NotRequired[float]


class Pose(TypedDict):
    """One pose: device time t [s], position x, y [m] and heading psi [rad] (counter-clockwise
    from +x, not wrapped), the attachment whose model computed it, and `moving`: False while
    the motion detector holds the phone still (the position does not move and the attachment
    keeps its value from before the stop). Servers from before the flag send none: `parse`
    and the REST clients set it True then. Servers with the pose filter add the position's
    covariance `cov` [cxx, cxy, cyy] (m^2), the heading's `sigma_heading` (rad; pi until fixes
    give it) and `frame`: "local" before the session's first fix, "world" from it on."""

    t: float
    x: float
    y: float
    psi: float
    attachment: str
    moving: bool
    cov: NotRequired[list[float]]
    sigma_heading: NotRequired[float]
    frame: NotRequired[Literal["local", "world"]]


class PoseMessage(Pose):
    type: Literal["pose"]


class Dropped(TypedDict):
    type: Literal["dropped"]
    poses: int
    total: int


class End(TypedDict):
    type: Literal["end"]
    poses: int
    dropped_poses: int
    counters: dict[str, int]


class _ErrorBase(TypedDict):
    type: Literal["error"]
    code: str
    message: str


class Error(_ErrorBase, total=False):
    seq: int
    retry_after_s: float  # on `overloaded` and `not_ready`: wait this long before retrying


class FrameAnchor(TypedDict):
    """Once the session's first geodetic fix (lat, lon) arrives, and after a resumed `ready`:
    the world frame's origin; poses are metres east (x) and north (y) of it."""

    type: Literal["frame_anchor"]
    lat: float
    lon: float


ServerMessage = Ready | PoseMessage | Dropped | End | Error | FrameAnchor


class Watching(TypedDict):
    """The first message of `/v1/watch`: the device's current session, None before its first."""

    type: Literal["watching"]
    device_id: str
    session: str | None


class SessionStarted(TypedDict):
    """On `/v1/watch`: the device opened another session; its poses follow."""

    type: Literal["session"]
    session: str


WatchMessage = Watching | PoseMessage | SessionStarted | Dropped | Error


class Segment(TypedDict):
    t0: float
    t1: float
    attachment: str


class TrajectoryModel(TypedDict):
    precision: str
    models: list[ModelInfo]


class Anchor(TypedDict):
    lat: float
    lon: float


class Trajectory(TypedDict):
    """The answer of `POST /v1/trajectory`; `anchor` (None but with geodetic fixes) is the
    world frame's origin: poses are metres east, north of it. Older servers send none."""

    poses: list[Pose]
    segments: list[Segment]
    model: TrajectoryModel
    counters: dict[str, int]
    anchor: NotRequired[Anchor | None]


class DevicePoses(TypedDict):
    """The answer of `GET /v1/devices/{device_id}/poses`."""

    device_id: str
    session: str
    poses: list[Pose]
    evicted: int  # poses that fell off the device's hour of history
    next: NotRequired[float | None]  # where more follow: `since` for the next page


def parse(raw: str | bytes) -> ServerMessage:
    """One server frame. The server's JSON is trusted to match the protocol's shapes (but for
    `moving`, which an older server's poses lack)."""
    msg: ServerMessage = json.loads(raw)
    if msg["type"] == "pose":
        with_moving(msg)
    return msg


def parse_watch(raw: str | bytes) -> WatchMessage:
    """One frame of `/v1/watch`, read as `parse` reads a stream's."""
    return cast(WatchMessage, parse(raw))


def with_moving(pose: Pose) -> Pose:
    """`pose` (changed in place) with `moving` True where the server did not send it."""
    pose.setdefault("moving", True)
    return pose
