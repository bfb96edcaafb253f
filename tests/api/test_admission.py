"""Admission by measured load (api/sessions/admission.py): the loop thread's occupancy, read
from the kernel, and the rule that admits a stream while it fits; a real server refusing the
stream that does not fit with `overloaded` (1013) and a retry hint, and admitting again once
its streams have gone."""

from __future__ import annotations

import asyncio
import contextlib
import json
import time
from pathlib import Path

from websockets.asyncio.client import connect as ws_connect
from websockets.exceptions import ConnectionClosed

from conftest import serve
from ionet.api.sessions.admission import SETTLE_S, Admission, LoopLoad, thread_busy_s


def test_the_loop_thread_counts_as_busy_while_it_works_and_not_while_it_sleeps() -> None:
    b0, w0 = thread_busy_s(), time.monotonic()
    while time.monotonic() - w0 < 0.3:
        pass
    worked = thread_busy_s() - b0  # ran, or waited for a CPU: a busy thread is one or other
    b1 = thread_busy_s()
    time.sleep(0.3)
    slept = thread_busy_s() - b1
    assert worked > 0.25 and slept < 0.05


def test_the_occupancy_follows_its_readings_within_a_few_seconds() -> None:
    load = LoopLoad()
    for _ in range(40):  # 10 s of a loop at 60 %
        load.add(0.15, 0.25)
    assert abs(load.occupancy - 0.6) < 0.01 and load.samples == 40
    load.add(5.0, 0.25)  # a reading can never say more than the whole wall time
    assert load.occupancy <= 1.0


def loaded(occupancy: float) -> LoopLoad:
    load = LoopLoad()
    load.add(0.0, 0.25)
    load.occupancy = occupancy  # as measured (the smoothing has its own test)
    return load


def room(admission: Admission, open_: int, now: float = 0.0) -> int:
    """How many streams beside `open_` ones are let in, one after the other."""
    n = open_
    while n < 1000 and admission.admits(n, now=now):
        n += 1
    return n - open_


def test_a_fresh_process_takes_a_burst_of_its_prior_count() -> None:
    # 1.75 % each while nothing is measured: 1 + 1.75 k < 70 lets in 40.
    assert room(Admission(loaded(0.01), target=0.7, prior_streams=40), 0) == 40


def test_measured_streams_set_the_room_left_and_a_slower_box_leaves_less() -> None:
    # 20 streams at 30 % of the loop: 1.5 % each, so streams are let in while
    # 30 + 1.5 k < 70: 27 of them.
    fits = [Admission(loaded(occ), target=0.7, prior_streams=40) for occ in (0.3, 0.45)]
    assert room(fits[0], 20) == 27
    # The same 20 streams on a box where the loop also waits for a CPU: 2.25 % each.
    assert room(fits[1], 20) == 12
    # The ones admitted count until their load shows in the measure; then it decides again.
    assert not fits[0].admits(47, now=0.0) and fits[0].admits(47, now=SETTLE_S + 0.1)


def test_streams_that_measure_nothing_still_count_a_quarter_of_the_prior() -> None:
    # 10 open streams hardly sending: each new one counts 0.7 / 40 / 4 = 0.4375 %, and
    # 2 + 0.4375 k < 70 lets in 156.
    assert room(Admission(loaded(0.02), target=0.7, prior_streams=40), 10, now=SETTLE_S) == 156


def test_a_share_once_measured_stands_after_the_streams_have_gone() -> None:
    load = loaded(0.21)
    admission = Admission(load, target=0.7, prior_streams=40)
    assert room(admission, 20, now=0.0) == 47  # 1.05 % each: 21 + 1.05 k < 70
    load.occupancy = 0.0  # all gone: nothing left to measure, the 1.05 % stands
    assert room(admission, 0, now=2 * SETTLE_S) == 67


def test_the_streams_running_are_measured_between_admissions() -> None:
    """As the server reads its load (every 0.25 s), not only when a stream asks to come in:
    a burst after the first one is admitted by what the first ones cost."""
    load = loaded(0.36)
    admission = Admission(load, target=0.7, prior_streams=40)
    admission.observe(40, now=10.0)  # 40 streams at 36 %: 0.9 % each
    load.occupancy = 0.0  # they leave; a new burst comes
    assert room(admission, 0, now=10.0) == 78  # 0.9 k < 70


def test_a_full_loop_admits_nothing() -> None:
    admission = Admission(loaded(0.95), target=0.7, prior_streams=40)
    assert not admission.admits(0, now=0.0) and not admission.admits(30, now=0.0)


async def attempt(url: str) -> tuple[dict, int | None]:
    """A stream's first reply (`ready`, or the refusal sent before any hello) and, for a
    refusal, its close code."""
    async with ws_connect(url) as ws:
        with contextlib.suppress(ConnectionClosed):  # refused before the hello is read
            await ws.send(json.dumps({"type": "hello"}))
        reply = json.loads(await ws.recv())
        if reply["type"] == "error":
            await ws.wait_closed()
        return reply, ws.close_code


def test_a_server_refuses_the_stream_that_does_not_fit_and_admits_once_there_is_room(
    tmp_path: Path,
) -> None:
    """Two streams at a prior of half the target each: a third is refused at once, whatever
    the loop's own load (0.45 + 0.45 is not under 0.9); once the two have gone and settled, a
    new one is admitted. The two fit while the loop's load is under 0.45."""
    env = {"IONET_ADMIT_LOAD": "0.9", "IONET_SESSIONS_PER_CORE": "2", "IONET_RETRY_AFTER_S": "2"}

    async def go(ws_base: str) -> tuple[dict, int | None, float, dict]:
        held = []
        for k in range(2):
            ws = await ws_connect(f"{ws_base}/v1/stream?device_id=held-{k}")
            await ws.send(json.dumps({"type": "hello"}))
            assert json.loads(await ws.recv())["type"] == "ready"
            held.append(ws)
        t0 = time.monotonic()
        refused, code = await attempt(f"{ws_base}/v1/stream?device_id=third")
        after = time.monotonic() - t0
        for ws in held:
            await ws.close()
        deadline = time.monotonic() + 30.0
        while True:  # retried as a client told `retry_after_s` would
            reply, _ = await attempt(f"{ws_base}/v1/stream?device_id=later")
            if reply["type"] != "error" or time.monotonic() > deadline:
                return refused, code, after, reply
            await asyncio.sleep(reply["retry_after_s"])

    with serve(tmp_path / "ionet.log", env=env) as srv:
        refused, code, after, later = asyncio.run(go(srv.ws))
        assert srv.metric("ionet_errors_total", code="overloaded") >= 1
        assert 0.0 <= srv.metric("ionet_loop_occupancy") <= 1.0
    assert code == 1013 and after < 5.0  # at once, not after waiting for room (a loose bound)
    assert refused["code"] == "overloaded" and refused["retry_after_s"] == 2.0
    assert "event loop" in refused["message"]
    assert later["type"] == "ready"
