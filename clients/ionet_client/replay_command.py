"""`ionet replay`: stream recordings to a running service and write the poses it returns."""

from __future__ import annotations

import argparse
import asyncio
import re
import sys
import time
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from ionet_client.stream import connect


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "replay",
        help="stream recordings to a running service and print its poses",
        description="Stream each recording under --data (OxIOD, ADVIO, RIDI, or user CSV/JSON) "
        "over WebSocket and write one CSV row per pose: recording,t,x,y,psi,attachment.",
    )
    p.add_argument("--url", default="ws://127.0.0.1:8000", help="service base or stream URL")
    p.add_argument("--data", type=Path, required=True, help="a recording or a folder of them")
    p.add_argument("--realtime", action="store_true", help="pace frames by the device clock")
    p.add_argument("--binary", action="store_true", help="binary frames (IMU values float32)")
    p.add_argument("--attachment", default="auto", help='"auto" (default) or an attachment')
    p.add_argument("--frame", type=int, default=10, help="samples per frame (default 10)")
    p.add_argument("--out", type=Path, help="CSV file for the poses (default: stdout)")
    p.set_defaults(run=run)


def device_id(name: str) -> str:
    """A valid device id (1-64 of [A-Za-z0-9_.-]) from a recording's name."""
    return (re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_") or "replay")[-64:]


async def replay(
    url: str,
    name: str,
    samples: np.ndarray,
    out: TextIO,
    attachment: str = "auto",
    frame: int = 10,
    realtime: bool = False,
    binary: bool = False,
) -> dict[str, Any]:
    """Stream rows [t, ax..gz] of one recording; write its poses; return the `end` summary."""
    client = await connect(url, device_id(name), attachment=attachment, binary=binary)
    summary: dict[str, Any] = {}

    async def receive() -> None:
        async for msg in client:
            if msg["type"] == "pose":
                out.write(f"{name},{msg['t']!r},{msg['x']!r},{msg['y']!r},{msg['psi']!r},"
                          f"{msg['attachment']}\n")  # fmt: skip
            elif msg["type"] == "end":
                summary.update(msg)
            elif msg["type"] in ("error", "dropped"):
                print(f"{name}: {msg}", file=sys.stderr)

    async with client:
        reader = asyncio.create_task(receive())
        start, t0 = time.monotonic(), float(samples[0, 0])
        for lo in range(0, len(samples), frame):
            chunk = samples[lo : lo + frame]
            if realtime:
                await asyncio.sleep(max(0.0, start + float(chunk[-1, 0]) - t0 - time.monotonic()))
            await client.send(chunk)
        await client.end()
        await reader
    return summary


def run(args: argparse.Namespace) -> int:
    from ionet.core.readers import find_recordings

    recordings = find_recordings(args.data)
    if not recordings:
        print(f"no recordings under {args.data}", file=sys.stderr)
        return 1
    out = args.out.open("w") if args.out else sys.stdout
    try:
        out.write("recording,t,x,y,psi,attachment\n")
        for rec in recordings:
            samples = np.column_stack([rec.t, rec.imu])
            summary = asyncio.run(
                replay(args.url, rec.name, samples, out, args.attachment, args.frame,
                       args.realtime, args.binary)
            )  # fmt: skip
            print(f"{rec.name}: {summary.get('poses', 0)} poses, "
                  f"{summary.get('dropped_poses', 0)} dropped", file=sys.stderr)  # fmt: skip
    finally:
        if args.out:
            out.close()
    return 0
