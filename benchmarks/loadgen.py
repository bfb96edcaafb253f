"""Load generator process: simulated phones streaming IMU frames in real time over WebSockets.

One asyncio loop drives all of this process's devices: each sends a 10-sample binary frame every
0.1 s (100 Hz), the devices' phases spread evenly over the 0.1 s period as unsynchronised
phones would be. The frame whose first sample is stride k's last one completes that stride, so
its send time is matched with the pose whose `t` is that sample's time; latency is the pose's
arrival minus that send. A device with `speed` k sends its frames k times as fast (a replay,
or a careless client), on a task of its own so that its back-pressure holds up no other
device. Devices the server refuses are counted with the time the refusal took. `attacks`
open extra connections that each send one hostile frame (`benchmarks.overload`). Figures are
given per device `tag`. Run by `benchmarks.stream_load`, one process or several:

    python -m benchmarks.loadgen CONFIG.json
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import resource
import sys
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ionet.api.wire import layout

RATE_HZ = 100
FRAME = 10  # samples per frame
PERIOD = FRAME / RATE_HZ  # 0.1 s: one frame, one stride
DEVICE_T0 = 1000.0  # device clock at a stream's first sample (plus the device's `clock_s`)
SLOT = 0.002  # send-schedule granularity [s]: at most 50 wake-ups per 0.1 s period


@dataclass
class Device:
    id: str
    records: np.ndarray  # layout.RECORD [frames * FRAME]
    phase: float
    sent: np.ndarray  # monotonic send time per frame (NaN: not sent)
    received: np.ndarray  # monotonic pose arrival per frame (NaN: none)
    blob: bytes = b""  # every binary frame of `records`, sliced per frame
    speed: float = 1.0
    tag: str = "device"
    ws: object | None = None
    errors: Counter[str] = field(default_factory=Counter)
    closed: str = ""
    unmatched: int = 0
    refused: str = ""  # the error code of a refusal at connect
    refused_after: float = 0.0  # seconds from connecting to the refusal


def device_records(source: np.ndarray, offset: int, n_samples: int, t0: float) -> np.ndarray:
    """`n_samples` records on a uniform 100 Hz clock, values from `source` (wrapping round)."""
    rec = np.zeros(n_samples, layout.RECORD)
    rec["t"] = t0 + np.arange(n_samples) / RATE_HZ
    idx = (offset + np.arange(n_samples)) % len(source)
    rec["imu"] = source[idx]
    return rec


_FRAME_BYTES = layout.frame_dtype(FRAME).itemsize


def frame_blob(records: np.ndarray) -> bytes:
    """Every frame of `records` (seq 0, 1, ...) serialised once, before the clock starts."""
    return layout.frames(0, records["t"], records["imu"], FRAME).tobytes()


def frame_bytes(dev: Device, k: int) -> bytes:
    """Binary frame k: a slice of the pre-serialised frames."""
    return dev.blob[k * _FRAME_BYTES : (k + 1) * _FRAME_BYTES]


async def _receive(dev: Device) -> None:
    from websockets.exceptions import ConnectionClosed

    assert dev.ws is not None
    received, n = dev.received, len(dev.received)
    try:
        async for raw in dev.ws:  # type: ignore[attr-defined]
            now = time.monotonic()
            msg = json.loads(raw)
            kind = msg.get("type")
            if kind == "pose":
                k = round((msg["t"] - dev.records["t"][0]) * RATE_HZ / FRAME)
                if 0 <= k < n and np.isnan(received[k]):
                    received[k] = now
                else:
                    dev.unmatched += 1
            elif kind == "error":
                dev.errors[str(msg.get("code"))] += 1
    except ConnectionClosed as err:
        dev.closed = f"{err.rcvd.code if err.rcvd else '-'} {err.rcvd.reason if err.rcvd else ''}"


async def _connect(url: str):  # type: ignore[no-untyped-def]
    from websockets.asyncio.client import connect

    return await connect(
        url,
        compression=None,
        proxy=None,
        open_timeout=30,
        ping_interval=None,
        close_timeout=5,
        max_queue=None,
    )


async def _open(url: str, dev: Device, hello: dict, gate: asyncio.Semaphore) -> None:
    from websockets.exceptions import ConnectionClosed

    async with gate:
        start = time.monotonic()
        ws = await _connect(f"{url}?device_id={dev.id}")
    with contextlib.suppress(ConnectionClosed):  # a refusal may come before the hello
        await ws.send(json.dumps(hello))
    reply = json.loads(await asyncio.wait_for(ws.recv(), 30))
    if reply.get("type") == "error":  # refused at admission: counted, not streamed
        dev.refused, dev.refused_after = str(reply.get("code")), time.monotonic() - start
        await ws.close()
        return
    if reply.get("type") != "ready":
        raise RuntimeError(f"{dev.id}: expected a ready message, got {reply}")
    dev.ws = ws


async def _send_fast(dev: Device, t0: float, n_frames: int) -> None:
    """A device sending `speed` times real time, as far as the server reads it."""
    for k in range(n_frames):
        delay = t0 + dev.phase + k * PERIOD / dev.speed - time.monotonic()
        if delay > 0:
            await asyncio.sleep(delay)
        if dev.closed or dev.ws is None:
            return
        dev.sent[k] = time.monotonic()
        try:
            await dev.ws.send(frame_bytes(dev, k))  # type: ignore[attr-defined]
        except Exception as err:
            dev.closed = dev.closed or repr(err)
            return


async def _attack(url: str, spec: dict, t0: float, until: float, out: dict) -> None:
    """One connection that sends `spec["frame"]` (hex) at t0 + at_s and reads what comes
    back until `until`; the messages by type (errors by code) and the close code."""
    await asyncio.sleep(max(0.0, t0 + float(spec["at_s"]) - time.monotonic()))
    ws = await _connect(f"{url}?device_id={spec['id']}")
    await ws.send(json.dumps({"type": "hello"}))
    await ws.recv()
    await ws.send(bytes.fromhex(spec["frame"]))
    codes: Counter[str] = Counter()
    with contextlib.suppress(Exception):
        async with asyncio.timeout(max(0.0, until - time.monotonic())):
            async for raw in ws:
                msg = json.loads(raw)
                codes[str(msg.get("code", msg.get("type")))] += 1
    await ws.close()
    out[spec["id"]] = {"close": ws.close_code, "messages": dict(codes)}


async def _send_all(devices: list[Device], t0: float, n_frames: int) -> np.ndarray:
    """Send every real-time device's frames on schedule; returns how late each send was [s]."""
    order = sorted((d for d in devices if d.speed == 1.0), key=lambda d: d.phase)
    lag = np.full((len(order), n_frames), np.nan)
    for k in range(n_frames):
        for j, dev in enumerate(order):
            due = t0 + dev.phase + k * PERIOD
            delay = due - time.monotonic()
            if delay > SLOT:  # frames due within one slot go out together: fewer wake-ups
                await asyncio.sleep(delay)
            if dev.closed or dev.ws is None:
                continue
            now = time.monotonic()
            dev.sent[k] = now
            lag[j, k] = now - due
            try:
                await dev.ws.send(frame_bytes(dev, k))  # type: ignore[attr-defined]
            except Exception as err:  # the connection went: counted, the others go on
                dev.closed = dev.closed or repr(err)
    return lag


