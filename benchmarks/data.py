"""IMU streams for the load generator: real recordings where ../shared is present, else synthetic.

Every stream is on the service's uniform 100 Hz grid, float32 [N, 6] (acc m/s^2, gyro rad/s)
in the wire convention, so a 10-sample frame is exactly 0.1 s and completes one stride.
"""

from __future__ import annotations

import os
from itertools import zip_longest
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_DATA = Path(os.environ.get("IONET_DATA", ROOT.parent / "shared" / "datasets"))


def real_sources(data_dir: Path, limit: int = 16) -> list[tuple[str, np.ndarray]]:
    """OxIOD recordings (all placements, interleaved) resampled to 100 Hz; [] if none."""
    from ionet.core.readers import load_recording
    from ionet.core.resample import resample_recording_segments

    by_kind: dict[str, list[Path]] = {}
    for p in sorted((data_dir / "oxiod").glob("*/*/syn/imu*.csv")):
        by_kind.setdefault(p.parents[2].name, []).append(p)
    order = [q for group in zip_longest(*by_kind.values()) for q in group if q is not None]
    out = []
    for p in order[:limit]:
        seg = max(resample_recording_segments(load_recording(p)), key=lambda r: len(r.t))
        if len(seg.t) >= 60 * 100:
            out.append((seg.name, seg.imu.astype(np.float32)))
    return out


def synthetic_sources(count: int = 8, seconds: float = 120.0) -> list[tuple[str, np.ndarray]]:
    from ionet.core.recording import ATTACHMENTS
    from ionet.core.synthetic import synthesize

    out = []
    for i in range(count):
        rec = synthesize(ATTACHMENTS[i % len(ATTACHMENTS)], seconds, seed=i)
        out.append((rec.name, rec.imu.astype(np.float32)))
    return out


def load_sources(data_dir: Path | None) -> tuple[str, list[tuple[str, np.ndarray]]]:
    """("real" or "synthetic", [(name, imu [N, 6] float32)])."""
    data_dir = data_dir or DEFAULT_DATA
    if data_dir.is_dir():
        real = real_sources(data_dir)
        if real:
            return "real", real
    return "synthetic", synthetic_sources()


def sample_windows(sources: list[tuple[str, np.ndarray]], count: int = 256) -> np.ndarray:
    """[count, 200, 6] float32 windows cut evenly from all sources (for timing models)."""
    from ionet.core.windows import make_windows

    per = max(1, -(-count // len(sources)))
    picks = []
    for _, imu in sources:
        wins, _ = make_windows(imu)
        idx = np.linspace(len(wins) // 4, len(wins) - 1, per).astype(int)
        picks.append(wins[idx])
    return np.ascontiguousarray(np.concatenate(picks)[:count], dtype=np.float32)


def save_sources(sources: list[tuple[str, np.ndarray]], path: Path) -> None:
    """The streams as one .npz, as `benchmarks.loadgen` reads them (in key order)."""
    np.savez(path, **{f"s{i:03d}": imu for i, (_, imu) in enumerate(sources)})
