"""Every bad input on a stream: recoverable ones are reported, counted and survived;
the others close the connection with their documented code."""

from __future__ import annotations

import asyncio
import json
import time
from collections.abc import Callable
from pathlib import Path
from urllib.parse import urlencode

import numpy as np
import pytest
from websockets.client import ClientProtocol
from websockets.exceptions import ConnectionClosed
from websockets.frames import Frame, Opcode
from websockets.protocol import State
from websockets.uri import parse_uri

from conftest import SERVER_ENV, Server, closing, serve, stream, tiny_receive_buffer, walk
from ionet.api.sessions.outbox import CONTROL_LIMIT
from ionet_client import StreamClosed, connect
from ionet_client.wire import binary_frame, json_frame

SAMPLES = walk("handheld", 4.0, seed=9)  # 401 samples: 40 strides


def frame(k: int) -> np.ndarray:
    return SAMPLES[10 * k : 10 * k + 10]


def with_nan(k: int) -> np.ndarray:
    rows = frame(k).copy()
    rows[3, 2] = np.nan
    return rows


# name -> (the bad message, given the next seq; its error code; samples dropped and their
# reason; whether it used up that seq; whether it stands for frame 20 rather than adding to it)
CASES: dict[str, tuple[Callable[[int], str | bytes], str, int, str, bool, bool]] = {
    "bad_json": (lambda s: "{not json", "bad_json", 0, "malformed", False, False),
    "bad_frame": (
        lambda s: json.dumps({"type": "imu", "seq": s, "samples": [[1, 2]] * 4}),
        "bad_frame",
        4,
        "malformed",
        True,
        False,
    ),
    # 10 records claimed, 9 whole ones held: only those count as received and dropped.
    "bad_binary_header": (
        lambda s: binary_frame(s, frame(20))[:-3],
        "bad_frame",
        9,
        "malformed",
        True,
        False,
    ),
    "unknown_type": (
        lambda s: '{"type": "teleport"}',
        "unknown_type",
        0,
        "malformed",
        False,
        False,
    ),
    "bad_attachment": (
        lambda s: '{"type": "attachment", "value": "car"}',
        "bad_attachment",
        0,
        "malformed",
        False,
        False,
    ),
    "time_backwards": (
        lambda s: json_frame(s, frame(5)),
        "time_backwards",
        10,
        "out_of_order",
        True,
        False,
    ),
    "duplicate_time": (
        lambda s: json_frame(s, frame(19)[-1:]),
        "duplicate_time",
        1,
        "duplicate",
        True,
        False,
    ),
    "non_finite": (
        lambda s: json_frame(s, with_nan(20)),
        "non_finite",
        1,
        "non_finite",
        True,
        True,
    ),
}


@pytest.mark.parametrize("case", list(CASES))
def test_recoverable_error(server: Server, case: str) -> None:
    make, code, dropped, reason, uses_seq, replaces = CASES[case]
    errors_before = server.metric("ionet_errors_total", code=code)
    dropped_before = server.metric("ionet_samples_dropped_total", reason=reason)

    async def go() -> list[dict]:
        client = await connect(server.ws, f"err-{case}", attachment="handheld")
        for k in range(20):
            await client.send(frame(k))
        await client.ws.send(make(client.seq))
        client.seq += uses_seq
        for k in range(21 if replaces else 20, 41):
            await client.send(frame(k))
        await client.end()
        return [m async for m in client]

    msgs = asyncio.run(go())
    errors = [m for m in msgs if m["type"] == "error"]
    assert [e["code"] for e in errors] == [code], errors
    assert errors[0]["message"]
    assert msgs[-1]["type"] == "end"  # the session survived to a normal end
    assert sum(m["type"] == "pose" for m in msgs) == 40
    assert msgs[-1]["dropped_poses"] == 0
    assert server.metric("ionet_errors_total", code=code) == errors_before + 1
    after = server.metric("ionet_samples_dropped_total", reason=reason)
    assert after == dropped_before + dropped


