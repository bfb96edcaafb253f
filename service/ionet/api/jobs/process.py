"""What a REST worker process runs: parse a body, check its cost, track it, write the answer.

Everything here happens in the worker (`ionet.api.jobs.pool`), so a recording's parsing,
resampling, windows and inference never hold the streaming process's GIL. Each worker loads
the models once (`init`); answers leave as JSON bytes with the numbers metrics need.
"""

from __future__ import annotations

import json
import logging.config
import os
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ionet.api.errors import ApiError, Code
from ionet.api.jobs.trajectory import TrajectoryJob, parse_job, run
from ionet.api.wire.messages import pose_dict
from ionet.core.registry import ModelRegistry
from ionet.core.resample import grid_samples

_registry: ModelRegistry | None = None


@dataclass
class Answer:
    """A computed trajectory: the response body and what the server counts in its metrics."""

    body: bytes
    counters: dict[str, int]
    windows: dict[str, int]
    poses: int


@dataclass
class Refusal:
    """An `ApiError` as data (an exception with required arguments does not unpickle)."""

    code: Code
    message: str


def init(
    models: Path | None, precision: str | None, intra_threads: int, logs: dict[str, Any]
) -> None:
    """Process initializer: the server's logging (`api.logs`), then the service's models,
    loaded once per worker."""
    global _registry
    logging.config.dictConfig(logs)
    threading.Thread(target=_exit_with, args=(os.getppid(),), daemon=True).start()
    _registry = ModelRegistry.load(models, precision, intra_threads)


def _exit_with(parent: int) -> None:
    """End this worker once the server is gone. A server killed outright (-9, OOM) cannot
    shut its pool down, and the worker would wait for jobs forever: it holds both ends of
    the job queue, so it never sees the queue close."""
    while os.getppid() == parent:
        time.sleep(1.0)
    os._exit(0)


def ping() -> int:
    """Returns once the worker's initializer has run: the pool is warm."""
    return os.getpid()


def compute(
    body: bytes, content_type: str, query: dict[str, str], limit: int, model: dict[str, Any]
) -> Answer | Refusal:
    """`POST /v1/trajectory` from its body to its answer; `limit` bounds rows and grid samples."""
    assert _registry is not None, "init did not run"
    try:
        job: TrajectoryJob = parse_job(body, content_type, query)
        if len(job.t) > limit:
            raise ApiError(Code.TOO_LARGE, f"{len(job.t)} samples; the limit is {limit}")
        # What the tracker would cost, from the timestamps alone, before any window is cut.
        grid = grid_samples(job.t, job.x)
        if grid > limit:
            raise ApiError(
                Code.TOO_LARGE,
                f"{grid} grid samples (100 Hz) from {len(job.t)} rows; the limit is {limit}",
            )
        result = run(_registry, job)
    except ApiError as err:
        return Refusal(err.code, err.message)
    anchor = result.anchor  # with geodetic fixes: the world frame's origin
    out = {
        "poses": [pose_dict(p) for p in result.poses],  # the fields of a stream's poses
        "segments": [{"t0": t0, "t1": t1, "attachment": a} for t0, t1, a in result.segments],
        "model": model,
        "counters": result.counters,
        "fixes_used": result.counters["fixes_used"],
        "fixes_rejected": result.counters["fixes_rejected"],
        "anchor": None if anchor is None else {"lat": anchor[0], "lon": anchor[1]},
    }
    # Inputs are range-checked, so a non-finite pose is a bug: a 500, never invalid JSON.
    text = json.dumps(out, allow_nan=False)
    return Answer(text.encode(), result.counters, dict(result.windows), len(result.poses))
