"""One pace for every read of the pose logs (api/sessions/read_pace.py): readers get every pose,
later."""

from __future__ import annotations

import asyncio
import json
import time
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor

import pytest
from websockets.asyncio.client import connect as ws_connect

from conftest import Server, serve, stream, walk
from ionet.api.sessions.read_pace import BURST_POSES, WATCH_COST, ReadPace
from ionet_client import RestClient

RATE = 2000.0  # poses a second, all readers together: a test's few hundred take seconds
READERS, PAGE = 3, 100
NOW = pytest.approx(0.0, abs=1e-9)  # no wait, but for the clock's float rounding


class Clock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def test_reads_wait_their_turn_in_the_order_booked() -> None:
    clock = Clock()
    pace = ReadPace(1000.0, clock)
    assert pace.reserve(100) == NOW  # within the burst (0.1 s of the pace)
    assert pace.reserve(100) == pytest.approx(0.1)  # booked behind the first
    assert pace.reserve(500) == pytest.approx(0.6)
    clock.now += 10.0  # an idle pace does not save up more than its burst
    assert pace.reserve(100) == NOW
    assert pace.reserve(100) == pytest.approx(0.1)


def test_the_burst_is_a_full_page_at_a_fast_pace_and_none_without_one() -> None:
    fast = ReadPace(50_000.0, Clock())
    assert fast.reserve(BURST_POSES) == NOW and fast.reserve(1) > 1e-6
    assert ReadPace(0.0, Clock()).reserve(10**9) == 0.0


@pytest.fixture(scope="module")
def paced(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    env = {"IONET_LOG_READ_RATE": str(RATE)}
    with serve(tmp_path_factory.mktemp("paced") / "ionet.log", env=env) as srv:
        yield srv


def test_concurrent_readers_get_every_pose_at_the_pace(paced: Server) -> None:
    streamed = asyncio.run(stream(paced, walk("handheld", 40.0, seed=31), "paced-log")).poses
    n = len(streamed)
    assert n > 300

    def read(_: int) -> list[dict]:
        with RestClient(paced.http) as rest:
            return list(rest.device_poses("paced-log", page=PAGE)["poses"])

    async def watch() -> list[dict]:
        async with ws_connect(f"{paced.ws}/v1/watch?device_id=paced-log") as ws:
            assert json.loads(await ws.recv())["type"] == "watching"
            return [json.loads(await ws.recv()) for _ in range(n)]

    start = time.monotonic()
    with ThreadPoolExecutor(READERS) as pool:
        reads = pool.map(read, range(READERS))
        watched = asyncio.run(watch())
        pages = list(reads)
    elapsed = time.monotonic() - start
    want = [{k: v for k, v in p.items() if k != "type"} for p in streamed]
    assert all(poses == want for poses in pages)
    assert [{k: v for k, v in m.items() if k != "type"} for m in watched] == want
    # Every read booked its poses (a watched one counts WATCH_COST) after `start`: the last
    # went no sooner than all of them at RATE, less the burst. A loaded box only adds to it.
    booked = READERS * n + WATCH_COST * n
    assert elapsed >= booked / RATE - min(BURST_POSES / RATE, 0.1)
