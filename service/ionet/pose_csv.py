"""The pose rows `ionet replay` and `ionet bridge` write from a stream's messages.

Columns `t,x,y,psi,attachment,moving,cxx,cxy,cyy,sigma_heading,world` (replay puts
`recording` first): `moving` is 1, or 0 while the motion detector holds the phone still;
`cxx,cxy,cyy` the position's covariance (m^2) and `sigma_heading` (rad) of the pose filter;
`world` 1 once a fix put the poses in the world frame, 0 in the local one. Flags are numbers
like the columns before them, so numeric readers (numpy, pandas) take them as they are; a
server from before a field gives moving 1 and empty filter columns.
"""

from __future__ import annotations

import sys
from collections.abc import AsyncIterable, Mapping
from typing import Any, TextIO

# The header: new columns last, so older readers still fit.
COLUMNS = "t,x,y,psi,attachment,moving,cxx,cxy,cyy,sigma_heading,world"


async def write_poses(
    messages: AsyncIterable[Mapping[str, Any]], out: TextIO, label: str, prefix: str = ""
) -> Mapping[str, Any] | None:
    """Each pose as a CSV row `prefix` + COLUMNS; errors and drop notices to stderr after
    `label`. Returns the `end` summary, None if the stream ended without one."""
    end = None
    async for msg in messages:
        if msg["type"] == "pose":
            moving = 1 if msg.get("moving", True) else 0  # a server from before the flag: 1
            cov = ",".join(map(repr, msg["cov"])) if "cov" in msg else ",,"
            sigma = repr(msg["sigma_heading"]) if "sigma_heading" in msg else ""
            world = {"world": "1", "local": "0"}.get(msg.get("frame", ""), "")
            out.write(
                f"{prefix}{msg['t']!r},{msg['x']!r},{msg['y']!r},{msg['psi']!r},"
                f"{msg['attachment']},{moving},{cov},{sigma},{world}\n"
            )
        elif msg["type"] == "end":
            end = msg
        elif msg["type"] in ("error", "dropped"):
            print(f"{label}: {msg}", file=sys.stderr)
    return end
