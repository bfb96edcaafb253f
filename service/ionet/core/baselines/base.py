"""What every odometry method is: a function from a recording to a track on the stride grid."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ionet.core.integrate import Trajectory
from ionet.core.recording import Recording
from ionet.core.resample import RATE_HZ, resample_recording
from ionet.core.windows import stride_ends

# A method maps a recording to poses in its own frame (any origin and initial heading: the
# metrics align the start). Poses are at `pose_indices` of the 100 Hz grid so that every
# method is scored at the same times as IONet, which emits one pose per 10-sample stride.
Method = Callable[[Recording], Trajectory]


def on_grid(rec: Recording, rate_hz: float = RATE_HZ) -> Recording:
    """`rec` itself when already uniform at `rate_hz`, else resampled onto that grid."""
    dt = np.diff(rec.t)
    if len(dt) and np.allclose(dt, 1.0 / rate_hz, rtol=0.0, atol=1e-6):
        return rec
    return resample_recording(rec, rate_hz)


def pose_indices(n_samples: int) -> np.ndarray:
    """Grid indices at which a method reports a pose: every stride end (0.1 s at 100 Hz)."""
    return stride_ends(n_samples)


def track_at(rec: Recording, xy: np.ndarray, psi: np.ndarray) -> Trajectory:
    """Per-sample positions [N,2] and headings [N] of `rec`, kept at the pose indices."""
    idx = pose_indices(len(rec.t))
    return Trajectory(t=rec.t[idx], xy=np.asarray(xy)[idx], psi=np.asarray(psi)[idx])
