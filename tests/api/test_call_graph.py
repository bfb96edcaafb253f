"""The arrows of a live stream's calls point one way, as the imports' do (test_layering).

A real uvicorn server runs in a thread of this process with a profile hook that records every
call from one `ionet` module into another; a WebSocket stream (hello, samples, a fix, end)
and Sensor Logger pushes (samples and a location entry) go through it. The module graph of
those calls must have no cycle (no callback into a room already left), and the transports
must drive sessions only through the stream face (`api.stream_face`).
"""

from __future__ import annotations

import asyncio
import inspect
import json
import sys
import threading
import time
from collections.abc import Iterator
from types import FrameType
from typing import Any

import httpx
import numpy as np
import pytest
import uvicorn
from websockets.asyncio.client import connect as ws_connect

from graphs import cycle_in
from ionet.api.app import create_app
from ionet.api.settings import Settings
from ionet.core.synthetic import synthesize
from server_process import HOST, free_port

TRANSPORTS = ("ionet.api.stream.route", "ionet.api.ingest.routes", "ionet.api.ingest.feed")
FACE = "ionet.api.stream_face"
# What a transport reaches only through the face (it may call its own admission turn, its
# send queue, auth and the wire's parsing directly).
BEHIND_THE_FACE = ("ionet.api.sessions.session", "ionet.api.service")


class Calls:
    """Caller module -> callee module of every call between two ionet modules, while on."""

    def __init__(self) -> None:
        self.edges: set[tuple[str, str]] = set()
        self.on = threading.Event()

    def hook(self, frame: FrameType, event: str, arg: object) -> None:
        if event != "call" or not self.on.is_set() or frame.f_back is None:
            return
        if frame.f_code.co_flags & inspect.CO_GENERATOR:
            return  # a generator handed on is iterated where it is used: data, not a call
        callee = frame.f_globals.get("__name__", "")
        caller = frame.f_back.f_globals.get("__name__", "")
        if callee != caller and callee.startswith("ionet.") and caller.startswith("ionet."):
            self.edges.add((caller, callee))


@pytest.fixture(scope="module")
def traced() -> Iterator[tuple[str, Calls]]:
    calls = Calls()
    port = free_port()
    settings = Settings(host=HOST, port=port, stream_rate=0, admit_load=0, log_level="warning")
    config = uvicorn.Config(create_app(settings), host=HOST, port=port, log_level="warning")
    server = uvicorn.Server(config)

    def serve() -> None:
        sys.setprofile(calls.hook)
        threading.setprofile(calls.hook)  # the model thread the server starts
        server.run()

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    url = f"http://{HOST}:{port}"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        try:
            if httpx.get(url + "/readyz", trust_env=False).status_code == 200:
                break
        except httpx.TransportError:
            pass
        time.sleep(0.1)
    else:
        pytest.fail("the in-process server did not become ready in 120 s")
    try:
        yield url, calls
    finally:
        threading.setprofile(None)
        server.should_exit = True
        thread.join(30)


async def _stream(url: str, rows: np.ndarray) -> list[dict[str, Any]]:
    got = []
    async with ws_connect(url.replace("http", "ws") + "/v1/stream?device_id=graph-ws") as ws:
        await ws.send(json.dumps({"type": "hello", "attachment": "handheld"}))
        for seq, lo in enumerate(range(0, len(rows), 50)):
            imu = {"type": "imu", "seq": seq, "samples": rows[lo : lo + 50].tolist()}
            await ws.send(json.dumps(imu))
        await ws.send(json.dumps({"type": "fix", "t": 3.0, "x": 1.0, "y": 2.0, "sigma_m": 3.0}))
        await ws.send(json.dumps({"type": "end"}))
        async for text in ws:
            got.append(json.loads(text))
    return got


def _push(rows: np.ndarray, session: str) -> dict[str, Any]:
    ns = (rows[:, 0] * 1e9).astype(np.int64).tolist()

    def entries(name: str, cols: slice) -> list[dict[str, Any]]:
        values = rows[:, cols].tolist()
        return [
            {"name": name, "time": t, "values": dict(zip("xyz", v, strict=True))}
            for t, v in zip(ns, values, strict=True)
        ]

    where = {"latitude": 51.75, "longitude": -1.25, "horizontalAccuracy": 5.0}
    location = {"name": "location", "time": ns[len(ns) // 2], "values": where}
    payload = entries("totalacceleration", slice(1, 4)) + entries("gyroscope", slice(4, 7))
    return {
        "messageId": session,
        "sessionId": session,
        "deviceId": "graph-app",
        "payload": [*payload, location],
    }


def test_a_stream_and_a_push_call_one_way_through_the_face(traced: tuple[str, Calls]) -> None:
    url, calls = traced
    rec = synthesize("handheld", 6.0, seed=1)
    rows = np.column_stack([rec.t, rec.imu])
    calls.on.set()
    try:
        got = asyncio.run(_stream(url, rows))
        for session in ("rec-1", "rec-2"):  # the second closes the first's feed: its end
            push = _push(rows, session)
            r = httpx.post(url + "/v1/ingest/sensor-logger", json=push, trust_env=False)
            assert r.status_code == 200, r.text
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            poses = httpx.get(url + "/v1/devices/graph-app/poses", trust_env=False).json()
            if len(poses.get("poses", [])) >= 50:
                break
            time.sleep(0.2)
    finally:
        calls.on.clear()
    assert sum(m["type"] == "pose" for m in got) >= 50, got[:3]
    assert len(poses["poses"]) >= 50, poses
    edges = calls.edges
    assert {(t, FACE) for t in TRANSPORTS[::2]} <= edges  # both transports use the face
    graph: dict[str, set[str]] = {}
    for caller, callee in edges:
        graph.setdefault(caller, set()).add(callee)
    ring = cycle_in(graph)
    assert ring is None, f"a call back into a module already left: {ring}"
    direct = sorted((a, b) for a, b in edges if a in TRANSPORTS and b in BEHIND_THE_FACE)
    assert not direct, f"transports driving sessions past the face: {direct}"
