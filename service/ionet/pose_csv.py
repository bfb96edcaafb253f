"""The pose rows `ionet replay` and `ionet bridge` write from a stream's messages."""

from __future__ import annotations

import sys
from collections.abc import AsyncIterable, Mapping
from typing import Any, TextIO


async def write_poses(
    messages: AsyncIterable[Mapping[str, Any]], out: TextIO, label: str, prefix: str = ""
) -> Mapping[str, Any] | None:
    """Each pose as a CSV row `prefix t,x,y,psi,attachment`; errors and drop notices to stderr
    after `label`. Returns the `end` summary, None if the stream ended without one."""
    end = None
    async for msg in messages:
        if msg["type"] == "pose":
            out.write(f"{prefix}{msg['t']!r},{msg['x']!r},{msg['y']!r},{msg['psi']!r},"
                      f"{msg['attachment']}\n")  # fmt: skip
        elif msg["type"] == "end":
            end = msg
        elif msg["type"] in ("error", "dropped"):
            print(f"{label}: {msg}", file=sys.stderr)
    return end
