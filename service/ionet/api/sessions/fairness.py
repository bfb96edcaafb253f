"""Each stream's share of the models: a token bucket on the windows it has inferred.

A stream sending faster than `rate` windows a second (after a burst) is made to wait before
its next frame is read, so the excess stays in its own socket (TCP back-pressure slows the
sender) instead of in the queue every other device's windows go through. And windows of a
stream that keeps up with real time go ahead of backlogs in that queue (`RealTime`).
"""

from __future__ import annotations

import time
from collections.abc import Callable


class WindowBucket:
    def __init__(self, rate: float, burst: int) -> None:
        self.rate = rate  # windows a second; 0: no limit
        self.burst = float(burst)
        self._tokens = float(burst)
        self._at = time.monotonic()

    def take(self, windows: int) -> float:
        """Spend `windows`; the seconds the stream must wait before it goes on (0: none)."""
        if self.rate <= 0 or windows == 0:
            return 0.0
        now = time.monotonic()
        self._tokens = min(self.burst, self._tokens + (now - self._at) * self.rate) - windows
        self._at = now
        return max(0.0, -self._tokens / self.rate)


class RealTime:
    """Whether a stream's windows keep up with real time: at most 10 a second since it opened
    (after `slack` windows of jitter). Those go ahead of backlogs in the batcher; the others
    (a big first frame, a resume's resent seconds) spend nothing, so a stream that has caught
    up is live again at once."""

    def __init__(
        self, slack: int, per_s: float, clock: Callable[[], float] = time.monotonic
    ) -> None:
        self.slack = float(slack)
        self.per_s = per_s  # windows a second of a device streaming as it walks
        self._clock = clock
        self._tokens = 0.0  # a newcomer's first frame is no more live than its age
        self._at = clock()

    def keeps_up(self, windows: int) -> bool:
        now = self._clock()
        self._tokens = min(self.slack, self._tokens + (now - self._at) * self.per_s)
        self._at = now
        if windows > self._tokens:
            return False
        self._tokens -= windows
        return True
