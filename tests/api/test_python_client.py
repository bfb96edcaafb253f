"""The Python client (clients/python) against a real server: sync and async, errors, back-off."""

from __future__ import annotations

import asyncio
import json
import threading
from pathlib import Path

import pytest
from websockets.asyncio.client import connect as ws_connect

from conftest import Server, serve, walk
from ionet_client import (
    AsyncRestClient,
    Backoff,
    Pose,
    RestClient,
    ServiceUnavailable,
    StreamRefused,
    SyncStreamClient,
    TrajectoryError,
    connect,
    connect_sync,
)
from server_process import free_port

FAST = Backoff(initial=0.05, factor=1.0, attempts=2)


def stream_sync(client: SyncStreamClient, rows: list[list[float]]) -> list[Pose]:
    for lo in range(0, len(rows), 10):
        client.send(rows[lo : lo + 10])
    client.end()
    return [
        Pose(
            t=m["t"],
            x=m["x"],
            y=m["y"],
            psi=m["psi"],
            attachment=m["attachment"],
            moving=m["moving"],
            cov=m["cov"],
            sigma_heading=m["sigma_heading"],
            frame=m["frame"],
        )
        for m in client
        if m["type"] == "pose"
    ]


def test_sync_stream_equals_sync_and_async_rest(server: Server) -> None:
    rows = walk("handheld", 6.0, seed=21).tolist()
    with connect_sync(server.ws, "sync-client", attachment="handheld") as client:
        assert client.ready["type"] == "ready" and client.session
        streamed = stream_sync(client, rows)
    with RestClient(server.http) as rest:
        sync_poses = rest.trajectory(rows, attachment="handheld")["poses"]
        assert rest.ready() and "models" in rest.models()

    async def go() -> list[Pose]:
        async with AsyncRestClient(server.http) as rest:
            assert await rest.ready()
            return (await rest.trajectory(rows, attachment="handheld"))["poses"]

    assert len(streamed) == 60
    assert streamed == sync_poses == asyncio.run(go())


def test_fixes_sent_by_the_sync_client_give_the_rest_clients_poses(server: Server) -> None:
    rows = walk("handheld", 8.0, seed=23).tolist()
    geo = [
        {"t": 1.0, "lat": 51.75, "lon": -1.25, "sigma_m": 3.0},
        {"t": 6.0, "lat": 51.75005, "lon": -1.25, "sigma_m": 3.0},
    ]
    with connect_sync(server.ws, "fixed-client", attachment="handheld") as client:
        client.send_geo_fix(**geo[0])
        client.send_geo_fix(**geo[1])
        streamed = stream_sync(client, rows)  # both fixes sent before their samples
    with RestClient(server.http) as rest:
        answer = rest.trajectory(rows, attachment="handheld", fixes=geo)
    assert answer["fixes_used"] == 2 and answer["anchor"] == {"lat": 51.75, "lon": -1.25}
    assert streamed == answer["poses"] and streamed[-1]["frame"] == "world"


def test_device_poses_are_the_streamed_poses(server: Server) -> None:
    rows = walk("handheld", 4.0, seed=22).tolist()
    with connect_sync(server.ws, "polled-phone.1", attachment="handheld") as client:
        streamed = stream_sync(client, rows)
    with RestClient(server.http) as rest:
        logged = rest.device_poses("polled-phone.1")
        assert logged["device_id"] == "polled-phone.1" and logged["evicted"] == 0
        assert logged["poses"] == streamed
        later = rest.device_poses("polled-phone.1", since=streamed[-6]["t"])["poses"]
        assert later == streamed[-5:]
        assert rest.device_poses("polled-phone.1", page=7)["poses"] == streamed  # 6 pages
        first = server.get("/v1/devices/polled-phone.1/poses?limit=7").json()
        assert first["poses"] == streamed[:7] and first["next"] == streamed[6]["t"]
        assert server.get("/v1/devices/polled-phone.1/poses?limit=0").status_code == 400
        with pytest.raises(TrajectoryError) as err:
            rest.device_poses("never-streamed")
        assert (err.value.status, err.value.code) == (404, "unknown_device")

    async def go() -> list[Pose]:
        async with AsyncRestClient(server.http) as rest:
            return (await rest.device_poses("polled-phone.1", since=streamed[-3]["t"]))["poses"]

    assert asyncio.run(go()) == streamed[-2:]


