"""The last strides' filter inputs, so that a fix that arrives after its time is applied
where it belongs: at the first stride at or after its time, as a batch that knew it from the
start applies it (core.tracker re-runs the filter from a kept state before that stride).

Every stride's inputs are kept for `LATE_S` (a few floats each); the filter's state only
every `SNAPSHOT_EVERY` strides, the strides after a snapshot being re-run from it, which
gives the same floats as running them the first time.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace

from ionet.core.filter import Fix, PoseFilter

LATE_S = 30.0  # how far back a late fix is still applied at its own time
SNAPSHOT_EVERY = 10  # strides between kept filter states


@dataclass(frozen=True)
class StrideInput:
    """What one stride fed the filter: its time, the samples a stop took back at it, its
    attachment and motion, the model's (dl, dpsi), and the fixes applied after it."""

    t: float
    settled: int
    attachment: str
    moving: bool
    dl: float
    dpsi: float
    due: tuple[Fix, ...]


@dataclass(frozen=True)
class Snapshot:
    """The filter and the stop's trail before stride number `index`."""

    index: int
    filter: PoseFilter
    trail: tuple[tuple[float, float, float], ...]


def copy_filter(f: PoseFilter) -> PoseFilter:
    """A copy sharing nothing the filter mutates in place (P, raw, the fit's pairs)."""
    fit = f.fit and replace(f.fit, pairs=list(f.fit.pairs))
    return replace(f, P=list(f.P), raw=f.raw and list(f.raw), fit=fit)


class StrideLog:
    """The inputs of the last strides (about `LATE_S` of them) and the snapshots to re-run them."""

    def __init__(self, strides: int) -> None:
        self.inputs: deque[StrideInput] = deque(maxlen=strides)
        self.snapshots: deque[Snapshot] = deque()
        self.count = 0  # strides logged since the start (or the last resume)
        self.dropped_t = -math.inf  # the time of the last stride no longer kept

    def before(self, f: PoseFilter, trail: list[tuple[float, float, float]]) -> None:
        """Called before each stride: keeps a snapshot every SNAPSHOT_EVERY strides."""
        if self.count % SNAPSHOT_EVERY == 0:
            self.snapshots.append(Snapshot(self.count, copy_filter(f), tuple(trail)))

    def after(self, stride: StrideInput) -> None:
        if len(self.inputs) == self.inputs.maxlen:
            self.dropped_t = self.inputs[0].t
        self.inputs.append(stride)
        self.count += 1
        oldest = self.count - len(self.inputs)
        while self.snapshots and self.snapshots[0].index < oldest:
            self.snapshots.popleft()  # its strides' inputs are gone

    def rewind(self, t: float) -> tuple[Snapshot, list[StrideInput], int] | None:
        """For a fix at time t that the log has passed: the latest snapshot at or before the
        stride it belongs to, the inputs from that snapshot on (removed from the log, to be
        re-run), and that stride's place among them; None if it is not late or too old."""
        if not self.inputs or t > self.inputs[-1].t or t <= self.dropped_t:
            return None
        oldest = self.count - len(self.inputs)
        at = oldest + next(i for i, s in enumerate(self.inputs) if s.t >= t)
        snap = next((s for s in reversed(self.snapshots) if s.index <= at), None)
        if snap is None:
            return None
        inputs = list(self.inputs)[snap.index - oldest :]
        for _ in inputs:
            self.inputs.pop()
        while self.snapshots and self.snapshots[-1].index >= snap.index:
            self.snapshots.pop()
        self.count = snap.index
        return snap, inputs, at - snap.index
