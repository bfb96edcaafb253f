"""OxIOD `syn/imuK.csv` + `syn/viK.csv` pairs (iPhone 7 Plus, Vicon), see its SOURCE.md."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ionet.core.recording import GRAVITY, GroundTruth, Recording

RATE_HZ = 100.0
# Vicon steps above this between consecutive 10 ms rows are tracking glitches, not motion.
JUMP_M = 0.1
ATTACHMENT_BY_FOLDER = {
    "handheld": "handheld",
    "multi users": "handheld",
    "pocket": "pocket",
    "trolley": "trolley",
    "handbag": "handbag",
}


def sequence_name(imu_path: Path, root: Path) -> str:
    rel = imu_path.parent.parent.relative_to(root)  # drop syn/
    return f"oxiod/{rel.as_posix()}/{imu_path.stem.removeprefix('imu')}"


def jump_mask(xy: np.ndarray) -> np.ndarray:
    """Per-row validity: False on both ends of any step longer than `JUMP_M`."""
    step = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    bad = step > JUMP_M
    valid = np.ones(len(xy), dtype=bool)
    valid[1:][bad] = False
    valid[:-1][bad] = False
    return valid


def read(imu_path: Path, root: Path) -> Recording:
    imu = np.loadtxt(imu_path, delimiter=",", ndmin=2)
    vi = np.loadtxt(imu_path.with_name("vi" + imu_path.name.removeprefix("imu")), delimiter=",")
    if len(imu) != len(vi):
        raise ValueError(f"{imu_path}: {len(imu)} IMU rows but {len(vi)} Vicon rows")
    # syn/ time columns hold 3-5 significant digits only: the row index at 100 Hz is the clock.
    t = np.arange(len(imu)) / RATE_HZ
    # iOS CoreMotion reports gravity negative-up in g; the wire wants specific force, +up, m/s^2.
    acc = -(imu[:, 7:10] + imu[:, 10:13]) * GRAVITY
    xy = vi[:, 2:4]
    folder = imu_path.relative_to(root).parts[0]
    return Recording(
        name=sequence_name(imu_path, root),
        t=t,
        acc=acc,
        gyro=imu[:, 4:7],
        attachment=ATTACHMENT_BY_FOLDER.get(folder),
        source="oxiod",
        gt=GroundTruth(t=t, xy=xy, valid=jump_mask(xy)),
    )
