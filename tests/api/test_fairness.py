"""Fair shares and back-pressure on a real server: a fast sender is slowed, not dropped; a
busy connection is not mistaken for a dead one by the keep-alive, a silent one still is."""

from __future__ import annotations

import asyncio
import json
import time
from collections.abc import Iterator

import pytest
from websockets.asyncio.client import connect as ws_connect
from websockets.exceptions import ConnectionClosed

from conftest import Server, collect, serve, walk
from ionet_client import connect
from ionet_client.wire import binary_frame

BURST = 10
# Pings every 0.5 s with a 1 s timeout: without a patient keep-alive, any connection whose
# pong is 1.5 s late is closed (1011).
ENV = {
    "IONET_STREAM_RATE": "10",  # 100 windows a second: short tests
    "IONET_STREAM_BURST_WINDOWS": str(BURST),
    "IONET_WS_PING_INTERVAL_S": "0.5",
    "IONET_WS_PING_TIMEOUT_S": "1",
    "IONET_WS_SEND_BUFFER_BYTES": "4096",
}


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    with serve(tmp_path_factory.mktemp("fair") / "ionet.log", env=ENV) as srv:
        yield srv
    assert "Traceback" not in srv.log.read_text(), srv.log.read_text()


def test_a_fast_sender_is_slowed_to_its_share_and_loses_nothing(server: Server) -> None:
    rows = walk("handheld", 60.0, seed=1)  # 600 strides

    async def go() -> tuple[float, list[dict], list[dict], dict]:
        client = await connect(server.ws, "fast", binary=True)
        reader = asyncio.create_task(collect(client))
        start = time.monotonic()
        for lo in range(0, len(rows), 100):  # 10 strides a frame, as fast as the socket takes
            await client.send(rows[lo : lo + 100])
        await client.end()
        poses, dropped, end = await asyncio.wait_for(reader, 60)
        return time.monotonic() - start, poses, dropped, end

    before = server.metric("ionet_stream_throttled_seconds_total")
    took, poses, dropped, end = asyncio.run(go())
    share = 10 * 10  # windows a second
    assert took >= (600 - BURST) / share * 0.9  # held to its share, not served at full speed
    assert len(poses) == end["poses"] == 600 and not dropped and end["dropped_poses"] == 0
    assert server.metric("ionet_stream_throttled_seconds_total") - before > 3.0


def test_a_peer_that_reads_nothing_while_it_sends_is_not_closed(server: Server) -> None:
    """Its pongs are seconds late, behind the poses it has not read. (Its `dropped` notices,
    once its buffers are full, are test_load's slow consumer: here the buffers are the
    kernel's defaults, as tiny ones on loopback make the kernel drop segments and back off
    for seconds, stalling the frames too.)"""
    rows = walk("pocket", 40.0, seed=2)  # 400 strides, sent within its share

    async def go() -> list[dict]:
        url = f"{server.ws}/v1/stream?device_id=busy-reader"
        async with ws_connect(url, max_queue=1) as ws:  # reads nothing until it has sent
            await ws.send(json.dumps({"type": "hello"}))
            for k, lo in enumerate(range(0, len(rows), 10)):
                await ws.send(binary_frame(k, rows[lo : lo + 10]))
                await asyncio.sleep(0.012)  # 8 x real time: within its share
            await ws.send(json.dumps({"type": "end"}))
            return [json.loads(m) async for m in ws]

    got = asyncio.run(go())
    end = got[-1]
    assert end["type"] == "end" and end["poses"] == 400  # not closed by the keep-alive
    assert sum(m["type"] == "pose" for m in got) + end["dropped_poses"] == 400


def test_a_silent_peer_is_still_closed_by_the_keep_alive(server: Server) -> None:
    async def go() -> int | None:
        client = await connect(server.ws, "silent", ping_interval=None)
        await asyncio.sleep(0.1)
        client.ws.transport.pause_reading()  # reads nothing, answers no ping: out of range
        await asyncio.sleep(3.0)
        client.ws.transport.resume_reading()
        with pytest.raises(ConnectionClosed):
            while True:
                await client.ws.recv()
        return client.ws.close_code

    assert asyncio.run(go()) == 1011
