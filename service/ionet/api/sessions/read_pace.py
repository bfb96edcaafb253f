"""One pace for every read of the pose logs: GET pages and watchers' first fills together.

Readers of an hour's log could otherwise take as many of the event loop's turns as they
ask for: each turn that builds and writes a page is a turn the live streams wait for, and on
a small box the readers' own parsing takes the cores besides. The pace is a token bucket of
poses a second over all readers (`IONET_LOG_READ_RATE`): a read waits for its poses' turn,
in the order it asked, and never fails, so a reader gets every pose, later.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable

# A pose sent to a watcher is one WebSocket message of its own (its text, a frame, a write):
# about four times the loop time of a pose in a GET page (measured on the 2-vCPU box).
WATCH_COST = 4
# A read may go ahead of the pace by a full page (at the default pace), or 0.1 s of a slower
# one: a lone small read waits for nothing.
BURST_POSES, BURST_S = 2000, 0.1


class ReadPace:
    """`rate` poses a second for all readers together (0: no pace).

    Kept as the time everything booked so far is paid for (a "theoretical arrival time"): a
    read of n poses books n / rate seconds after the reads before it, so reads go in the
    order they were booked, without a lock.
    """

    def __init__(self, rate: float, clock: Callable[[], float] = time.monotonic) -> None:
        self.rate = rate
        self._slack = min(BURST_POSES / rate, BURST_S) if rate > 0 else 0.0
        self._clock = clock
        self._free_at = clock()

    def reserve(self, poses: int) -> float:
        """Book `poses`; the seconds the read must wait before it goes on (0: none)."""
        if self.rate <= 0 or poses <= 0:
            return 0.0
        now = self._clock()
        self._free_at = max(self._free_at, now) + poses / self.rate
        return max(0.0, self._free_at - self._slack - now)

    async def take(self, poses: int) -> None:
        """Wait for the turn of `poses`; yields the loop at least once either way, so that
        reads do not follow each other in one turn without the streams getting theirs."""
        await asyncio.sleep(self.reserve(poses))
