"""`POST /v1/trajectory` input and computation: a whole recording through one Tracker.

The Tracker is the one streaming sessions use, fed all samples at once, so a recording gives
the same poses whether it is posted here or streamed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydantic import ValidationError

from ionet.api.errors import ApiError, Code
from ionet.api.jobs.schemas import TrajectoryRequest
from ionet.api.wire.protocol import out_of_range, range_text
from ionet.core.filter import Fix
from ionet.core.geodetic import GeoFix, MixedFixes
from ionet.core.readers.user import RecordingFormatError, csv_samples, samples_to_recording
from ionet.core.registry import ModelRegistry
from ionet.core.tracker import TrackResult, track


@dataclass
class TrajectoryJob:
    """A parsed `POST /v1/trajectory`: the recording's samples and how to track them."""

    t: np.ndarray
    x: np.ndarray
    attachment: str
    initial: tuple[float, float, float]
    fixes: tuple[Fix | GeoFix, ...] = ()
    smooth: bool = False
    # A CSV body's row of each sample, as a spreadsheet numbers them; None: JSON `samples`.
    rows: np.ndarray | None = None

    def where(self, i: int) -> str:
        """How an answer names sample i: the CSV row, or its index in `samples`."""
        return f"samples[{i}]" if self.rows is None else f"row {int(self.rows[i])}"


def _code_for(err: ValidationError) -> Code:
    first = err.errors()[0]
    if first["type"] == "json_invalid":
        return Code.BAD_JSON
    field = first["loc"][0] if first["loc"] else ""
    return {
        "attachment": Code.BAD_ATTACHMENT,
        "initial": Code.BAD_INITIAL,
        "fixes": Code.BAD_FIX,
    }.get(str(field), Code.BAD_SAMPLES)


def parse_job(body: bytes, content_type: str, query: dict[str, str]) -> TrajectoryJob:
    """JSON (`TrajectoryRequest`) or CSV with header t,ax,ay,az,gx,gy,gz, its values within
    the stream's range (finite huge values would make every later pose non-finite). Rows
    holding NaN or infinity are dropped and counted by the tracker, as on a stream.

    A CSV body takes `attachment`, `x`, `y` and `psi` from the query string instead.
    """
    job = _parse_job(body, content_type, query)
    bad = out_of_range(job.t, job.x)
    if bad is not None:
        where = job.where(int(bad.argmax()))
        raise ApiError(Code.BAD_SAMPLES, f"{where} is beyond {range_text()}")
    return job


def _parse_job(body: bytes, content_type: str, query: dict[str, str]) -> TrajectoryJob:
    media = content_type.split(";")[0].strip().lower() or "application/json"
    try:
        if media == "application/json":
            try:
                req = TrajectoryRequest.model_validate_json(body)
            except ValidationError as err:
                e = err.errors()[0]
                where = ".".join(str(p) for p in e["loc"]) or "body"
                raise ApiError(_code_for(err), f"{where}: {e['msg']}") from None
            rows = np.array(req.samples, dtype=np.float64).reshape(-1, 7)
            rec = samples_to_recording(rows, keep_nonfinite=True)
            fixes = tuple(f.as_fix() for f in req.fixes)
            return TrajectoryJob(
                rec.t, rec.imu, req.attachment, req.initial.as_tuple(), fixes, req.smooth
            )
        if media == "text/csv":
            try:
                text = body.decode()
            except UnicodeDecodeError:
                raise ApiError(Code.BAD_SAMPLES, "CSV body is not UTF-8") from None
            samples, rows = csv_samples(text, keep_nonfinite=True)
            rec = samples_to_recording(samples, keep_nonfinite=True)
            try:
                x, y, psi = (float(query.get(k, 0.0)) for k in ("x", "y", "psi"))
            except ValueError:
                raise ApiError(Code.BAD_INITIAL, "x, y and psi must be numbers") from None
            if not np.isfinite([x, y, psi]).all():
                raise ApiError(Code.BAD_INITIAL, "x, y and psi must be finite")
            attachment = query.get("attachment", "auto")
            return TrajectoryJob(rec.t, rec.imu, attachment, (x, y, psi), rows=rows)
    except RecordingFormatError as err:
        raise ApiError(Code.BAD_SAMPLES, str(err)) from None
    raise ApiError(
        Code.UNSUPPORTED_MEDIA_TYPE, f"content type {media!r}; send application/json or text/csv"
    )


def run(registry: ModelRegistry, job: TrajectoryJob) -> TrackResult:
    """Poses for a whole recording (blocking: inference runs here)."""
    try:
        return track(registry, job.t, job.x, job.attachment, job.initial, job.fixes, job.smooth)
    except MixedFixes as err:
        raise ApiError(Code.BAD_FIX, f"fixes: {err}") from None
    except ValueError as err:  # the other ValueError of a validated job: an unknown attachment
        raise ApiError(Code.BAD_ATTACHMENT, str(err)) from None
