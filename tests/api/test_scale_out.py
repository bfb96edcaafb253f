"""Two replicas sharing one real Redis behind a real nginx (deploy/nginx/ionet.conf, hashing
on device_id): a device's second connection on the other replica replaces the first there
too, and kill -9 of the replica serving a stream costs the client one reconnect."""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import Iterator
from dataclasses import dataclass

import httpx
import pytest
from nginx_server import nginx
from phone import Phone, assert_equals_rest
from redis_server import redis_server
from websockets.exceptions import ConnectionClosed

from conftest import Server, serve, walk
from ionet_client import ResumingStream, StreamClosed, connect

ROWS = walk("pocket", 12.0, seed=33)
ENV = {"IONET_CHECKPOINT_STRIDES": "5"}


@dataclass
class Cluster:
    replicas: list[Server]
    front: Server  # nginx: the address clients use

    def serving(self) -> Server:
        """The replica holding the one open stream."""
        (busy,) = [r for r in self.replicas if not r.killed and r.metric("ionet_sessions") == 1]
        return busy


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Cluster]:
    tmp = tmp_path_factory.mktemp("cluster")
    with contextlib.ExitStack() as stack:
        url = stack.enter_context(redis_server(tmp))
        env = {**ENV, "IONET_STATE_URL": url}
        replicas = [stack.enter_context(serve(tmp / f"replica-{k}.log", env=env)) for k in (0, 1)]
        front = stack.enter_context(nginx(tmp, [r.http.removeprefix("http://") for r in replicas]))
        yield Cluster(replicas, Server(front, front.replace("http", "ws", 1), tmp / "nginx"))
        for r in replicas:
            assert "Traceback" not in r.log.read_text(), r.log.read_text()


def test_a_second_connection_on_another_replica_replaces_the_first(cluster: Cluster) -> None:
    a, b = cluster.replicas

    async def go() -> tuple[dict, int | None, dict]:
        old = await connect(a.ws, "two-homes", attachment="pocket")
        await old.send(ROWS[:101])
        for _ in range(10):
            assert (await old.recv())["type"] == "pose"
        new = await connect(b.ws, "two-homes", attachment="pocket")
        # Replica a hears of the claim through Redis: the old connection, silent meanwhile,
        # is closed at once, not at its next checkpoint.
        got = await asyncio.wait_for(old.recv(), 10)
        with contextlib.suppress(ConnectionClosed, StreamClosed):
            await asyncio.wait_for(old.recv(), 10)
        await new.send(ROWS[:11])
        pose = await new.recv()
        await new.close()
        return got, old.ws.close_code, pose

    got, code, pose = asyncio.run(go())
    assert got["type"] == "error" and got["code"] == "replaced" and code == 1008
    assert pose["type"] == "pose"


def test_kill_9_behind_nginx_reconnects_within_5_s_and_resumes(cluster: Cluster) -> None:
    """The shipped client (ResumingStream) through nginx, the replica serving it killed."""
    poses: list[dict] = []
    timings: dict[str, float] = {}

    async def go() -> tuple[ResumingStream, dict]:
        stream = ResumingStream(cluster.front.ws, "behind-nginx", attachment="pocket")
        await stream.open()

        async def read() -> dict:
            async for msg in stream:
                if msg["type"] == "pose":
                    poses.append(msg)
                elif msg["type"] == "end":
                    return msg
            raise AssertionError("the stream ended without an `end`")

        reader = asyncio.create_task(read())
        for lo in range(0, len(ROWS), 10):
            await stream.send(ROWS[lo : lo + 10])
            want = (min(lo + 10, len(ROWS)) - 1) // 10
            for _ in range(200):  # like a phone: the next frame once its poses came
                if "killed" in timings and "resumed" not in timings and len(stream.readies) > 1:
                    timings["resumed"] = time.monotonic()
                if len(poses) >= want:
                    break
                await asyncio.sleep(0.01)
            if len(poses) >= 40 and "killed" not in timings:
                cluster.serving().kill()
                timings["killed"] = time.monotonic()
        await stream.end()
        return stream, await asyncio.wait_for(reader, 60)

    stream, end = asyncio.run(go())
    assert timings["resumed"] - timings["killed"] < 5.0
    assert [r["resumed"] for r in stream.readies] == [False, True]
    survivor = next(r for r in cluster.replicas if not r.killed)
    assert end["counters"]["samples"] == len(ROWS)  # each sample used once, resends included
    phone = Phone("behind-nginx", ROWS, attachment="pocket")
    for pose in poses:
        phone.take(pose)
    assert phone.repeats == 0  # the client passed each pose on once
    assert_equals_rest(phone, survivor, atol=1e-3)  # the bound; it is in fact exact
    assert_equals_rest(phone, survivor)


def test_nginx_logs_no_token(cluster: Cluster) -> None:
    r = httpx.get(f"{cluster.front.http}/healthz?token=not-for-the-log", trust_env=False)
    assert r.status_code == 200
    log = (cluster.front.log.parent / "logs" / "access.log").read_text()
    assert "GET /healthz HTTP/1.1" in log and "not-for-the-log" not in log
