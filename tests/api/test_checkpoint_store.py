"""Streams outlive their state store: a real Redis restarted empty or hung (SIGSTOP) under
live streams closes none of them, delays none of their poses, and checkpoints resume when it
is back (api/sessions/checkpoints.py)."""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import Iterator
from pathlib import Path

import redis
from phone import Phone, assert_equals_rest
from redis_server import RedisServer, running_redis

from conftest import Server, serve, walk
from ionet_client import connect

SAVED = {"result": "saved"}


@contextlib.contextmanager
def replica(tmp_path: Path, server: RedisServer, **env: str) -> Iterator[Server]:
    base = {"IONET_STATE_URL": server.url, "IONET_CHECKPOINT_STRIDES": "5"}
    with serve(tmp_path / "ionet.log", env={**base, **env}) as srv:
        yield srv
    assert "Traceback" not in srv.log.read_text(), srv.log.read_text()


def saved(srv: Server) -> float:
    return srv.metric("ionet_checkpoints_total", **SAVED)


def wait_for_saves(srv: Server, above: float, timeout_s: float = 10.0) -> float:
    deadline = time.monotonic() + timeout_s
    while (n := saved(srv)) <= above:
        assert time.monotonic() < deadline, f"no checkpoint saved within {timeout_s} s"
        time.sleep(0.1)
    return n


def test_a_redis_restart_closes_no_stream(tmp_path: Path) -> None:
    phones = [Phone(f"restart-{k}", walk("handheld", 8.0, seed=40 + k)) for k in range(5)]
    with running_redis(tmp_path) as store, replica(tmp_path, store) as srv:
        counts: dict[str, float] = {}

        async def restart_midway() -> None:
            while len(phones[0].poses) < 20:
                await asyncio.sleep(0.02)
            counts["before"] = await asyncio.to_thread(saved, srv)
            await asyncio.to_thread(store.restart)  # empty: owners and checkpoints are gone
            counts["restarted"] = await asyncio.to_thread(saved, srv)

        async def go() -> list[bool]:
            clients = [await p.open(srv) for p in phones]
            runs = [p.run(c, p.rows, True, True) for p, c in zip(phones, clients, strict=True)]
            *lasted, _ = await asyncio.gather(*runs, restart_midway())
            return lasted

        lasted = asyncio.run(go())
        after = wait_for_saves(srv, counts["restarted"])
        refused = srv.metric("ionet_checkpoints_total", result="refused")
        keys = redis.Redis.from_url(store.url).exists(*(f"ionet:state:{p.device}" for p in phones))

        async def again() -> dict:
            client = await connect(srv.ws, phones[0].device, resume=True)
            await client.close()
            return client.ready

        ready = asyncio.run(again())
        for phone in phones:
            assert_equals_rest(phone, srv)
    assert all(lasted), [p.closes for p in phones]
    assert all(p.closes[-1][0] == 1000 and p.closes[-1][1]["type"] == "end" for p in phones)
    assert counts["before"] > 0 and after > counts["restarted"] and refused == 0
    assert keys == len(phones)  # every device's lease and checkpoint taken back
    assert ready["resumed"] is True and ready["resume_t"] == phones[0].rows[-1, 0]


def test_a_hung_redis_holds_back_no_pose(tmp_path: Path) -> None:
    phone = Phone("hung", walk("handheld", 12.0, seed=47))
    with running_redis(tmp_path) as store, replica(tmp_path, store) as srv:
        with store.hung():

            async def go() -> bool:
                client = await phone.open(srv)  # its resume lookup gives up: a fresh start
                # 24 checkpoints, each once awaited inline with a 5 s socket timeout.
                return await asyncio.wait_for(phone.run(client, phone.rows, True, True), 30)

            lasted = asyncio.run(go())
            up = srv.metric("ionet_state_store_up")
            failed = srv.metric("ionet_checkpoints_total", result="failed")
            ready = srv.get("/readyz")
        after = wait_for_saves(srv, 0.0)  # the close checkpoint, once Redis answers again

        async def again() -> dict:
            client = await connect(srv.ws, phone.device, resume=True)
            await client.close()
            return client.ready

        resumed = asyncio.run(again())
        assert_equals_rest(phone, srv)
    assert lasted and phone.closes[-1][1]["type"] == "end"
    assert up == 0 and failed >= 1
    assert ready.status_code == 200 and ready.json()["state_store"] == "down"
    assert after >= 1 and resumed["resumed"] is True
    assert resumed["resume_t"] == phone.rows[-1, 0] and resumed["state_store"] == "up"
