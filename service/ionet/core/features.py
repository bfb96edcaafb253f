"""Odometry model input and output, driven by a model's manifest entry (numpy only).

Models exported with `in_graph` carry the same steps inside their ONNX graph (in float32; see
`training.graph`) and are fed raw windows; the numpy path serves the older models.

`model_input` turns raw wire-convention windows [B, 200, 6] into what the network reads;
`decode` turns the network's two outputs back into (dl [m], dpsi [rad]). Both work window by
window (no statistic is shared across a batch), so a window gives the same numbers alone or in
a batch with other devices' windows.

Frames:
* ``device``: the phone's own axes (the paper's input).
* ``gravity``: each window rotated by the smallest rotation that takes its mean specific force
  to +z. Tilt is removed, the yaw about gravity stays the phone's own, so the input no longer
  depends on how the phone is tilted in the hand, pocket or bag, nor on the walker's heading.

Heading modes (how dpsi is formed):
* ``learned``: dpsi is the network's second output (the paper).
* ``gyro``: dpsi is the gyro turned about gravity over the stride (`heading.window_yaw_change`);
  the network's second output is not used.
* ``gyro_corrected``: the gyro's dpsi plus the network's second output as a learned correction.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from ionet.core.heading import window_yaw_change
from ionet.core.windows import RATE_HZ, STRIDE, WINDOW

FEATURE_ORDER: tuple[str, ...] = ("ax", "ay", "az", "gx", "gy", "gz")
UNITS: tuple[str, ...] = ("m/s^2",) * 3 + ("rad/s",) * 3
FRAMES: tuple[str, ...] = ("device", "gravity")
HEADINGS: tuple[str, ...] = ("learned", "gyro", "gyro_corrected")
# Below this cosine between the mean specific force and +z (phone nearly upside down) the
# one-step alignment formula loses precision, so the window is first turned 180 deg about x.
_FLIP_COS = -0.9


# The network trained with rest windows still gives a resting phone ~0.025 m/s (at most
# 0.05 m/s over 12,000 rest windows at random attitudes, the devices' own still noise and
# synthetic noise); twice that is walking for no one (0.4 % of the train and val walks'
# strides at over 0.3 m/s are slower, carrying 0.02 % of their distance): docs/motion.md.
REST_FLOOR_MPS = 0.1


@dataclass(frozen=True)
class FeatureSpec:
    """Everything `model_input` and `decode` need; stored verbatim in the manifest."""

    frame: str = "device"
    heading: str = "learned"
    mean: tuple[float, ...] = (0.0,) * 6
    std: tuple[float, ...] = (1.0,) * 6
    output_scale: tuple[float, float] = (1.0, 1.0)
    window: int = WINDOW
    stride: int = STRIDE
    offset: int = 0
    rate_hz: float = RATE_HZ
    feature_order: tuple[str, ...] = field(default=FEATURE_ORDER)
    # True: the ONNX graph itself does the frame, normalisation and decode, taking raw
    # float32 windows and returning (dl, dpsi); `model_input` and `decode` are then not used.
    in_graph: bool = False
    # A stride's length under this speed [m/s] is 0: what the network gives a phone at rest
    # (0 for models exported before it; REST_FLOOR_MPS for those since).
    rest_floor_mps: float = 0.0

    def __post_init__(self) -> None:
        if self.frame not in FRAMES:
            raise ValueError(f"unknown frame {self.frame!r}; one of {FRAMES}")
        if self.heading not in HEADINGS:
            raise ValueError(f"unknown heading mode {self.heading!r}; one of {HEADINGS}")
        if len(self.mean) != len(self.feature_order) or len(self.std) != len(self.feature_order):
            raise ValueError("mean/std must have one entry per feature")
        if tuple(self.feature_order) != FEATURE_ORDER:
            raise ValueError(f"feature order must be {FEATURE_ORDER}")

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["units"] = list(UNITS)
        return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> FeatureSpec:
        keys = cls.__dataclass_fields__.keys()
        fields: dict[str, Any] = {
            k: tuple(v) if isinstance(v, list) else v for k, v in d.items() if k in keys
        }
        return cls(**fields)


def up_vectors(windows: np.ndarray) -> np.ndarray:
    """[B,3] unit direction of each window's mean specific force (up, in the device frame)."""
    up = np.asarray(windows, dtype=np.float64)[:, :, :3].mean(axis=1)
    return up / np.maximum(np.linalg.norm(up, axis=1, keepdims=True), 1e-9)


