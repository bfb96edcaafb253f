"""Find recordings under a folder in any of the known layouts, detected from file names."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

from ionet.core.readers import advio, oxiod, ridi
from ionet.core.readers.user import read_user_file
from ionet.core.recording import Recording

# Where the commands look for datasets unless told (--data): the checkout sits beside shared/.
DEFAULT_DATA = Path("../shared/datasets")


def _oxiod_root(imu_path: Path) -> Path:
    # <root>/<attachment>/dataN/syn/imuK.csv, or <root>/multi users/userN/syn/imuK.csv
    return imu_path.parents[3]


def _candidates(root: Path) -> Iterator[tuple[str, Path, Path]]:
    for p in sorted(root.rglob("imu*.csv")):
        if p.parent.name == "syn" and p.with_name("vi" + p.name[3:]).exists():
            yield p.relative_to(root).as_posix(), p, _oxiod_root(p)
    for p in sorted(root.rglob("accelerometer.csv")):
        seq = p.parent.parent
        if p.parent.name == "iphone" and (seq / "ground-truth" / "pose.csv").exists():
            yield seq.relative_to(root).as_posix(), seq, seq
    for p in sorted(root.rglob("imu.csv")):
        if (p.parent / "gt.csv").exists() and p.read_text()[:20].startswith(",ts,"):
            yield p.parent.relative_to(root).as_posix(), p.parent, p.parent


def load_recording(path: Path, root: Path | None = None) -> Recording:
    """Read one recording: an OxIOD imu file, an ADVIO or RIDI folder, or a user CSV/JSON."""
    if path.is_file() and path.parent.name == "syn" and path.name.startswith("imu"):
        return oxiod.read(path, root or _oxiod_root(path))
    if (path / "iphone" / "accelerometer.csv").exists():
        return advio.read(path)
    if (path / "imu.csv").exists() and (path / "gt.csv").exists():
        return ridi.read(path)
    if path.is_file():
        return read_user_file(path)
    raise FileNotFoundError(f"{path}: not an OxIOD, ADVIO or RIDI recording, nor a CSV/JSON file")


def find_recordings(root: Path) -> list[Recording]:
    """Every recording under `root` (or `root` itself when it is one), sorted by name."""
    root = Path(root)
    if root.is_file() or (root / "iphone").is_dir() or (root / "gt.csv").exists():
        return [load_recording(root)]
    found = [load_recording(p, r) for _, p, r in _candidates(root)]
    return sorted(found, key=lambda r: r.name)