def test_seq_gap_is_reported_and_the_samples_used(server: Server) -> None:
    async def go() -> list[dict]:
        client = await connect(server.ws, "gap", attachment="handheld")
        for k in range(41):
            if k == 20:
                client.seq += 3  # three frames lost in transit
            await client.send(frame(k))
        await client.end()
        return [m async for m in client]

    msgs = asyncio.run(go())
    errors = [m for m in msgs if m["type"] == "error"]
    assert [(e["code"], e["message"]) for e in errors] == [("seq_gap", "expected seq 20, got 23")]
    assert sum(m["type"] == "pose" for m in msgs) == 40


HELLO = json.dumps({"type": "hello", "attachment": "handheld"})


@pytest.mark.parametrize("device", ["", "has space", "x" * 65, "a/b", "ü"])
def test_bad_device_id_closes_1008(server: Server, device: str) -> None:
    query = urlencode({"device_id": device})
    got, code, reason = asyncio.run(closing(f"{server.ws}/v1/stream?{query}"))
    assert [m["code"] for m in got] == ["bad_device_id"] and code == 1008 and reason


def test_hello_after_start_closes_1008(server: Server) -> None:
    url = f"{server.ws}/v1/stream?device_id=twice"
    got, code, _ = asyncio.run(closing(url, HELLO, json_frame(0, frame(0)), HELLO))
    assert [m["type"] for m in got] == ["ready", "error"]
    assert got[1]["code"] == "hello_after_start" and code == 1008


@pytest.mark.parametrize(
    "hello", ['{"type": "hello", "attachment": "car"}', '{"type": "hello", "initial": {"x": "1"}}']
)
def test_bad_hello_closes_1003(server: Server, hello: str) -> None:
    got, code, _ = asyncio.run(closing(f"{server.ws}/v1/stream?device_id=badhello", hello))
    assert [m["code"] for m in got] == ["bad_hello"] and code == 1003


