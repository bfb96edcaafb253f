"""Sessions that survive their connection or their process: checkpoints in a real Redis,
`hello.resume`, kill -9 and SIGTERM of the replica serving a stream, against real servers."""

from __future__ import annotations

import asyncio
import contextlib
import os
import signal
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from phone import Phone, assert_equals_rest
from redis_server import redis_server
from websockets.exceptions import ConnectionClosed

from conftest import Server, serve, stream, walk
from ionet_client import ResumingStream, StreamClosed, connect
from server_process import free_port

ROWS = walk("handheld", 12.0, seed=21)  # 1201 samples: 120 strides
ATTACHMENT = "handheld"


@pytest.fixture(scope="module")
def state_url(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    with redis_server(tmp_path_factory.mktemp("redis")) as url:
        yield url


def replica(
    log: Path, state_url: str, port: int | None = None
) -> contextlib.AbstractContextManager[Server]:
    env = {"IONET_STATE_URL": state_url, "IONET_CHECKPOINT_STRIDES": "5"}
    return serve(log, env=env, port=port)


@pytest.fixture(scope="module")
def standby(tmp_path_factory: pytest.TempPathFactory, state_url: str) -> Iterator[Server]:
    """The replica a client fails over to; it lives through the module."""
    with replica(tmp_path_factory.mktemp("standby") / "ionet.log", state_url) as srv:
        yield srv
    assert "Traceback" not in srv.log.read_text(), srv.log.read_text()


def test_reconnect_resumes_where_it_left_off(standby: Server) -> None:
    phone = Phone("reconnects", ROWS)

    async def first_half() -> None:
        client = await phone.open(standby)
        for lo in range(0, 455, 10):
            await client.send(ROWS[lo : lo + 10])
        while len(phone.poses) < 45:
            phone.take(await client.recv())
        await client.ws.close()  # gone without an `end`: the server checkpoints at close

    async def second_half() -> None:
        client = await phone.open(standby)
        await phone.run(client, phone.rest_after(client.ready["resume_t"]), paced=True, end=True)

    asyncio.run(first_half())
    asyncio.run(second_half())
    first, second = phone.readies
    assert first["resumed"] is False and second["resumed"] is True
    assert second["resume_t"] == ROWS[459, 0]  # the close checkpoint covers every sample sent
    assert phone.closes[-1][0] == 1000 and phone.closes[-1][1]["type"] == "end"
    assert phone.closes[-1][1]["counters"]["samples"] == len(ROWS)  # counted once each
    assert_equals_rest(phone, standby)


def test_kill_9_of_the_replica_resumes_on_another(
    tmp_path: Path, state_url: str, standby: Server
) -> None:
    phone = Phone("survives-kill", ROWS)
    with replica(tmp_path / "doomed.log", state_url) as doomed:

        async def go() -> None:
            client = await phone.open(doomed)
            killed = False

            def kill_at_stride_40() -> bool:
                nonlocal killed
                if len(phone.poses) >= 40 and not killed:
                    doomed.kill()
                    killed = True
                return False

            assert not await phone.run(client, ROWS, paced=True, end=True, until=kill_at_stride_40)
            again = await phone.resume_on(standby)
            await phone.run(again, phone.rest_after(again.ready["resume_t"]), paced=True, end=True)

        asyncio.run(go())
    resumed = phone.readies[-1]
    assert resumed["resumed"] is True and resumed["resume_t"] >= ROWS[400, 0] - 1.0
    assert phone.closes[0][0] == 1006  # no close frame from a killed process
    assert phone.closes[-1][1] is not None and phone.closes[-1][1]["type"] == "end"
    assert_equals_rest(phone, standby)


def test_sigterm_drains_every_pose_then_resumes_on_another(
    tmp_path: Path, state_url: str, standby: Server
) -> None:
    phone = Phone("survives-sigterm", ROWS)
    with replica(tmp_path / "leaving.log", state_url) as leaving:

        async def go() -> None:
            client = await phone.open(leaving)
            # 60 strides at once, unpaced, so that windows are queued when SIGTERM comes.
            for lo in range(0, 601, 10):
                await client.send(ROWS[lo : lo + 10])
            os.kill(leaving.pid, signal.SIGTERM)
            last = None
            with contextlib.suppress(ConnectionClosed, StreamClosed):
                async for msg in client:
                    phone.take(msg)
                    last = msg
            phone.closes.append((client.ws.close_code, last))
            again = await phone.resume_on(standby)
            await phone.run(again, phone.rest_after(again.ready["resume_t"]), paced=True, end=True)

        asyncio.run(go())
        log = leaving.log.read_text()
    code, final = phone.closes[0]
    assert code == 1012 and final is not None and final["code"] == "draining"
    resume_t = phone.readies[-1]["resume_t"]
    assert final["resume_t"] == resume_t
    # Every stride the drained checkpoint covers had its pose sent before the close.
    assert max(t for t in phone.poses if t <= resume_t) >= resume_t - 0.1
    assert "Traceback" not in log, log
    assert_equals_rest(phone, standby)


def test_resume_without_a_checkpoint_starts_afresh(standby: Server) -> None:
    async def go() -> dict[str, Any]:
        client = await connect(standby.ws, "never-seen", resume=True)
        await client.close()
        return client.ready

    ready = asyncio.run(go())
    assert ready["resumed"] is False and "resume_t" not in ready


def test_the_python_client_rides_out_a_restart(tmp_path: Path, state_url: str) -> None:
    """ResumingStream against one address whose server is SIGTERMed and started again:
    it backs off while nothing listens, resumes, resends, and its `end` reaches the new one."""
    port = free_port()
    poses: list[dict] = []
    state: dict[str, Any] = {}

    async def go() -> None:
        stream = ResumingStream(f"ws://127.0.0.1:{port}", "restarts", attachment=ATTACHMENT)
        await stream.open()

        async def read() -> None:
            async for msg in stream:
                if msg["type"] == "pose":
                    poses.append(msg)
                elif msg["type"] == "end":
                    state["end"] = msg
                    return

        reader = asyncio.create_task(read())
        for lo in range(0, 301, 10):
            await stream.send(ROWS[lo : lo + 10])
            while len(poses) < (lo + 9) // 10:
                await asyncio.sleep(0.01)
        state["restart"].set()  # SIGTERM now; the rest and `end` go once it is gone, so
        # they cannot reach it before its drain (then no reconnect would be needed at all)
        assert await asyncio.to_thread(state["down"].wait, 60)
        for lo in range(301, len(ROWS), 10):
            await stream.send(ROWS[lo : lo + 10])
        await stream.end()
        await asyncio.wait_for(reader, 120)
        state["readies"] = stream.readies

    state["restart"], state["down"] = threading.Event(), threading.Event()
    client = threading.Thread(target=asyncio.run, args=(go(),))
    with replica(tmp_path / "first.log", state_url, port) as first:
        client.start()
        assert state["restart"].wait(60)
        os.kill(first.pid, signal.SIGTERM)
    state["down"].set()
    with replica(tmp_path / "second.log", state_url, port) as second:
        client.join(120)
        assert not client.is_alive()
        phone = Phone("restarts", ROWS)
        for pose in poses:
            phone.take(pose)
        assert phone.repeats == 0
        assert_equals_rest(phone, second)
    assert [r["resumed"] for r in state["readies"]][-1] is True, state["readies"]
    assert state["end"]["counters"]["samples"] == len(ROWS)


def test_streams_go_on_while_redis_is_down(tmp_path: Path) -> None:
    """Nothing listens at IONET_STATE_URL: streams work, unresumable, and the failed saves
    are counted; nothing crashes."""
    dead = f"redis://127.0.0.1:{free_port()}/0"
    with replica(tmp_path / "no-redis.log", dead) as srv:
        got = asyncio.run(stream(srv, ROWS[:301], device_id="no-redis", attachment=ATTACHMENT))

        async def again() -> dict[str, Any]:
            client = await connect(srv.ws, "no-redis", resume=True)
            await client.close()
            return client.ready

        ready = asyncio.run(again())
        failed_saves = srv.metric("ionet_checkpoints_total", result="failed")
        up = srv.metric("ionet_state_store_up")
    assert len(got.poses) == 30 and not got.errors and got.end["type"] == "end"
    assert ready["resumed"] is False and ready["state_store"] == "down"
    assert failed_saves >= 1 and up == 0
    assert "Traceback" not in srv.log.read_text()
