"""The pose rows `ionet replay` and `ionet bridge` write from a stream's messages.

Columns `t,x,y,psi,attachment,moving` (replay puts `recording` first): `moving` is 1, or 0
while the motion detector holds the phone still, a number like the columns before it, so
numeric readers (numpy, pandas) take it as is.
"""

from __future__ import annotations

import sys
from collections.abc import AsyncIterable, Mapping
from typing import Any, TextIO

COLUMNS = "t,x,y,psi,attachment,moving"  # the header; `moving` last, so older readers still fit


async def write_poses(
    messages: AsyncIterable[Mapping[str, Any]], out: TextIO, label: str, prefix: str = ""
) -> Mapping[str, Any] | None:
    """Each pose as a CSV row `prefix t,x,y,psi,attachment,moving`; errors and drop notices to
    stderr after `label`. Returns the `end` summary, None if the stream ended without one."""
    end = None
    async for msg in messages:
        if msg["type"] == "pose":
            moving = 1 if msg.get("moving", True) else 0  # a server from before the flag: 1
            out.write(f"{prefix}{msg['t']!r},{msg['x']!r},{msg['y']!r},{msg['psi']!r},"
                      f"{msg['attachment']},{moving}\n")  # fmt: skip
        elif msg["type"] == "end":
            end = msg
        elif msg["type"] in ("error", "dropped"):
            print(f"{label}: {msg}", file=sys.stderr)
    return end
