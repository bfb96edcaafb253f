"""Users' own recordings in the wire layout `t, ax, ay, az, gx, gy, gz` (CSV or JSON)."""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

from ionet.core.recording import PLACEMENTS, Recording

COLUMNS = ("t", "ax", "ay", "az", "gx", "gy", "gz")


class RecordingFormatError(ValueError):
    """A user file that does not hold wire-layout samples; the message says what is wrong."""


def samples_to_recording(
    samples: np.ndarray,
    name: str = "user",
    attachment: str | None = None,
    keep_nonfinite: bool = False,
) -> Recording:
    """Validate an [N,7] array of wire-layout rows and wrap it as a `Recording`.

    A row holding NaN or infinity is refused, unless `keep_nonfinite`: then it is left for
    the tracker, which drops and counts it as it does on a stream (the REST path)."""
    arr = np.asarray(samples, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != len(COLUMNS):
        raise RecordingFormatError(f"samples must be rows of {len(COLUMNS)} numbers {COLUMNS}")
    if len(arr) == 0:
        raise RecordingFormatError("no samples")
    bad = ~np.isfinite(arr).all(axis=1)
    if bad.any() and not keep_nonfinite:
        raise RecordingFormatError(f"samples[{int(np.argmax(bad))}] holds a non-finite value")
    if attachment is not None and attachment not in PLACEMENTS:
        raise RecordingFormatError(f"unknown attachment {attachment!r}; one of {PLACEMENTS}")
    return Recording(
        name=name, t=arr[:, 0], acc=arr[:, 1:4], gyro=arr[:, 4:7], attachment=attachment
    )


def cell(row: int, column: int, header: list[str]) -> str:
    """Where a CSV value is, numbered as a spreadsheet shows it: rows and columns from 1, the
    header being row 1 (every CSV message names its place this way)."""
    return f"row {row}, column {column} ({header[column - 1]})"


def _checked_table(body: list[str], rows: list[int], header: list[str]) -> np.ndarray:
    """The body read cell by cell, where numpy refused it (its own message numbers rows from
    0 and columns from 1): the first row of another length, or a cell that is not a number."""
    table = []
    for row, line in zip(rows, body, strict=True):
        cells = line.split(",")
        if len(cells) != len(header):
            raise RecordingFormatError(
                f"row {row} has {len(cells)} values, the header {len(header)}"
            )
        values = []
        for column, text in enumerate(cells, 1):
            try:
                values.append(float(text))
            except ValueError:
                where = cell(row, column, header)
                raise RecordingFormatError(f"{where}: {text.strip()!r} is not a number") from None
        table.append(values)
    return np.array(table)


def csv_samples(text: str, keep_nonfinite: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """The samples of a CSV with the header `t,ax,ay,az,gx,gy,gz` (columns in any order), as
    [N, 7] rows in that order, and each one's row in the file (see `cell`).

    A NaN or infinity is refused unless `keep_nonfinite` (see `samples_to_recording`)."""
    lines = text.lstrip("\ufeff").splitlines()
    if not lines:
        raise RecordingFormatError("empty CSV")
    header = [h.strip() for h in lines[0].split(",")]
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        raise RecordingFormatError(f"CSV header lacks {missing}; expected {','.join(COLUMNS)}")
    rows = [row for row, line in enumerate(lines[1:], 2) if line.strip()]
    if not rows:
        raise RecordingFormatError("CSV has a header but no rows")
    body = [lines[row - 1] for row in rows]
    try:
        table = np.loadtxt(io.StringIO("\n".join(body)), delimiter=",", ndmin=2)
    except ValueError:
        table = _checked_table(body, rows, header)
    if table.shape[1] != len(header):  # every row alike, but not as the header
        raise RecordingFormatError(
            f"row {rows[0]} has {table.shape[1]} values, the header {len(header)}"
        )
    if not keep_nonfinite and not (finite := np.isfinite(table)).all():
        r, c = (int(i) for i in np.argwhere(~finite)[0])
        raise RecordingFormatError(f"{cell(rows[r], c + 1, header)} is not finite")
    return table[:, [header.index(c) for c in COLUMNS]], np.array(rows)


def parse_csv(text: str, name: str = "user") -> Recording:
    """A CSV of `csv_samples` as a recording."""
    samples, _ = csv_samples(text)
    return samples_to_recording(samples, name)


def parse_json(text: str, name: str = "user") -> Recording:
    """JSON `{"samples": [[t,ax,ay,az,gx,gy,gz], ...], "attachment": ...}` or a bare list."""
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as err:
        raise RecordingFormatError(f"invalid JSON: {err}") from err
    samples = doc.get("samples") if isinstance(doc, dict) else doc
    attachment = doc.get("attachment") if isinstance(doc, dict) else None
    if not isinstance(samples, list):
        raise RecordingFormatError('JSON needs a "samples" list of rows')
    try:
        arr = np.array(samples, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise RecordingFormatError(f"samples are not rows of numbers: {err}") from err
    return samples_to_recording(arr, name, None if attachment == "auto" else attachment)


def read_user_file(path: Path) -> Recording:
    text = path.read_text()
    name = f"user/{path.stem}"
    return parse_json(text, name) if path.suffix.lower() == ".json" else parse_csv(text, name)