def test_rest_refusal_is_a_trajectory_error(server: Server) -> None:
    with RestClient(server.http) as rest, pytest.raises(TrajectoryError) as err:
        rest.trajectory(walk("handheld", 1.0).tolist(), attachment="car")
    assert (err.value.status, err.value.code) == (422, "bad_attachment")


def test_a_refused_hello_is_not_retried(server: Server) -> None:
    async def go() -> None:
        await connect(server.ws, "bad-hello", attachment="car", backoff=Backoff(attempts=5))

    with pytest.raises(StreamRefused) as err:
        asyncio.run(go())
    assert err.value.code == "bad_hello"


def test_an_unreachable_service_gives_up_after_the_backoff() -> None:
    url = f"ws://127.0.0.1:{free_port()}"
    with pytest.raises(ServiceUnavailable, match="cannot connect"):
        connect_sync(url, "nobody", backoff=FAST)
    with RestClient(url.replace("ws", "http"), backoff=FAST) as rest:
        assert not rest.ready()
        with pytest.raises(ServiceUnavailable, match="cannot reach"):
            rest.models()


def test_connect_waits_for_a_service_that_starts_late(tmp_path: Path) -> None:
    port = free_port()
    got: list[SyncStreamClient | BaseException] = []

    def dial() -> None:
        try:
            got.append(
                connect_sync(f"ws://127.0.0.1:{port}", "early", backoff=Backoff(0.2, 1.5, 3.0, 40))
            )
        except BaseException as err:
            got.append(err)

    dialer = threading.Thread(target=dial)
    dialer.start()  # refused, then not_ready while models load, then let in
    with serve(tmp_path / "late.log", port=port):
        dialer.join(90)
        (client,) = got
        assert isinstance(client, SyncStreamClient), client
        assert client.ready["type"] == "ready"
        client.close()
        client.close()  # twice is harmless


def test_a_stream_survives_a_server_restart(tmp_path: Path) -> None:
    port = free_port()
    rows = walk("handheld", 8.0, seed=4).tolist()
    poses: list[Pose] = []

    with serve(tmp_path / "first.log", port=port):
        client = connect_sync(
            f"ws://127.0.0.1:{port}",
            "restarted",
            attachment="handheld",
            backoff=Backoff(0.2, 1.5, 3.0, 40),
        )
        for lo in range(0, 301, 10):
            client.send(rows[lo : lo + 10])
        while len(poses) < 30:
            m = client.recv()
            if m["type"] == "pose":
                poses.append(m)
    # The first server is gone: the stream reopens on the second, from the last pose.
    with serve(tmp_path / "second.log", port=port):
        last = poses[-1]
        for lo in range(400, len(rows), 10):
            client.send(rows[lo : lo + 10])
        client.end()
        after = [m for m in client if m["type"] == "pose"]
        client.close()
    assert client.reconnects == 1
    assert len(after) == (len(rows) - 400) // 10
    # The new session started at the old one's last pose (the phone lies still at first).
    assert abs(after[0]["x"] - last["x"]) < 1.0 and abs(after[0]["y"] - last["y"]) < 1.0


def test_a_watcher_gets_the_log_first_then_new_poses(server: Server) -> None:
    """The log is sent in pages as the socket takes them, then the live poses follow on."""
    rows = walk("handheld", 4.0, seed=23).tolist()
    with connect_sync(server.ws, "watched-log", attachment="handheld") as client:
        streamed = stream_sync(client, rows)

    async def watch(query: str, count: int) -> list[dict]:
        url = f"{server.ws}/v1/watch?device_id=watched-log{query}"
        async with ws_connect(url) as ws:
            got = [json.loads(await ws.recv()) for _ in range(count + 1)]
        return got

    whole = asyncio.run(watch("", len(streamed)))
    tail = asyncio.run(watch(f"&since={streamed[9]['t']}", len(streamed) - 10))
    assert whole[0]["type"] == "watching"
    assert [{k: v for k, v in m.items() if k != "type"} for m in whole[1:]] == streamed
    assert [m["t"] for m in tail[1:]] == [p["t"] for p in streamed[10:]]
