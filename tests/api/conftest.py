"""A real `ionet serve` process on a free port, shared by the API tests, and stream helpers."""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import json
import os
import signal
import socket
import subprocess
import sys
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
from prometheus_client.parser import text_string_to_metric_families
from websockets.asyncio.client import connect as ws_connect
from websockets.exceptions import ConnectionClosed

from ionet.core.synthetic import synthesize
from ionet_client import StreamClient, connect
from server_process import ROOT, child_env, free_port, ionet_serve, running

# Small limits so that every limit is cheap to hit; a 20 ms deadline makes batches across
# devices dependable on a loaded 2-core machine.
SERVER_ENV = {
    "IONET_BATCH_SIZE": "8",
    "IONET_BATCH_DEADLINE_MS": "20",
    "IONET_SEND_QUEUE": "8",
    "IONET_WS_SEND_BUFFER_BYTES": "8192",
    "IONET_MAX_FRAME_BYTES": "65536",
    "IONET_MAX_BODY_BYTES": "4000000",
    "IONET_MAX_REST_SAMPLES": "20000",
    "IONET_LOG_LEVEL": "warning",
    # Tests replay recordings much faster than real time; test_fairness runs the default.
    "IONET_STREAM_RATE": "0",
}


@dataclass
class Server:
    http: str
    ws: str
    log: Path
    pid: int = 0
    killed: bool = False

    def kill(self) -> None:
        """kill -9: the process gets no chance to drain or checkpoint."""
        os.kill(self.pid, signal.SIGKILL)
        self.killed = True

    def get(self, path: str) -> httpx.Response:
        return httpx.get(self.http + path, timeout=10.0, trust_env=False)

    def post(self, path: str, **kwargs: Any) -> httpx.Response:
        return httpx.post(self.http + path, timeout=60.0, trust_env=False, **kwargs)

    def metrics(self) -> dict[tuple[str, tuple[tuple[str, str], ...]], float]:
        """Every sample of /metrics keyed by (name, sorted labels)."""
        out = {}
        for family in text_string_to_metric_families(self.get("/metrics").text):
            for s in family.samples:
                out[(s.name, tuple(sorted(s.labels.items())))] = s.value
        return out

    def metric(self, name: str, **labels: str) -> float:
        return self.metrics().get((name, tuple(sorted(labels.items()))), 0.0)


def tiny_receive_buffer(server: Server) -> socket.socket:
    """A socket connected to `server` that buffers only a few KiB it has not read.

    The size must be set before connecting: it bounds the TCP window offered in the SYN.
    """
    sock = socket.socket()
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    host, port = server.http.removeprefix("http://").split(":")
    sock.connect((host, int(port)))
    return sock


@contextlib.contextmanager
def serve(
    log: Path,
    *args: str,
    ready: str = "/readyz",
    env: dict[str, str] | None = None,
    port: int | None = None,
) -> Iterator[Server]:
    """`ionet serve ARGS` on `port` (default a free one) until `ready` answers 200; stopped
    with SIGTERM."""
    port = port or free_port()
    http = f"http://127.0.0.1:{port}"
    env = child_env({**SERVER_ENV, **(env or {})})
    with running(ionet_serve(port, *args), log, http + ready, env) as proc:
        srv = Server(http, f"ws://127.0.0.1:{port}", log, proc.pid)
        yield srv
    # uvicorn re-raises SIGTERM after its graceful shutdown, hence -15 rather than 0.
    allowed = (0, -15, -signal.SIGKILL) if srv.killed else (0, -15)
    assert proc.returncode in allowed, f"ionet serve exited {proc.returncode}"


@pytest.fixture(scope="session")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    with serve(tmp_path_factory.mktemp("server") / "ionet.log") as srv:
        yield srv
    assert "Traceback" not in srv.log.read_text(), srv.log.read_text()


@pytest.fixture(scope="session")
def models(server: Server) -> list[dict[str, str]]:
    """Attachment -> model, as the service announces them (from a `ready` message)."""

    async def ask() -> list[dict[str, str]]:
        client = await connect(server.ws, "models-probe")
        await client.close()
        return list(client.ready["models"])

    return asyncio.run(ask())


