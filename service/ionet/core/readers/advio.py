"""ADVIO sequences (iPhone 6s on a hand-carried rig), see its SOURCE.md."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ionet.core.recording import GroundTruth, Recording

# Measured on every sequence (SOURCE.md): pose.csv runs 0.28-0.34 s behind the IMU clock.
GT_DELAY_S = 0.30


def read(seq_dir: Path) -> Recording:
    acc = np.loadtxt(seq_dir / "iphone" / "accelerometer.csv", delimiter=",", ndmin=2)
    gyro = np.loadtxt(seq_dir / "iphone" / "gyro.csv", delimiter=",", ndmin=2)
    pose = np.loadtxt(seq_dir / "ground-truth" / "pose.csv", delimiter=",", ndmin=2)
    # Accelerometer and gyro run on separate clocks: keep the accelerometer's and put the gyro
    # on it, inside the span both cover (the resampler makes the grid uniform later).
    t = acc[:, 0]
    keep = (t >= gyro[0, 0]) & (t <= gyro[-1, 0])
    t = t[keep]
    gyro_on_t = np.column_stack([np.interp(t, gyro[:, 0], gyro[:, k]) for k in (1, 2, 3)])
    # Already specific force in m/s^2 with +up (an upright rig reads about +9.6 on y).
    # y is vertical. Taking (x, z) as the horizontal plane is what makes travel-direction turns
    # agree in sign with the gyro's rotation about the up axis (measured on all sequences:
    # correlation +0.3..+0.8; (x, -z) gives the same magnitudes negated).
    xy = np.column_stack([pose[:, 1], pose[:, 3]])
    return Recording(
        name=f"advio/{seq_dir.name}",
        t=t,
        acc=acc[keep, 1:4],
        gyro=gyro_on_t,
        attachment="handheld",
        source="advio",
        gt=GroundTruth(t=pose[:, 0] - GT_DELAY_S, xy=xy),
        meta={"gt_delay_s": str(GT_DELAY_S)},
    )