async def run(config: dict) -> dict:
    sources = np.load(config["sources"])
    srcs = [sources[k] for k in sorted(sources.files)]
    t0 = float(config["t0"])
    warmup, measure = float(config["warmup_s"]), float(config["measure_s"])
    n_frames = int(np.ceil((warmup + measure + 1.0) / PERIOD))
    devices = []
    for spec in config["devices"]:
        src = srcs[spec["source"] % len(srcs)]
        speed = float(spec.get("speed", 1.0))
        n = int(n_frames * speed)
        devices.append(
            Device(
                # Phones' clocks differ: each device starts at a time of its own.
                spec["id"],
                device_records(
                    src, int(spec["offset"]), n * FRAME, DEVICE_T0 + float(spec.get("clock_s", 0.0))
                ),
                float(spec["phase"]),
                np.full(n, np.nan),
                np.full(n, np.nan),
                speed=speed,
                tag=spec.get("tag", "device"),
            )
        )
        devices[-1].blob = frame_blob(devices[-1].records)
    hello = {"type": "hello", "attachment": config.get("attachment", "auto")}
    gate = asyncio.Semaphore(32)
    await asyncio.wait_for(
        asyncio.gather(*(_open(config["url"], d, hello, gate) for d in devices)),
        max(5.0, t0 - time.monotonic()),
    )
    receivers = [asyncio.create_task(_receive(d)) for d in devices if d.ws is not None]
    fast = [asyncio.create_task(_send_fast(d, t0, len(d.sent))) for d in devices if d.speed != 1]
    attacked: dict = {}
    until = t0 + warmup + measure
    attacks = [
        asyncio.create_task(_attack(config["url"], a, t0, until, attacked))
        for a in config.get("attacks", [])
    ]
    lag = await _send_all(devices, t0, n_frames)
    for task in fast:
        task.cancel()
    if attacks:
        await asyncio.wait(attacks, timeout=10)
    await asyncio.sleep(1.0)  # the last poses
    await asyncio.gather(
        *(d.ws.close() for d in devices if d.ws is not None),  # type: ignore[attr-defined]
        return_exceptions=True,
    )
    await asyncio.wait(receivers, timeout=10)

    lo, hi = t0 + warmup, t0 + warmup + measure
    usage = resource.getrusage(resource.RUSAGE_SELF)
    lag_in = lag[:, int(warmup / PERIOD) :]
    tags = sorted({d.tag for d in devices})
    return {
        "by_tag": {
            tag: _figures([d for d in devices if d.tag == tag], lo, hi, measure) for tag in tags
        },
        "attacks": attacked,
        "send_lag_p99": float(np.nanpercentile(lag_in, 99)) if np.isfinite(lag_in).any() else 0,
        "send_lag_max": float(np.nanmax(lag_in)) if np.isfinite(lag_in).any() else 0.0,
        "cpu_s": usage.ru_utime + usage.ru_stime,
    }


