"""Sensor Logger's CSV export (a folder, or its .zip) -> wire rows.

The export holds one CSV per sensor (`Accelerometer.csv`, `Gyroscope.csv`, `Gravity.csv`,
`TotalAcceleration.csv`, ...) with columns `time` (ns since the epoch), `seconds_elapsed`,
`z`, `y`, `x`. They are merged as the HTTP push is (`ionet.api.ingest.sensor_logger`);
`Location.csv` (`time`, `latitude`, `longitude`, `horizontalAccuracy`, ...) gives geodetic
fixes as the push's `location` entries do (`ionet.api.ingest.location`).
"""

from __future__ import annotations

import csv
import io
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ionet.api.ingest.convention import Convention
from ionet.api.ingest.location import LOCATION, Located, located
from ionet.api.ingest.sensor_logger import USED, Series, merge
from ionet.core.readers.user import cell


class ExportError(ValueError):
    """A file that is not a usable Sensor Logger export; the message says why."""


def _texts(source: Path) -> dict[str, tuple[str, str]]:
    """sensor name (lower case) -> (file name, CSV text) for the sensors the service uses."""
    found: dict[str, tuple[str, str]] = {}
    wanted = (*USED, LOCATION)
    if zipfile.is_zipfile(source):
        with zipfile.ZipFile(source) as zf:
            for info in zf.infolist():
                name = Path(info.filename).stem.lower()
                if name in wanted and info.filename.lower().endswith(".csv"):
                    found[name] = (info.filename, zf.read(info).decode("utf-8-sig"))
    elif source.is_dir():
        for path in source.glob("*.csv"):
            if path.stem.lower() in wanted:
                found[path.stem.lower()] = (path.name, path.read_text(encoding="utf-8-sig"))
    return found


def is_export(source: Path) -> bool:
    return "gyroscope" in _texts(source)


def _reads(text: str, kind: type[int] | type[float]) -> bool:
    try:
        kind(text)
    except ValueError:
        return False
    return True


def _bad_cell(row: int, cells: list[str], header: list[str], time_column: int) -> str:
    """What is wrong with a row that did not parse, and where (`core.readers.user.cell`)."""
    if len(cells) != len(header):
        return f"row {row} has {len(cells)} values, the header {len(header)}"
    kinds = {time_column: int, **{header.index(c): float for c in ("x", "y", "z")}}
    column = next(c for c, kind in kinds.items() if not _reads(cells[c], kind))
    what = "an integer (ns)" if kinds[column] is int else "a number"
    return f"{cell(row, column + 1, header)}: {cells[column].strip()!r} is not {what}"


def _series(name: str, text: str) -> Series:
    reader = csv.reader(io.StringIO(text))
    header = [h.strip().lower() for h in next(reader, [])]
    missing = [c for c in ("time", "x", "y", "z") if c not in header]
    if missing:
        raise ExportError(f"{name}: header lacks {missing}")
    it, ix, iy, iz = (header.index(c) for c in ("time", "x", "y", "z"))
    ns, xyz = [], []
    for row, cells in enumerate(reader, start=2):  # a blank line is a row too, as in the file
        if not cells:
            continue
        try:
            ns.append(int(cells[it]))
            xyz.append([float(cells[ix]), float(cells[iy]), float(cells[iz])])
        except (IndexError, ValueError):
            raise ExportError(f"{name} {_bad_cell(row, cells, header, it)}") from None
    if not ns:
        raise ExportError(f"{name}: no rows")
    arr = np.array(ns, dtype=np.int64)
    order = np.argsort(arr, kind="stable")
    return Series(arr[order], np.array(xyz, dtype=np.float64)[order])


def _located(text: str) -> Located:
    """The fixes of `Location.csv`; rows that cannot be one are skipped (counted), as pushed
    location entries are."""
    reader = csv.reader(io.StringIO(text))
    header = [h.strip().lower() for h in next(reader, [])]
    rows = [dict(zip(header, cells, strict=False)) for cells in reader if cells]
    return located((row.get("time"), row) for row in rows)


@dataclass
class Export:
    """An export's wire rows [t (epoch s), ax..gz], the convention found or given, and the
    fixes of its locations."""

    rows: np.ndarray
    convention: Convention | None
    located: Located


def read_export(source: Path, frame: str | None) -> Export:
    texts = _texts(source)
    location = texts.pop(LOCATION, None)
    series = {sensor: _series(name, text) for sensor, (name, text) in texts.items()}
    rows, convention = merge(series, None, frame)
    if not np.isfinite(rows).all():
        raise ExportError("the export holds non-finite values")
    return Export(rows, convention, _located(location[1]) if location else Located())