def replay(
    url: str,
    rows: np.ndarray,
    folder: Path,
    *args: str,
    timeout: float = 60.0,
    env: dict[str, str] | None = None,
) -> subprocess.CompletedProcess[str]:
    """`ionet replay --url URL --data folder/walk.csv ARGS`, as a user runs it: the rows
    written there first at full precision (the recording is named user/walk)."""
    data = folder / "walk.csv"
    np.savetxt(data, rows, delimiter=",", fmt="%.17g", header="t,ax,ay,az,gx,gy,gz", comments="")
    cmd = [sys.executable, "-m", "ionet.cli", "replay", "--url", url, "--data", str(data), *args]
    return subprocess.run(
        cmd, cwd=ROOT, capture_output=True, text=True, timeout=timeout, env=child_env(env)
    )


def walk(attachment: str = "handheld", seconds: float = 10.0, seed: int = 0) -> np.ndarray:
    """Rows [t, ax..gz] of a synthetic walk on an exact 100 Hz grid."""
    rec = synthesize(attachment, seconds, seed)
    return np.column_stack([rec.t, rec.imu])


STALL_S = 2.0  # longest wait for a pose before the stream helper sends on regardless


@dataclass
class Streamed:
    poses: list[dict[str, Any]] = field(default_factory=list)
    errors: list[dict[str, Any]] = field(default_factory=list)
    dropped: list[dict[str, Any]] = field(default_factory=list)
    end: dict[str, Any] = field(default_factory=dict)


async def collect(client: StreamClient) -> tuple[list[dict], list[dict], dict]:
    """Poses, `dropped` notices and the `end` summary, read as fast as they come."""
    poses, dropped, end = [], [], {}
    async for msg in client:
        if msg["type"] == "pose":
            poses.append(msg)
        elif msg["type"] == "dropped":
            dropped.append(msg)
        elif msg["type"] == "end":
            end = dict(msg)
    return poses, dropped, end


async def stream(
    server: Server,
    samples: np.ndarray,
    device_id: str = "dev",
    attachment: str = "auto",
    binary: bool = False,
    frames: list[int] | None = None,
) -> Streamed:
    """Stream `samples` (frames of 10, or the given sizes); collect all that comes back.

    Like a well-behaved phone, the next frame goes only once the poses of the strides already
    sent have arrived (or after `STALL_S` without one), so no pose is dropped because a test
    sent faster than it read on a loaded machine. Samples are taken as 100 Hz from the first.
    """
    client = await connect(server.ws, device_id, attachment=attachment, binary=binary)
    got = Streamed()
    arrived = asyncio.Event()

    async def receive() -> None:
        async for msg in client:
            kind = msg["type"]
            if kind == "pose":
                got.poses.append(msg)
                arrived.set()
            elif kind == "error":
                got.errors.append(msg)
            elif kind == "dropped":
                got.dropped.append(msg)
            elif kind == "end":
                got.end = msg

    reader = asyncio.create_task(receive())
    bounds = np.cumsum([0, *(frames or [10] * (-(-len(samples) // 10)))])
    for lo, hi in itertools.pairwise(bounds):
        await client.send(samples[lo:hi])
        while len(got.poses) < (min(hi, len(samples)) - 1) // 10:
            arrived.clear()
            try:
                await asyncio.wait_for(arrived.wait(), STALL_S)
            except TimeoutError:
                break
    await client.end()
    await asyncio.wait_for(reader, 60)
    return got


async def closing(url: str, *sent: str | bytes) -> tuple[list[dict], int, str]:
    """Messages received until the server closes, and the close code and reason."""
    async with ws_connect(url, max_size=None) as ws:
        for raw in sent:
            await ws.send(raw)
        got = []
        with pytest.raises(ConnectionClosed):
            while True:
                got.append(json.loads(await ws.recv()))
        assert ws.close_code is not None
        return got, ws.close_code, ws.close_reason or ""
