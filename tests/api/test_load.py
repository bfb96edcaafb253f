"""Several devices at once: shared batches, a slow consumer, a connection cut mid-window."""

from __future__ import annotations

import asyncio
import json
import shutil
import time
from collections import defaultdict
from collections.abc import Iterator

import pytest

from conftest import Server, Streamed, collect, serve, stream, tiny_receive_buffer, walk
from ionet.core.registry import DEFAULT_MODELS_DIR
from ionet_client import connect


def batches(server: Server, model: str) -> tuple[float, float]:
    """(micro-batches run, those of a single window) for `model` so far."""
    m = server.metrics()
    total = m.get(("ionet_batch_size_count", (("model", model),)), 0.0)
    single = m.get(("ionet_batch_size_bucket", (("le", "1.0"), ("model", model))), 0.0)
    return total, single


def since(now: tuple[float, float], before: tuple[float, float]) -> tuple[float, float]:
    return now[0] - before[0], now[1] - before[1]


@pytest.fixture(scope="module")
def two_models(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Server, list[dict]]]:
    """A server whose manifest serves two models: the shipped one serves every attachment,
    so one attachment is handed to a shipped reference model (the paper-size network)."""
    d = tmp_path_factory.mktemp("two-models") / "models"
    shutil.copytree(DEFAULT_MODELS_DIR, d)
    manifest = json.loads((d / "manifest.json").read_text())
    ref = next(
        e
        for e in manifest["models"]
        if e["role"] == "reference"
        and e["attachment"] in manifest["defaults"]
        and "fp32" in e["files"]
    )
    manifest["defaults"][ref["attachment"]] = ref["name"]
    ref["role"] = "candidate"
    (d / "manifest.json").write_text(json.dumps(manifest))
    with serve(d.parent / "ionet.log", env={"IONET_MODELS": str(d)}) as srv:

        async def ask() -> list[dict]:
            client = await connect(srv.ws, "models-probe")
            await client.close()
            return list(client.ready["models"])

        yield srv, asyncio.run(ask())


def test_devices_share_batches_models_do_not(two_models: tuple[Server, list[dict]]) -> None:
    """A and B (one model) share micro-batches; C's model batches alone.

    A and B have different attachments where the manifest maps two to one model (the joint
    one), else the same. Each device sends one stride per frame and waits for its pose
    before the next, so no device ever has two windows queued: a batch of two holds windows
    of two devices.
    """
    server, models = two_models
    by_model: dict[str, list[str]] = defaultdict(list)
    for m in models:
        by_model[m["model"]].append(m["attachment"])
    shared = max(by_model, key=lambda name: len(by_model[name]))
    a, b = (by_model[shared] * 2)[:2]
    other = next(name for name in by_model if name != shared)
    c = by_model[other][0]
    samples = {att: walk(att, 4.0, seed=i) for i, att in enumerate(dict.fromkeys([a, b, c]))}
    shared_before = batches(server, shared)
    alone_before = batches(server, other)

    async def device(name: str, attachment: str) -> int:
        client = await connect(server.ws, name, attachment=attachment)
        rows = samples[attachment]
        await client.send(rows[:11])  # samples 0..10 complete stride 1
        got = 0
        for lo in range(11, len(rows) - 9, 10):
            assert (await client.recv())["type"] == "pose"
            got += 1
            await client.send(rows[lo : lo + 10])
        assert (await client.recv())["type"] == "pose"
        await client.close()
        return got + 1

    async def go() -> list[int]:
        return await asyncio.gather(
            device("share-a", a),
            device("share-b", b),
            device("alone-c", c),
        )

    assert asyncio.run(go()) == [40, 40, 40]
    total, single = since(batches(server, shared), shared_before)
    assert total - single >= 1, "no micro-batch held windows of both devices"
    assert total < 80  # some of A's and B's 80 windows ran together
    total, single = since(batches(server, other), alone_before)
    assert total == single == 40  # C's windows never joined A's and B's batches


def test_a_slow_consumer_loses_its_oldest_poses_only(server: Server) -> None:
    rows = walk("handheld", 120.0, seed=4)
    fast_rows = walk("pocket", 20.0, seed=5)
    dropped_before = server.metric("ionet_poses_dropped_total")

    async def go() -> tuple[list[dict], Streamed, int]:
        # A tiny receive buffer and a one-message queue, and it does not read: the server's
        # writes block once the kernel's buffers are full, however large they are here.
        sock = tiny_receive_buffer(server)
        slow = await connect(server.ws, "slow", attachment="handheld", sock=sock, max_queue=1)
        sent = 0
        while server.metric("ionet_poses_dropped_total") == dropped_before:
            assert sent < len(rows), "the slow consumer's poses were never dropped"
            for _ in range(10):
                await slow.send(rows[sent : sent + 100])
                sent += 100
            await asyncio.sleep(0.05)
        fast = await stream(server, fast_rows, "fast", attachment="pocket")
        await slow.end()
        msgs = [m async for m in slow]
        return msgs, fast, sent

    msgs, fast, sent = asyncio.run(go())
    assert len(fast.poses) == 200 and not fast.dropped and fast.end["dropped_poses"] == 0
    poses = [m for m in msgs if m["type"] == "pose"]
    notices = [m for m in msgs if m["type"] == "dropped"]
    end = msgs[-1]
    total = (sent - 1) // 10
    assert end["type"] == "end" and end["poses"] == total
    lost = end["dropped_poses"]
    print(f"slow consumer: {len(poses)} of {total} poses received, {lost} dropped")
    assert lost > 0 and len(poses) + lost == total
    assert sum(n["poses"] for n in notices) == lost and notices[-1]["total"] == lost
    assert server.metric("ionet_poses_dropped_total") == dropped_before + lost
    # The oldest queued went: the last pose received is the newest one.
    assert poses[-1]["t"] == rows[10 * total, 0]


def test_a_burst_of_frames_loses_no_pose_of_a_client_that_reads(server: Server) -> None:
    # Five times the send queue (IONET_SEND_QUEUE 8 here) of frames at once, as a phone
    # flushing what it buffered offline sends them, read as fast as they come: the windows
    # finish back to back, and none of their poses may be pushed out before the sender ran.
    rows = walk("handheld", 4.01, seed=6)

    async def go() -> tuple[list[dict], list[dict], dict]:
        client = await connect(server.ws, "burst", attachment="handheld", binary=True)
        reader = asyncio.create_task(collect(client))
        for lo in range(0, len(rows), 10):
            await client.send(rows[lo : lo + 10])
        await client.end()
        return await asyncio.wait_for(reader, 60)

    poses, dropped, end = asyncio.run(go())
    assert not dropped and end["dropped_poses"] == 0
    assert [p["t"] for p in poses] == list(rows[10 : len(rows) : 10, 0])


def test_a_cut_connection_leaves_the_server_healthy(server: Server) -> None:
    rows = walk("handheld", 3.0, seed=6)

    async def go() -> None:
        client = await connect(server.ws, "cut", attachment="handheld")
        await client.send(rows[:155])  # mid-window, with windows in flight
        client.ws.transport.abort()  # no close handshake: as if the network went away
        deadline = time.monotonic() + 10
        while server.metric("ionet_sessions") != 0:
            assert time.monotonic() < deadline, "the cut session was never closed"
            await asyncio.sleep(0.05)

    asyncio.run(go())
    assert server.get("/healthz").status_code == 200
    again = asyncio.run(stream(server, rows, "cut", attachment="handheld"))
    assert len(again.poses) == 30
