"""IONet as an evaluation method: the shipped ONNX models through the service's own tracker
(registered as `ionet` beside the baselines)."""

from __future__ import annotations

from functools import lru_cache

from ionet.core.integrate import Trajectory
from ionet.core.recording import Recording
from ionet.core.registry import ModelRegistry
from ionet.core.tracker import track, trajectory_of

ATTACHMENT_MODES = ("auto", "true")


@lru_cache(maxsize=4)
def shipped(precision: str | None) -> ModelRegistry:
    return ModelRegistry.load(precision=precision)


def ionet(rec: Recording, attachment: str = "auto", precision: str | None = None) -> Trajectory:
    """Poses of `rec` as `POST /v1/trajectory` would give them.

    attachment "auto" lets the classifier decide, as a phone without a hint would; "true" uses
    the recording's labelled attachment, or detection where no model is trained for it (RIDI
    "body").
    """
    if attachment not in ATTACHMENT_MODES:
        raise ValueError(f"attachment mode must be one of {ATTACHMENT_MODES}, got {attachment!r}")
    registry = shipped(precision)
    hint = rec.attachment if attachment == "true" else None
    mode = hint if hint in registry.attachments else "auto"
    return trajectory_of(track(registry, rec.t, rec.imu, attachment=mode).poses)
