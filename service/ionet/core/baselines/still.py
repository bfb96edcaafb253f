"""The trivial estimate: the walker never leaves the starting point."""

from __future__ import annotations

import numpy as np

from ionet.core.baselines.base import on_grid, track_at
from ionet.core.integrate import Trajectory
from ionet.core.recording import Recording


def still(rec: Recording) -> Trajectory:
    """Every pose at the origin, heading 0: the floor any method has to beat."""
    rec = on_grid(rec)
    n = len(rec.t)
    return track_at(rec, np.zeros((n, 2)), np.zeros(n))