def test_frame_too_big_closes_1009(server: Server) -> None:
    limit = int(SERVER_ENV["IONET_MAX_FRAME_BYTES"])
    rows = np.tile(frame(0), (limit // (32 * 10) + 1, 1))
    big = binary_frame(1, rows)
    assert limit < len(big) < 2 * limit
    url = f"{server.ws}/v1/stream?device_id=big"
    got, code, _ = asyncio.run(closing(url, HELLO, json_frame(0, frame(0)), big))
    assert [m["type"] for m in got] == ["ready", "error"]
    assert got[1]["code"] == "frame_too_big" and code == 1009


def test_a_newer_connection_replaces_an_older_one(server: Server) -> None:
    async def go() -> tuple[list[dict], int | None, dict]:
        old = await connect(server.ws, "same-phone")
        new = await connect(server.ws, "same-phone")
        got = []
        with pytest.raises(StreamClosed):
            async for m in old:
                got.append(m)
        await new.send(frame(0))
        await new.send(frame(1))
        pose = await new.recv()
        await new.close()
        return got, old.ws.close_code, pose

    got, code, pose = asyncio.run(go())
    assert [m["code"] for m in got] == ["replaced"] and code == 1008
    assert pose["type"] == "pose"


class Deaf:
    """A stream client that reads nothing until told to: frames written straight to a socket
    with a few KiB of receive buffer (the websockets client, and asyncio's streams, read
    into buffers of their own in the background)."""

    def __init__(self, server: Server, device_id: str) -> None:
        self.server = server
        self.url = f"{server.ws}/v1/stream?device_id={device_id}"
        self.proto = ClientProtocol(parse_uri(self.url), max_size=None)
        self.close_code: int | None = None

    async def __aenter__(self) -> Deaf:
        self.sock = tiny_receive_buffer(self.server)
        self.sock.setblocking(False)
        self.loop = asyncio.get_running_loop()
        self.proto.send_request(self.proto.connect())
        await self._flush()
        while self.proto.handshake_exc is None and self.proto.state is not State.OPEN:
            await self._read()
        assert self.proto.state is State.OPEN, self.proto.handshake_exc
        self._frames = [e for e in self.proto.events_received() if isinstance(e, Frame)]
        return self

    async def __aexit__(self, *exc: object) -> None:
        self.sock.close()

    async def _flush(self) -> None:
        await self.loop.sock_sendall(self.sock, b"".join(self.proto.data_to_send()))

    async def _read(self) -> bool:
        """Read once; False at the end of the stream."""
        data = await self.loop.sock_recv(self.sock, 65536)
        if data:
            self.proto.receive_data(data)
        return bool(data)

    async def send(self, text: str) -> None:
        self.proto.send_text(text.encode())
        await self._flush()

    async def recv(self) -> str:
        while True:
            while self._frames:
                frame = self._frames.pop(0)
                if frame.opcode is Opcode.TEXT:
                    return frame.data.decode()
            if self.proto.close_rcvd is not None or not await self._read():
                self.close_code = self.proto.close_rcvd.code if self.proto.close_rcvd else None
                raise ConnectionClosed(self.proto.close_rcvd, None)
            self._frames += [e for e in self.proto.events_received() if isinstance(e, Frame)]


def deaf(server: Server, device_id: str) -> Deaf:
    return Deaf(server, device_id)


async def flood(ws: Deaf) -> tuple[list[dict], int | None]:
    """Send more bad frames than the server queues errors for; read nothing until the server
    gave up on the client (small frames all fit the kernel's buffers, so the sending is over
    at once), then read until the close."""
    before = ws.server.metric("ionet_errors_total", code="overloaded")
    for _ in range(CONTROL_LIMIT + 2000):  # each answered by a bad_json error
        await ws.send("{")
    deadline = time.monotonic() + 60
    while (
        await asyncio.to_thread(ws.server.metric, "ionet_errors_total", code="overloaded") == before
    ):
        assert time.monotonic() < deadline, "the server did not give up on a deaf client"
        await asyncio.sleep(0.05)
    got = []
    with pytest.raises(ConnectionClosed):
        while True:
            got.append(json.loads(await ws.recv()))
    return got, ws.close_code


# 1013 since the error table: it was 1008 here while admission's `overloaded` was 1013.
def test_a_client_that_never_reads_is_closed_1013(server: Server) -> None:
    async def go() -> tuple[list[dict], int | None]:
        async with deaf(server, "deaf") as ws:
            return await flood(ws)

    got, code = asyncio.run(go())
    assert code == 1013 and got[-1]["code"] == "overloaded"
    assert {m["code"] for m in got[1:-1]} == {"bad_json"} and got[0]["type"] == "ready"


def test_overloaded_closes_alike_at_admission_and_mid_stream(tmp_path: Path) -> None:
    async def go(srv: Server) -> tuple[list[dict], int, list[dict], int | None]:
        async with deaf(srv, "deaf") as ws:
            await ws.send("{")
            assert json.loads(await ws.recv())["type"] == "ready"  # admitted: capacity full
            refused, at_admission, _ = await closing(f"{srv.ws}/v1/stream?device_id=second")
            got, mid_stream = await flood(ws)
        return refused, at_admission, got, mid_stream

    with serve(tmp_path / "ionet.log", env={"IONET_MAX_SESSIONS": "1"}) as srv:
        refused, at_admission, got, mid_stream = asyncio.run(go(srv))
        assert srv.metric("ionet_errors_total", code="overloaded") == 2
    assert [m["code"] for m in refused] == ["overloaded"] and got[-1]["code"] == "overloaded"
    assert at_admission == mid_stream == 1013


def test_an_amplifying_frame_is_not_bridged_and_the_session_goes_on(server: Server) -> None:
    sparse = walk("handheld", 1.0)[:1]
    sparse = np.repeat(sparse, 1000, axis=0)
    sparse[:, 0] = np.arange(1000) * 0.24  # 1000 samples 0.24 s apart: 24 grid samples each
    normal = walk("handheld", 3.0)
    normal[:, 0] += 300.0

    async def go() -> list[dict]:
        client = await connect(server.ws, "amplifier", binary=True)
        await client.send(sparse)
        await client.send(normal)
        await client.end()
        return [m async for m in client]

    before = server.metric("ionet_errors_total", code="sparse_gap")
    got = asyncio.run(go())
    errors = [m for m in got if m["type"] == "error"]
    end = got[-1]
    assert [e["code"] for e in errors] == ["sparse_gap"] and "seq 0" in errors[0]["message"]
    # Bridged, the frame would have made ~2400 windows; the credit allows at most 5 grid
    # samples a sample (26 at once), and the normal samples still make their 30.
    assert end["counters"]["gaps_sparse"] > 800 and end["poses"] <= (26 + 5 * 1000) // 10 + 30
    # The client reads only after its last frame: a loaded box may drop the oldest of the
    # burst from its send queue, and every pose is either received or counted as dropped.
    received = sum(m["type"] == "pose" for m in got)
    assert received > 0 and received + end["dropped_poses"] == end["poses"]
    assert (
        server.metric("ionet_errors_total", code="sparse_gap") - before
        == end["counters"]["gaps_sparse"]
    )


def test_clients_that_send_a_big_frame_and_vanish_free_their_slots_at_once(tmp_path: Path) -> None:
    """Each frame holds 200 strides, 10 s of work at the fair share: the departure is seen
    while the frame is being worked through, the rest is skipped and counted."""
    rows = walk("handheld", 20.5, seed=12)[:2001]
    env = {
        "IONET_STREAM_RATE": "1.5",
        "IONET_MAX_SESSIONS": "3",
        "IONET_MAX_FRAME_BYTES": "1048576",
    }
    with serve(tmp_path / "ionet.log", env=env) as srv:

        async def go() -> None:
            for k in range(3):
                client = await connect(srv.ws, f"vanish-{k}", attachment="handheld")
                await client.ws.send(binary_frame(0, rows))
                client.ws.transport.abort()  # gone without a close frame

        asyncio.run(go())
        deadline = time.monotonic() + 5.0  # the frames alone would hold them 10 s
        while srv.metric("ionet_sessions") > 0:
            assert time.monotonic() < deadline, "departed sessions still hold their slots"
            time.sleep(0.05)
        got = asyncio.run(stream(srv, SAMPLES, device_id="after-them", attachment="handheld"))
        inferred = sum(v for (name, _), v in srv.metrics().items() if name == "ionet_windows_total")
        abandoned = sum(
            v for (name, _), v in srv.metrics().items() if name == "ionet_windows_abandoned_total"
        )
    assert got.end["type"] == "end" and len(got.poses) == 40  # admitted: the slots are free
    assert abandoned > 0 and inferred - 40 < 3 * 200  # the rest of each frame never inferred


def test_json_frames_have_a_smaller_limit_than_binary_ones(tmp_path: Path) -> None:
    """Parsing JSON samples holds the event loop; a JSON frame over IONET_MAX_JSON_FRAME_BYTES
    is refused before parsing, and the message says what to send instead."""
    rows = np.tile(frame(0), (20, 1))  # 200 samples: ~12 KB of JSON, 6.4 KB of binary
    env = {"IONET_MAX_JSON_FRAME_BYTES": "8192"}
    with serve(tmp_path / "ionet.log", env=env) as srv:
        url = f"{srv.ws}/v1/stream?device_id=json-big"
        big = json_frame(0, rows)
        assert 8192 < len(big) < int(SERVER_ENV["IONET_MAX_FRAME_BYTES"])
        got, code, _ = asyncio.run(closing(url, HELLO, big))
        fine = asyncio.run(closing(url, HELLO, binary_frame(0, rows), json.dumps({"type": "end"})))
    assert got[-1]["code"] == "frame_too_big" and "binary" in got[-1]["message"] and code == 1009
    assert fine[1] == 1000 and fine[0][-1]["type"] == "end"


def test_a_frame_over_the_hard_cap_still_gets_its_error(server: Server) -> None:
    """Over twice IONET_MAX_FRAME_BYTES the socket layer cuts the message off unread."""
    limit = int(SERVER_ENV["IONET_MAX_FRAME_BYTES"])
    huge = b"\0" * (2 * limit + 1)
    got, code, _ = asyncio.run(closing(f"{server.ws}/v1/stream?device_id=huge", HELLO, huge))
    assert got[-1]["code"] == "frame_too_big" and code == 1009
