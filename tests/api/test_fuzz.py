"""Property-based fuzzing (hypothesis) of stream frames and REST bodies against the real
server: no reply is anything but strict JSON, every close code is a documented one, and the
server never logs a traceback (the `server` fixture checks its log at the end)."""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import json
from typing import Any

import httpx
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from websockets.asyncio.client import connect as ws_connect
from websockets.exceptions import ConnectionClosed

from conftest import Server
from ionet.api.wire.layout import HEADER, RECORD

DOCUMENTED_CLOSES = {1000, 1003, 1008, 1009, 1013}
FUZZ = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
_device = itertools.count()


def strict(text: str) -> Any:
    def refuse(name: str) -> None:
        raise ValueError(f"{name} in a reply")

    return json.loads(text, parse_constant=refuse)


def header(seq: int, count: int, flags: int) -> bytes:
    return np.array([(seq, count, flags)], dtype=HEADER).tobytes()


def records(vals: list[tuple[float, tuple[float, ...]]]) -> bytes:
    return np.array(vals, dtype=RECORD).tobytes()


def text_frame(msg: Any, mangle: int) -> str:
    text = json.dumps(msg)
    return text if mangle % 4 else text[: mangle // 4 % (len(text) + 1)]  # some cut short


def csv(rows: list[list[Any]]) -> bytes:
    return ("t,ax,ay,az,gx,gy,gz\n" + "\n".join(",".join(map(str, r)) for r in rows)).encode()


numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-20, 20),
    st.integers(-(10**30), 10**30),
    st.sampled_from([1e308, -1e308, 5e-324, 0.0, 9.81]),
)
json_values = st.recursive(
    st.none() | st.booleans() | numbers | st.text(max_size=20),
    lambda inner: st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=8), inner),
    max_leaves=30,
)
times = st.floats(-1e12, 1e12) | st.floats(0, 30)
rows = st.lists(st.tuples(times, *[numbers] * 6).map(list), max_size=30)
attachments = st.sampled_from(["auto", "handheld", "pocket", "car", ""]) | st.text(max_size=5)
messages = st.one_of(
    st.fixed_dictionaries({"type": st.just("imu"), "seq": st.integers(-5, 2**33), "samples": rows}),
    st.fixed_dictionaries({"type": st.just("attachment"), "value": attachments}),
    st.fixed_dictionaries(
        {"type": st.just("hello"), "attachment": attachments, "resume": st.booleans()}
    ),
    st.just({"type": "new_segment"}),
    st.dictionaries(st.sampled_from(["type", "seq", "samples", "value"]), json_values),
)
binary_frames = st.one_of(
    st.binary(max_size=200),
    st.builds(
        lambda head, rest: head + rest,
        st.builds(
            header, st.integers(0, 2**32 - 1), st.integers(0, 65535), st.sampled_from([0, 0, 0, 1])
        ),
        st.binary(max_size=320),
    ),
    st.builds(
        lambda seq, vals: header(seq, len(vals), 0) + records(vals),
        st.integers(0, 100),
        st.lists(st.tuples(times, st.tuples(*[st.floats(width=32)] * 6)), max_size=12),
    ),
)
frames = st.lists(
    st.one_of(
        st.builds(text_frame, messages, st.integers(0, 1000)),
        st.text(max_size=50),
        binary_frames,
    ),
    min_size=1,
    max_size=6,
)


async def exchange(server: Server, sent: list[str | bytes]) -> tuple[list[Any], int | None]:
    """Send the frames and an `end`; every reply, parsed strictly, and the close code."""
    url = f"{server.ws}/v1/stream?device_id=fuzz-{next(_device)}"
    replies = []
    async with ws_connect(url, max_size=None) as ws:
        with contextlib.suppress(ConnectionClosed):
            for raw in [*sent, '{"type": "end"}']:
                await ws.send(raw)
        with contextlib.suppress(ConnectionClosed):
            while True:
                raw = await asyncio.wait_for(ws.recv(), 30)
                assert isinstance(raw, str), "the server only sends text"
                replies.append(strict(raw))
    return replies, ws.close_code


@FUZZ
@given(sent=frames)
def test_stream_frames(server: Server, sent: list[str | bytes]) -> None:
    replies, code = asyncio.run(exchange(server, sent))
    assert code in DOCUMENTED_CLOSES
    for msg in replies:
        assert msg["type"] in {"ready", "pose", "error", "dropped", "end"}, msg
        if msg["type"] == "error":
            assert isinstance(msg["code"], str) and isinstance(msg["message"], str)
        if msg["type"] == "pose":
            assert np.isfinite([msg["x"], msg["y"], msg["psi"]]).all()
    if code == 1000:
        assert replies[-1]["type"] == "end"


bodies = st.one_of(
    st.fixed_dictionaries({"samples": rows, "attachment": attachments}).map(json.dumps),
    json_values.map(json.dumps),
    st.binary(max_size=300),
    rows.map(csv),
)


@FUZZ
@given(body=bodies, media=st.sampled_from(["application/json", "text/csv", "text/plain", ""]))
def test_rest_bodies(server: Server, body: bytes | str, media: str) -> None:
    headers = {"Content-Type": media} if media else {}
    r = httpx.post(
        server.http + "/v1/trajectory", content=body, headers=headers, timeout=60, trust_env=False
    )
    doc = strict(r.text)
    if r.status_code == 200:
        assert all(np.isfinite([p["x"], p["y"], p["psi"]]).all() for p in doc["poses"])
    else:
        assert r.status_code in {400, 413, 415, 422} and set(doc) == {"code", "message"}
