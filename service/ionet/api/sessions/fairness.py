"""Each stream's share of the models: a token bucket on the windows it has inferred.

A stream sending faster than `rate` windows a second (after a burst) is made to wait before
its next frame is read, so the excess stays in its own socket (TCP back-pressure slows the
sender) instead of in the queue every other device's windows go through.
"""

from __future__ import annotations

import time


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
