"""A bound on streams being opened at once: from the handshake to the first frame handled.

A burst of newcomers (60 clients each sending a 1 MiB frame at once) otherwise fills every
event-loop turn with their handshakes, their megabytes being read and their first frames:
turns of ~30 ms on a 2-vCPU box, and a pose needs three of them. Held back before the
handshake is answered, a client sends nothing yet (it waits for the 101), so a turn holds
the work of a few newcomers at most. Each holds its place `HOLD_S` at most, so that clients
that connect and send nothing delay others' connects by little.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable

OPENING = 4  # streams between their handshake and their first frame handled, at once
HOLD_S = 0.1  # the longest one keeps its place


class Openings:
    def __init__(self, places: int = OPENING, hold_s: float = HOLD_S) -> None:
        self._places = asyncio.Semaphore(places)
        self.hold_s = hold_s

    async def enter(self) -> Callable[[], None]:
        """Wait for a place; returns what gives it back (at the latest `hold_s` from now;
        calling it again does nothing)."""
        await self._places.acquire()
        held = True

        def leave() -> None:
            nonlocal held
            if held:
                held = False
                timer.cancel()
                self._places.release()

        timer = asyncio.get_running_loop().call_later(self.hold_s, leave)
        return leave
