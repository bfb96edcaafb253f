"""The Python client's `watch` and `watch_sync` against a real server: a device's poses as its
stream computes them, from its log after `since`, and the refusals."""

from __future__ import annotations

import asyncio
import itertools
from pathlib import Path
from typing import Any

import pytest

from conftest import Server, collect, serve, walk
from ionet_client import (
    ServiceUnavailable,
    StreamClosed,
    StreamRefused,
    connect,
    watch,
    watch_sync,
)
from server_process import free_port

SAMPLES = walk("handheld", 4.0, seed=3)


def key(poses: list[Any]) -> list[tuple[float, float, float, float, bool]]:
    return [(p["t"], p["x"], p["y"], p["psi"], p["moving"]) for p in poses]


async def stream(server: Server, device: str) -> tuple[str, list[dict[str, Any]]]:
    """Stream SAMPLES as `device`; its session and poses."""
    client = await connect(server.ws, device, "handheld")
    async with client:
        await client.send(SAMPLES)
        await client.end()
        poses, _, end = await collect(client)
    assert end["poses"] == len(poses) == (len(SAMPLES) - 1) // 10
    return client.session, poses


def test_a_watcher_follows_a_stream_as_it_goes(server: Server) -> None:
    async def go() -> None:
        watcher = await watch(server.ws, "watched-live")
        async with watcher:
            assert (watcher.device_id, watcher.session) == ("watched-live", None)
            # Registered once `watch` returned: every pose of the stream reaches it.
            session, streamed = await stream(server, "watched-live")
            seen = []
            async with asyncio.timeout(30):
                async for pose in watcher:
                    seen.append(pose)
                    if len(seen) == len(streamed):
                        break
            assert key(seen) == key(streamed)
            assert seen[0]["type"] == "pose" and watcher.session == session
            assert watcher.dropped == 0

    asyncio.run(go())


def test_watch_sync_reads_the_log_after_since(server: Server) -> None:
    session, streamed = asyncio.run(stream(server, "watched-later"))
    since = streamed[9]["t"]
    with watch_sync(server.ws, "watched-later", since=since) as watcher:
        assert watcher.session == session
        seen = list(itertools.islice(watcher, len(streamed) - 10))
    assert key(seen) == key(streamed[10:])


def test_refusals_and_an_unreachable_service(server: Server) -> None:
    with pytest.raises(StreamRefused) as refused:
        watch_sync(server.ws, "not/a/device")
    assert refused.value.code == "bad_device_id"
    with pytest.raises(StreamRefused) as refused:
        asyncio.run(watch(server.ws, "watched-x", since=float("nan")))
    assert refused.value.code == "bad_parameter"
    with pytest.raises(ServiceUnavailable, match="cannot connect"):
        watch_sync(f"ws://127.0.0.1:{free_port()}", "watched-x")
    with pytest.raises(ValueError, match="ws://"):
        watch_sync(server.http, "watched-x")


def test_a_server_gone_ends_the_watch_with_stream_closed(tmp_path: Path) -> None:
    with serve(tmp_path / "ionet.log") as own:

        async def go() -> int | None:
            watcher = await watch(own.ws, "watched-gone")
            own.kill()
            with pytest.raises(StreamClosed) as closed:
                async for _ in watcher:
                    pass
            return closed.value.code

        assert asyncio.run(go()) == 1006  # no close frame: the connection just ended
