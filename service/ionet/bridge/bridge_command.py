"""`ionet bridge sensorserver ws://PHONE:8080`: the SensorServer app's sensors -> ionet.

Connects to the app, asks for the accelerometer and the gyroscope, merges them onto the
accelerometer's times and streams them to the service as one device; writes the poses as CSV
(ionet.pose_csv.COLUMNS). Runs until the app closes the connection or
Ctrl-C, then ends the stream (every pose, then the summary).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import os
import sys
from collections.abc import Iterator
from typing import TextIO, cast

import numpy as np
from websockets.asyncio.client import ClientConnection
from websockets.asyncio.client import connect as ws_connect
from websockets.exceptions import ConnectionClosed, InvalidHandshake

from ionet.bridge.sensorserver import CLOSES, EventError, Merger, sensors_url
from ionet.cli_errors import CommandError, refusal_hint
from ionet.pose_csv import COLUMNS, write_poses
from ionet_client import End, IonetError, StreamClient, StreamRefused, connect

FRAME = 10  # rows per frame: one stride
RATE_CHECK_S = 3.0  # device time after which a low sampling rate is reported
LOW_RATE_HZ = 50.0


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "bridge",
        help="stream a phone app's sensors (SensorServer) to the service",
        description=__doc__,
    )
    p.add_argument("app", choices=["sensorserver"], help="the app on the phone")
    p.add_argument("phone", help="the app's address, e.g. ws://192.168.1.30:8080")
    p.add_argument("--url", default="ws://127.0.0.1:8000", help="the ionet service")
    p.add_argument("--device-id", default="sensorserver", help="device id at the service")
    p.add_argument("--attachment", default="auto", help="auto (detect it) or an attachment")
    p.add_argument("--out", help="CSV file for the poses (default: stdout)")
    p.add_argument(
        "--token",
        default=os.environ.get("IONET_TOKEN") or None,
        help="access token for --device-id (`ionet token --device ID --scope stream`) for a "
        "service with IONET_AUTH_SECRET set (default: $IONET_TOKEN)",
    )
    p.set_defaults(run=run)


def _rate_warning(rows_seen: int, span_s: float) -> str | None:
    rate = (rows_seen - 1) / span_s if span_s > 0 else 0.0
    if rate >= LOW_RATE_HZ:
        return None
    return (
        f"SensorServer sends {rate:.0f} Hz; set its Sampling Rate to 10000 µs (100 Hz) "
        "in the app's settings"
    )


def _unreachable(phone: str, err: Exception) -> CommandError:
    """The app cannot be reached: most often a wrong address or port, or its server not
    started (docs/phone.md, SensorServer)."""
    errno = getattr(err, "errno", None)
    why = os.strerror(errno) if errno else (str(err) or type(err).__name__)
    return CommandError(
        f"cannot reach SensorServer at {phone} ({why}): check the address and port the app "
        "shows once its server is started, and that the phone is on this network "
        "(docs/phone.md#sensorserver-android)"
    )


async def open_app(phone: str) -> ClientConnection:
    """The app's sensor socket, asking for the accelerometer and the gyroscope."""
    try:
        url = sensors_url(phone)
    except ValueError as err:
        raise CommandError(str(err)) from None
    try:
        return await ws_connect(url, max_size=None, proxy=None)
    except (OSError, TimeoutError, InvalidHandshake) as err:
        raise _unreachable(phone, err) from None


async def open_service(
    url: str, device_id: str, attachment: str, token: str | None
) -> StreamClient:
    try:
        return await connect(url, device_id, attachment=attachment, token=token)
    except ValueError as err:  # not a ws:// or wss:// URL
        raise CommandError(f"--url: {err}") from None
    except StreamRefused as err:
        raise CommandError(
            f"the service refused the stream: {err}{refusal_hint(err.code)}"
        ) from None
    except IonetError as err:
        raise CommandError(
            f"{err}; is the service running (`ionet serve`) and --url right?"
        ) from None


@contextlib.contextmanager
def output(path: str | None) -> Iterator[TextIO]:
    if path is None:
        yield sys.stdout
        return
    with open(path, "w") as out:
        yield out


async def bridge(
    phone: str,
    url: str,
    device_id: str,
    attachment: str,
    out_path: str | None,
    token: str | None = None,
) -> dict[str, object]:
    """Forward until the phone closes; returns the service's `end` summary. Both ends are
    connected before anything is written, so a mistake in either is all the output."""
    async with await open_app(phone) as app:
        client = await open_service(url, device_id, attachment, token)
        async with client:
            with output(out_path) as out:
                out.write(f"{COLUMNS}\n")
                end = await forward(app, client, out)
    return dict(end or {})


async def forward(app: ClientConnection, client: StreamClient, out: TextIO) -> End | None:
    """The app's events as frames to the service until the app closes; its poses to `out`."""
    merger, pending, seen, warned = Merger(), np.zeros((0, 7)), 0, False
    reader = asyncio.create_task(write_poses(client, out, "ionet bridge"))
    try:
        with contextlib.suppress(ConnectionClosed):
            async for message in app:
                try:
                    rows = merger.add(message)
                except EventError as err:
                    print(f"ionet bridge: skipped {err}", file=sys.stderr)
                    continue
                pending = np.vstack([pending, rows])
                seen += len(rows)
                while len(pending) >= FRAME:
                    await client.send(pending[:FRAME])
                    pending = pending[FRAME:]
                span = float(rows[-1, 0]) if len(rows) else 0.0  # since the first
                if not warned and span > RATE_CHECK_S:
                    warned = True
                    if (text := _rate_warning(seen, span)) is not None:
                        print(f"ionet bridge: {text}", file=sys.stderr)
        code = app.close_code
        if code in CLOSES:
            raise CommandError(f"SensorServer closed ({code}): {CLOSES[code]}")
    finally:
        rest = np.vstack([pending, merger.flush()])
        if len(rest):
            await client.send(rest)
        await client.end()
        end = await asyncio.wait_for(reader, 60)
    return cast(End | None, end)


def run(args: argparse.Namespace) -> int:
    try:
        summary = asyncio.run(
            bridge(args.phone, args.url, args.device_id, args.attachment, args.out, args.token)
        )
    # Either end going away while streaming: the phone (its network) or the service.
    except (OSError, InvalidHandshake, IonetError) as err:
        raise CommandError(str(err)) from None
    print(
        f"ionet bridge: {summary.get('poses', 0)} poses, {summary.get('dropped_poses', 0)} dropped",
        file=sys.stderr,
    )
    return 0
