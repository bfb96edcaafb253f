"""Run registered methods over recordings and score each run (metrics: `ionet.core.metrics`)."""

from __future__ import annotations

import math
import sys
from dataclasses import asdict, dataclass
from typing import Any

from tqdm import tqdm

from ionet.core.baselines import get_method
from ionet.core.integrate import Trajectory
from ionet.core.metrics import Comparison, compare, score
from ionet.core.recording import Recording
from ionet.core.resample import resample_recording_segments
from ionet.core.stillness import StillNoise
from ionet.core.stops import device_stills, rest_effect, still_drift

UNKNOWN = "unknown"  # attachment of a recording that does not say


@dataclass
class Record:
    """One method's scores on one sequence: a row of the tables and of the JSON file."""

    sequence: str
    attachment: str
    source: str
    method: str
    ate: float
    rte60: float
    rpe10: float
    p90: float
    end_pct: float
    err50: float
    err100: float
    duration_s: float
    path_m: float
    length_pct: float
    length10_pct: float
    # Stops (core.stops): metres per minute the truth stood still (NaN: it never did), and
    # with three 20 s rests inserted the most one added and the growth of the walk's ATE.
    still_min: float
    still_m_per_min: float
    rest_added_max_m: float
    rest_ate_growth_pct: float

    def to_json(self) -> dict[str, str | float | None]:
        """As a JSON-able dict; undefined metrics (NaN) become null."""
        return {
            k: None if isinstance(v, float) and math.isnan(v) else v
            for k, v in asdict(self).items()
        }


@dataclass
class Run:
    """A method's track on one sequence, kept with its record for the plots."""

    record: Record
    track: Trajectory
    comparison: Comparison


def prepare(recordings: list[Recording]) -> list[Recording]:
    """Every recording on the uniform 100 Hz grid the methods expect, one per gap-free segment.

    ADVIO's ~102 Hz jittery samples are resampled; already-uniform ones pass through unchanged.
    """
    return [seg for rec in recordings for seg in resample_recording_segments(rec)]


def run_one(method: str, rec: Recording, still: StillNoise | None = None, **options: Any) -> Run:
    """Run `method` on `rec` (which must have ground truth) with `options` and score it;
    `still` is the device's still moments for the inserted rests (core.stops)."""
    if rec.gt is None:
        raise ValueError(f"{rec.name} has no ground truth to score against")
    fn = get_method(method)
    track = fn(rec, **options)
    comparison = compare(track, rec.gt)
    s = score(comparison)
    moved, minutes = still_drift(track, rec.gt)
    rests = rest_effect(lambda r: fn(r, **options), rec, still, plain=track)
    record = Record(
        sequence=rec.name,
        attachment=rec.attachment or UNKNOWN,
        source=rec.source,
        method=method,
        **asdict(s),
        still_min=minutes,
        still_m_per_min=moved / minutes if minutes > 0 else math.nan,
        rest_added_max_m=max(rests.added_m),
        rest_ate_growth_pct=rests.growth_pct,
    )
    return Run(record=record, track=track, comparison=comparison)


def run_all(
    methods: list[str],
    recordings: list[Recording],
    progress: bool = True,
    options: dict[str, dict[str, Any]] | None = None,
) -> list[Run]:
    """Every method on every recording, sequence-major, with a progress bar on stderr.

    `options` maps a method name to keyword arguments it is called with (e.g. IONet's precision).
    """
    options = options or {}
    stills = device_stills(recordings)
    jobs = [(m, rec, still) for rec, still in zip(recordings, stills, strict=True) for m in methods]
    bar = tqdm(jobs, desc="evaluate", unit="run", file=sys.stderr, disable=not progress)
    runs = []
    for m, rec, still in bar:
        bar.set_postfix_str(f"{m} {rec.name}", refresh=False)
        runs.append(run_one(m, rec, still, **options.get(m, {})))
    return runs
