"""`ionet replay`: stream recordings to a running service and write the poses it returns."""

from __future__ import annotations

import argparse
import asyncio
import os
import re
import sys
import time
from collections.abc import AsyncIterable, AsyncIterator, Mapping
from pathlib import Path
from typing import Any, TextIO, cast
from urllib.parse import urlsplit

import numpy as np

from ionet.cli_errors import CommandError, read_recordings, refusal_hint
from ionet.core.recording import ATTACHMENTS
from ionet.pose_csv import COLUMNS, write_poses

try:
    from ionet_client import End, IonetError, StreamRefused, connect
except ModuleNotFoundError as err:  # the client is a distribution of its own
    raise CommandError(
        "ionet replay needs the Python client: pip install ./clients/python (ionet-client)"
    ) from err

PROGRESS_S = 2.0  # seconds between progress lines


def ws_url(text: str) -> str:
    """--url: a ws:// or wss:// URL with a host (http:// is the REST side of the service)."""
    parts = urlsplit(text)
    if parts.scheme not in ("ws", "wss") or not parts.netloc:
        hint = ""
        if parts.scheme in ("http", "https") and parts.netloc:
            hint = f"; the stream of that service is {'wss' if parts.scheme == 'https' else 'ws'}"
            hint += f"://{parts.netloc}"
        raise argparse.ArgumentTypeError(f"{text!r} is not a ws:// or wss:// URL{hint}")
    return text


def positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "replay",
        help="stream recordings to a running service and print its poses",
        description="Stream each recording under --data (OxIOD, ADVIO, RIDI, or user CSV/JSON) "
        f"over WebSocket and write one CSV row per pose: recording,{COLUMNS} (moving: 1, or 0 "
        "while the phone is held still).",
    )
    p.add_argument(
        "--url",
        type=ws_url,
        default="ws://127.0.0.1:8000",
        help="service base or stream URL, ws:// or wss://",
    )
    p.add_argument("--data", type=Path, required=True, help="a recording or a folder of them")
    p.add_argument("--realtime", action="store_true", help="pace frames by the device clock")
    p.add_argument("--binary", action="store_true", help="binary frames (IMU values float32)")
    p.add_argument(
        "--attachment",
        choices=["auto", *ATTACHMENTS],
        default="auto",
        help="detect the attachment (auto) or fix it",
    )
    p.add_argument("--frame", type=positive, default=10, help="samples per frame")
    p.add_argument("--out", type=Path, help="CSV file for the poses (default: stdout)")
    p.add_argument(
        "--device-id",
        help="stream every recording as this device, one after another (default: a device "
        "per recording, named after it); a --token is for one device",
    )
    p.add_argument(
        "--token",
        default=os.environ.get("IONET_TOKEN") or None,
        help="access token (`ionet token --device ID --scope stream`) for a service with "
        "IONET_AUTH_SECRET set (default: $IONET_TOKEN)",
    )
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
    device: str | None = None,
    token: str | None = None,
) -> End | None:
    """Stream rows [t, ax..gz] of one recording as `device` (default: named after it); write
    its poses; return the `end` summary."""
    client = await connect(
        url, device or device_id(name), attachment=attachment, binary=binary, token=token
    )
    duration = float(samples[-1, 0] - samples[0, 0])
    if not realtime:
        print(
            f"{name}: {duration:.0f} s of samples, sent as fast as the service takes them; it "
            "works a stream at its fair share (1.5x real time after a 5 s burst, by "
            "default), so this can take up to two thirds of that",
            file=sys.stderr,
        )
    async with client:
        messages = with_progress(client, name, duration)
        reader = asyncio.create_task(write_poses(messages, out, name, prefix=f"{name},"))
        start, t0 = time.monotonic(), float(samples[0, 0])
        for lo in range(0, len(samples), frame):
            chunk = samples[lo : lo + frame]
            if realtime:
                await asyncio.sleep(max(0.0, start + float(chunk[-1, 0]) - t0 - time.monotonic()))
            await client.send(chunk)
        await client.end()
        end = await reader
    return cast(End | None, end)


async def with_progress(
    messages: AsyncIterable[Mapping[str, Any]], name: str, duration_s: float
) -> AsyncIterator[Mapping[str, Any]]:
    """`messages`, with a progress line on stderr every PROGRESS_S: poses so far, how much of
    the recording they cover, and their rate."""
    count, first, started = 0, None, time.monotonic()
    shown = started
    async for msg in messages:
        if msg["type"] == "pose":
            count += 1
            first = msg["t"] if first is None else first
            if (now := time.monotonic()) - shown >= PROGRESS_S:
                shown = now
                print(
                    f"{name}: {count} poses, {msg['t'] - first:.0f} of {duration_s:.0f} s, "
                    f"{count / (now - started):.0f} poses/s",
                    file=sys.stderr,
                )
        yield msg


def run(args: argparse.Namespace) -> int:
    recordings = read_recordings(args.data)
    out = args.out.open("w") if args.out else sys.stdout
    try:
        out.write(f"recording,{COLUMNS}\n")
        for rec in recordings:
            samples = np.column_stack([rec.t, rec.imu])
            try:
                summary = asyncio.run(
                    replay(
                        args.url,
                        rec.name,
                        samples,
                        out,
                        args.attachment,
                        args.frame,
                        args.realtime,
                        args.binary,
                        args.device_id,
                        args.token,
                    )
                )
            except StreamRefused as err:
                raise CommandError(
                    f"the service refused {rec.name}: {err}{refusal_hint(err.code)}"
                ) from None
            except IonetError as err:
                raise CommandError(
                    f"{err}; is the service running (`ionet serve`) and --url right?"
                ) from None
            poses, dropped = (summary["poses"], summary["dropped_poses"]) if summary else (0, 0)
            print(f"{rec.name}: {poses} poses, {dropped} dropped", file=sys.stderr)
    finally:
        if args.out:
            out.close()
    return 0
