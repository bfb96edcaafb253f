"""The server's messages, each written here once (docs/protocol.md): what /v1/stream sends,
what the watch socket and GET /v1/devices/{id}/poses repeat, and the poses REST answers with.
The client's messages are in `protocol`."""

from __future__ import annotations

import functools
import json
from typing import Any

from ionet.api.errors import ApiError
from ionet.core.tracker import Pose


def pose_dict(pose: Pose) -> dict[str, object]:
    """A pose's fields as every answer writes them (REST, the pose log, checkpoints); `moving`
    a plain bool, whatever the tracker set it from, so that json.dumps takes it."""
    return {
        "t": pose.t,
        "x": pose.x,
        "y": pose.y,
        "psi": pose.psi,
        "attachment": pose.attachment,
        "moving": bool(pose.moving),
        "cov": list(pose.cov),
        "sigma_heading": pose.sigma_heading,
        "frame": pose.frame,
    }


def pose_text(pose: Pose) -> str:
    """The pose message; the same text as json.dumps of {"type": "pose", **pose_dict(pose)}
    (floats are repr'd alike, and poses are finite), at a fraction of the cost: it is written
    10 times a second per device."""
    return (
        f'{{"type": "pose", "t": {pose.t!r}, "x": {pose.x!r}, "y": {pose.y!r}, '
        f'"psi": {pose.psi!r}, "attachment": {_quoted(pose.attachment)}, '
        f'"moving": {"true" if pose.moving else "false"}, '
        f'"cov": [{pose.cov[0]!r}, {pose.cov[1]!r}, {pose.cov[2]!r}], '
        f'"sigma_heading": {pose.sigma_heading!r}, "frame": "{pose.frame}"}}'
    )


@functools.cache
def _quoted(name: str) -> str:
    return json.dumps(name)


def ready(session: str, info: dict[str, object]) -> dict[str, Any]:
    """A new stream's first message: its session and the service's models and settings."""
    return {"type": "ready", "session": session, **info, "resumed": False}


def resumed(session: str, info: dict[str, object], resume_t: float | None) -> dict[str, Any]:
    """`ready` of a stream carried on from a checkpoint covering samples up to `resume_t`."""
    return {"type": "ready", "session": session, **info, "resumed": True, "resume_t": resume_t}


def error(err: ApiError, **extra: object) -> dict[str, Any]:
    """An `error` message: the code and message of `err`, and the fields a case adds (the
    frame's `seq`, a drain's `resume_t`)."""
    return {"type": "error", **err.body(), **extra}


def error_text(err: ApiError) -> str:
    return json.dumps(error(err))


def dropped(poses: int, total: int) -> str:
    """Poses dropped from a slow reader's queue since the last such message, and in all."""
    return json.dumps({"type": "dropped", "poses": poses, "total": total})


def frame_anchor(anchor: tuple[float, float]) -> dict[str, object]:
    """The message giving a geodetic world frame's origin (docs/protocol.md, "Fixes")."""
    return {"type": "frame_anchor", "lat": anchor[0], "lon": anchor[1]}


def end(counters: dict[str, int], dropped_poses: int) -> dict[str, Any]:
    """The answer to the client's `end`, after its last pose."""
    return {
        "type": "end",
        "poses": counters.get("windows", 0),
        "dropped_poses": dropped_poses,
        "counters": counters,
    }


def session(session_id: str) -> dict[str, object]:
    """To a device's watchers: a new session of the device started (its poses follow)."""
    return {"type": "session", "session": session_id}


def watching(device: str, session_id: str | None) -> dict[str, object]:
    """A watcher's first message: the device and its current session (None: none yet)."""
    return {"type": "watching", "device_id": device, "session": session_id}
