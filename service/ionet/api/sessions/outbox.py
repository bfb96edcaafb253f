"""A connection's bounded send queue: a slow client loses its oldest poses, not others' time.

Control messages (ready, errors) go ahead of queued poses and are never dropped; a client that
lets `CONTROL_LIMIT` of them pile up is not reading at all and is disconnected. Dropped poses
are announced by a `dropped` message ahead of the next pose sent.
"""

from __future__ import annotations

import asyncio
import json
from collections import deque
from dataclasses import dataclass

from ionet.api.errors import ApiError, Code
from ionet.api.wire import messages
from ionet.core.tracker import Pose

# Far above what a burst of bad frames from a reading client queues (a few per frame), small
# enough (~200 KiB of error messages) to bound a connection that never reads.
CONTROL_LIMIT = 1024


@dataclass(frozen=True)
class Close:
    """Ends the connection after sending `final`; with `drain`, only once every pose is sent."""

    code: int
    reason: str = ""
    drain: bool = False
    final: str | None = None


class Outbox:
    def __init__(self, limit: int) -> None:
        self.limit = limit
        self.dropped = 0  # poses dropped so far
        self._control: deque[str] = deque()
        self._poses: deque[tuple[Pose, float]] = deque()
        self._unreported = 0
        self._close: Close | None = None
        self._wake = asyncio.Event()
        self.closed = asyncio.Event()  # set once a Close is queued

    @property
    def closing(self) -> bool:
        return self._close is not None

    @property
    def half_full(self) -> bool:
        """Half the pose bound is queued: time the sender had a turn (see Session._complete)."""
        return 2 * len(self._poses) >= self.limit

    def put_control(self, message: dict[str, object]) -> None:
        if len(self._control) >= CONTROL_LIMIT:
            raise ApiError(Code.OVERLOADED, "client is not reading its messages")
        self._control.append(json.dumps(message))
        self._wake.set()

    def put_poses(self, poses: list[Pose], stamp: float) -> int:
        """Queue one frame's poses, stamped with when its strides completed; returns how many
        older poses were dropped to stay within the bound.

        The bound is `limit` poses, or the frame's own count if larger: a client sending
        frames of many strides gets them in a burst, which is not being slow.
        """
        self._poses.extend((pose, stamp) for pose in poses)
        dropped = max(0, len(self._poses) - max(self.limit, len(poses)))
        for _ in range(dropped):
            self._poses.popleft()
        self.dropped += dropped
        self._unreported += dropped
        self._wake.set()
        return dropped

    def close(self, close: Close) -> None:
        if self._close is None or not close.drain:  # an immediate close overrides a draining one
            self._close = close
        self.closed.set()
        self._wake.set()

    def queued(self) -> list[Pose]:
        """Poses computed and not yet sent, oldest first."""
        return [pose for pose, _ in self._poses]

    async def get(self) -> str | tuple[str, float] | Close:
        """Next item to send: control text, (pose text, stride stamp), or the Close."""
        while True:
            if self._control:
                return self._control.popleft()
            if self._close is not None and not self._close.drain:
                return self._close
            if self._unreported:
                count, self._unreported = self._unreported, 0
                return messages.dropped(count, self.dropped)
            if self._poses:
                pose, stamp = self._poses.popleft()
                return messages.pose_text(pose), stamp
            if self._close is not None:
                return self._close
            self._wake.clear()
            await self._wake.wait()