def _figures(devices: list[Device], lo: float, hi: float, measure: float) -> dict:
    """Rates and latencies in the measured window [lo, hi) of the admitted `devices`."""
    rates, latencies, lost, expected = [], [], 0, 0
    admitted = [d for d in devices if not d.refused]
    for d in admitted:
        in_window = (d.received >= lo) & (d.received < hi)
        rates.append(float(np.count_nonzero(in_window)) / measure)
        sent_in = (d.sent >= lo) & (d.sent < hi)
        sent_in[0] = False  # the first frame completes no stride
        lat = d.received[sent_in] - d.sent[sent_in]
        lost += int(np.count_nonzero(np.isnan(lat)))
        expected += len(lat)
        latencies.append(lat[~np.isnan(lat)])
    errors: Counter[str] = Counter()
    for d in admitted:
        errors.update(d.errors)
    refused = [d for d in devices if d.refused]
    return {
        "rates": rates,
        "latencies": np.concatenate(latencies).tolist() if latencies else [],
        "lost": lost,
        "expected": expected,
        "unmatched": sum(d.unmatched for d in admitted),
        "closed": sum(1 for d in admitted if d.closed),
        "close_reasons": dict(Counter(d.closed[:80] for d in admitted if d.closed)),
        "errors": dict(errors),
        "refused": dict(Counter(d.refused for d in refused)),
        "refused_after_max": max((d.refused_after for d in refused), default=0.0),
    }


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        print("usage: python -m benchmarks.loadgen CONFIG.json", file=sys.stderr)
        return 2
    config = json.loads(Path(argv[0]).read_text())
    try:
        import uvloop  # optional: a faster event loop where installed
    except ImportError:
        result = asyncio.run(run(config))
    else:  # pragma: no cover - depends on the environment
        result = uvloop.run(run(config))
    Path(config["result"]).write_text(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
