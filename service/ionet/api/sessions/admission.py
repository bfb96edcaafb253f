"""Admission by measured load: a stream is admitted while the event loop has room for it.

A server process runs every stream on one event loop, so its capacity is what one core does
on this box today, not a count fixed beforehand. `LoopLoad` measures the loop thread's
occupancy: the share of wall time it ran or waited to run (Linux's per-thread schedstat; a
box made slower by a neighbour shows as run-queue wait). `Admission` admits a stream while
the occupancy, plus a stream's measured share (the occupancy over the streams open) for each
admitted too recently to show in the measure, is under `target`. Before streams have been
measured, a stream counts `target / prior_streams` (the settings' `sessions_per_core`), so a
fresh process takes a burst of that many; measured, a stream counts at least a quarter of
that (streams that have not started sending measure 0), and the last share measured stands
while too few streams are open to measure it. The hard cap (`IONET_MAX_SESSIONS`) is checked
beside it by the service.
"""

from __future__ import annotations

import asyncio
import math
import time
from collections import deque
from collections.abc import AsyncIterator
from pathlib import Path

SAMPLE_S = 0.25  # between readings of the loop thread's times
SMOOTH_S = 2.0  # time constant of the occupancy's moving average
SETTLE_S = 3.0  # an admitted stream's load shows in the average after this long
MEASURED_FROM = 4  # streams open (and settled) before their measured share is trusted
FLOOR = 0.25  # of the prior share, the least a stream counts (idle streams measure 0)
SCHEDSTAT = Path("/proc/thread-self/schedstat")


def thread_busy_s() -> float:
    """Seconds this thread has run or waited for a CPU (schedstat: run time and run-queue
    wait, in ns); its CPU time alone where the kernel does not say."""
    try:
        ran, waited = SCHEDSTAT.read_text().split()[:2]
    except (OSError, ValueError):
        return time.thread_time()
    return (int(ran) + int(waited)) / 1e9


class LoopLoad:
    """The loop thread's occupancy (0-1), smoothed over about `SMOOTH_S`; `readings` samples
    it, yields it after each reading, and must run on the loop it measures."""

    def __init__(self) -> None:
        self.occupancy = 0.0
        self.samples = 0

    def add(self, busy_s: float, wall_s: float) -> None:
        """One reading: `busy_s` of the loop thread over `wall_s`."""
        share = min(max(busy_s / wall_s, 0.0), 1.0) if wall_s > 0 else self.occupancy
        a = 1.0 - math.exp(-wall_s / SMOOTH_S)
        self.occupancy += a * (share - self.occupancy)
        self.samples += 1

    async def readings(self) -> AsyncIterator[float]:
        busy, wall = thread_busy_s(), time.monotonic()
        while True:
            await asyncio.sleep(SAMPLE_S)
            b, w = thread_busy_s(), time.monotonic()
            self.add(b - busy, w - wall)
            busy, wall = b, w
            yield self.occupancy


class Admission:
    """Whether one more stream fits the loop: see the module's docstring."""

    def __init__(self, load: LoopLoad, target: float, prior_streams: int) -> None:
        self.load = load
        self.target = target
        self.prior = target / prior_streams
        self.measured: float | None = None  # the last share measured, kept once streams leave
        self._recent: deque[float] = deque()  # when the streams not yet settled were admitted

    def observe(self, streams: int, now: float | None = None) -> None:
        """Measure one stream's share with `streams` open (at each reading of the load, and
        at each admission)."""
        now = time.monotonic() if now is None else now
        while self._recent and self._recent[0] <= now - SETTLE_S:
            self._recent.popleft()
        settled = streams - len(self._recent)
        if settled >= MEASURED_FROM and self.load.samples:
            # Over the settled ones: the recent ones' load shows only in part.
            self.measured = max(self.load.occupancy / settled, FLOOR * self.prior)

    def share(self) -> float:
        """What one stream is taken to cost (0-1 of the loop): as last measured, else the prior."""
        return self.prior if self.measured is None else self.measured

    def admits(self, streams: int, now: float | None = None) -> bool:
        """Whether a stream beside `streams` open ones fits (the load so far is under the
        target; this one may take it past by its share); an admitted one is counted as
        recent (call once per stream let in)."""
        now = time.monotonic() if now is None else now
        self.observe(streams, now)
        if self.load.occupancy + self.share() * len(self._recent) >= self.target:
            return False
        self._recent.append(now)
        return True