def alignment_rotations(up: np.ndarray) -> np.ndarray:
    """[B,3,3] rotations R with R @ up = +z, each the smallest such rotation (Rodrigues)."""
    up = np.asarray(up, dtype=np.float64)
    flip = up[:, 2] < _FLIP_COS
    pre = np.tile(np.eye(3), (len(up), 1, 1))
    pre[flip] = np.diag([1.0, -1.0, -1.0])
    u = np.einsum("bij,bj->bi", pre, up)
    v = np.cross(u, [0.0, 0.0, 1.0])
    c = u[:, 2]
    vx = np.zeros((len(u), 3, 3))
    vx[:, 0, 1], vx[:, 0, 2], vx[:, 1, 2] = -v[:, 2], v[:, 1], -v[:, 0]
    vx[:, 1, 0], vx[:, 2, 0], vx[:, 2, 1] = v[:, 2], -v[:, 1], v[:, 0]
    rot = np.eye(3) + vx + np.einsum("bij,bjk->bik", vx, vx) / (1.0 + c)[:, None, None]
    return np.einsum("bij,bjk->bik", rot, pre)


def rotate_windows(windows: np.ndarray, rot: np.ndarray) -> np.ndarray:
    """Apply a per-window rotation [B,3,3] to both the acc and the gyro triads."""
    w = np.asarray(windows, dtype=np.float64)
    acc = np.einsum("bij,btj->bti", rot, w[:, :, :3])
    gyro = np.einsum("bij,btj->bti", rot, w[:, :, 3:6])
    return np.concatenate([acc, gyro], axis=2)


def gravity_align(windows: np.ndarray) -> np.ndarray:
    """Windows rotated so that each one's mean specific force points along +z."""
    return rotate_windows(windows, alignment_rotations(up_vectors(windows)))


def model_input(windows: np.ndarray, spec: FeatureSpec) -> np.ndarray:
    """[B, window, 6] float32 network input from raw wire-convention windows."""
    w = np.asarray(windows)
    if w.ndim != 3 or w.shape[1:] != (spec.window, len(spec.feature_order)):
        raise ValueError(
            f"windows must be [B, {spec.window}, {len(spec.feature_order)}], got {w.shape}"
        )
    x = gravity_align(w) if spec.frame == "gravity" else w.astype(np.float64)
    x = (x - np.asarray(spec.mean)) / np.asarray(spec.std)
    return x.astype(np.float32)


def gyro_dpsi(windows: np.ndarray, spec: FeatureSpec) -> np.ndarray:
    """[B] gyro yaw change over the labelled stride of each window."""
    return window_yaw_change(windows, span=spec.stride, offset=spec.offset, rate_hz=spec.rate_hz)


def decode(raw: np.ndarray, windows: np.ndarray, spec: FeatureSpec) -> np.ndarray:
    """[B,2] float64 (dl, dpsi) from the network's raw [B,2] outputs."""
    raw = np.asarray(raw, dtype=np.float64).reshape(-1, 2)
    out = raw * np.asarray(spec.output_scale)
    if spec.heading == "gyro":
        out[:, 1] = gyro_dpsi(windows, spec)
    elif spec.heading == "gyro_corrected":
        out[:, 1] += gyro_dpsi(windows, spec)
    return out
