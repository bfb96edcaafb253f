"""The one recording type every reader produces and every consumer takes."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

ATTACHMENTS: tuple[str, ...] = ("handheld", "pocket", "handbag", "trolley")
# Recordings may also carry placements no model is trained for (RIDI's "body").
PLACEMENTS: tuple[str, ...] = (*ATTACHMENTS, "body")
GRAVITY = 9.80665


@dataclass
class GroundTruth:
    """Horizontal ground-truth track: times [s] on the IMU clock and positions [m]."""

    t: np.ndarray
    xy: np.ndarray
    # False where the source flags a glitch (e.g. Vicon jumps); empty means all valid.
    valid: np.ndarray = field(default_factory=lambda: np.ones(0, dtype=bool))

    def __post_init__(self) -> None:
        self.t = np.asarray(self.t, dtype=np.float64)
        self.xy = np.asarray(self.xy, dtype=np.float64).reshape(-1, 2)
        if len(self.t) != len(self.xy):
            raise ValueError(f"ground truth has {len(self.t)} times but {len(self.xy)} positions")
        self.valid = np.asarray(self.valid, dtype=bool)
        if len(self.valid) == 0:
            self.valid = np.ones(len(self.t), dtype=bool)
        if len(self.valid) != len(self.t):
            raise ValueError(f"ground truth has {len(self.t)} times but {len(self.valid)} flags")


@dataclass
class Recording:
    """IMU samples in the service's wire convention.

    t: [N] seconds; acc: [N,3] specific force in the device frame [m/s^2], +9.81 on the up
    axis at rest (Android convention); gyro: [N,3] rad/s, device frame, right-handed.
    """

    name: str
    t: np.ndarray
    acc: np.ndarray
    gyro: np.ndarray
    attachment: str | None = None
    source: str = "user"
    gt: GroundTruth | None = None
    meta: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.t = np.asarray(self.t, dtype=np.float64)
        self.acc = np.asarray(self.acc, dtype=np.float64).reshape(-1, 3)
        self.gyro = np.asarray(self.gyro, dtype=np.float64).reshape(-1, 3)
        if not (len(self.t) == len(self.acc) == len(self.gyro)):
            raise ValueError(
                f"{self.name}: t, acc, gyro lengths differ "
                f"({len(self.t)}, {len(self.acc)}, {len(self.gyro)})"
            )
        if self.attachment is not None and self.attachment not in PLACEMENTS:
            raise ValueError(f"{self.name}: unknown attachment {self.attachment!r}")

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0]) if len(self.t) else 0.0

    @property
    def imu(self) -> np.ndarray:
        """[N,6] acc then gyro: the feature order of windows and of the wire format."""
        return np.hstack([self.acc, self.gyro])

    def path_length(self) -> float:
        """Horizontal ground-truth path length [m], glitch steps excluded."""
        if self.gt is None:
            raise ValueError(f"{self.name} has no ground truth")
        step = np.linalg.norm(np.diff(self.gt.xy, axis=0), axis=1)
        ok = self.gt.valid[1:] & self.gt.valid[:-1]
        return float(step[ok].sum())
