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
        raise RecordingFormatError(f"row {int(np.argmax(bad))} holds a non-finite value")
    if attachment is not None and attachment not in PLACEMENTS:
        raise RecordingFormatError(f"unknown attachment {attachment!r}; one of {PLACEMENTS}")
    return Recording(
        name=name, t=arr[:, 0], acc=arr[:, 1:4], gyro=arr[:, 4:7], attachment=attachment
    )


def parse_csv(text: str, name: str = "user", keep_nonfinite: bool = False) -> Recording:
    """CSV with the header `t,ax,ay,az,gx,gy,gz` (columns in any order)."""
    lines = text.lstrip("\ufeff").splitlines()
    if not lines:
        raise RecordingFormatError("empty CSV")
    header = [h.strip() for h in lines[0].split(",")]
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        raise RecordingFormatError(f"CSV header lacks {missing}; expected {','.join(COLUMNS)}")
    body = [line for line in lines[1:] if line.strip()]
    if not body:
        raise RecordingFormatError("CSV has a header but no rows")
    try:
        table = np.loadtxt(io.StringIO("\n".join(body)), delimiter=",", ndmin=2)
    except ValueError as err:
        raise RecordingFormatError(f"CSV body is not numeric: {err}") from err
    if table.shape[1] != len(header):
        raise RecordingFormatError(f"rows have {table.shape[1]} columns, header {len(header)}")
    rows = table[:, [header.index(c) for c in COLUMNS]]
    return samples_to_recording(rows, name, keep_nonfinite=keep_nonfinite)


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
