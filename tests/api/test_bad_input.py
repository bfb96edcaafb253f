"""Hostile inputs that used to get through: huge values, deep or huge JSON, lying binary
headers, multi-byte text, clock jumps, framework errors and the schema's constraints."""

from __future__ import annotations

import asyncio
import json
from typing import Any

import httpx
import numpy as np
import pytest

from conftest import SERVER_ENV, Server, closing, walk
from ionet.api.wire.layout import HEADER, MAX_RECORDS
from ionet_client import connect
from ionet_client.wire import binary_frame, json_frame

SAMPLES = walk("handheld", 4.0, seed=5)


def strict(text: str) -> Any:
    """JSON as RFC 8259 has it: NaN and Infinity are not JSON."""

    def refuse(name: str) -> None:
        raise ValueError(f"{name} in a reply")

    return json.loads(text, parse_constant=refuse)


async def session(server: Server, device: str, *frames: str | bytes) -> list[dict]:
    """Send `frames` after a hello, then `end`; every message until the close, strictly."""
    client = await connect(server.ws, device, attachment="handheld")
    for raw in frames:
        await client.ws.send(raw)
    await client.end()
    return [strict(raw) async for raw in client.ws]


def test_huge_finite_values_are_dropped_not_turned_into_nan(server: Server) -> None:
    rows = SAMPLES.copy()
    rows[105, 1] = 1e308  # acceleration
    rows[207, 5] = -1e300  # gyro
    before = server.metric("ionet_samples_dropped_total", reason="out_of_range")
    frames = [json_frame(k, rows[lo : lo + 10]) for k, lo in enumerate(range(0, 401, 10))]
    msgs = asyncio.run(session(server, "huge", *frames))
    errors = [m for m in msgs if m["type"] == "error"]
    assert [e["code"] for e in errors] == ["out_of_range"] * 2 and "1000 m/s^2" in errors[0][
        "message"
    ]
    poses = [m for m in msgs if m["type"] == "pose"]
    assert len(poses) == 40 and np.isfinite([[p["x"], p["y"], p["psi"]] for p in poses]).all()
    assert msgs[-1]["type"] == "end" and msgs[-1]["counters"]["samples"] == 399
    assert server.metric("ionet_samples_dropped_total", reason="out_of_range") == before + 2


def test_infinite_values_are_non_finite_not_out_of_range(server: Server) -> None:
    rows = SAMPLES.copy()
    rows[105, 2] = np.inf
    rows[207, 4] = -np.inf
    frames = [binary_frame(k, rows[lo : lo + 10]) for k, lo in enumerate(range(0, 401, 10))]
    msgs = asyncio.run(session(server, "infinite", *frames))
    assert [m["code"] for m in msgs if m["type"] == "error"] == ["non_finite"] * 2
    assert msgs[-1]["type"] == "end" and msgs[-1]["counters"]["dropped_nonfinite"] == 2


def test_rest_refuses_huge_values(server: Server) -> None:
    rows = SAMPLES.copy()
    rows[50, 3] = 1e308
    r = server.post("/v1/trajectory", json={"samples": rows.tolist()})
    assert r.status_code == 400 and r.json()["code"] == "bad_samples"
    assert r.json()["message"].startswith("samples[50] is beyond")
    # A CSV body's rows are numbered as a spreadsheet shows them: the header is row 1.
    csv = "t,ax,ay,az,gx,gy,gz\n" + "".join(",".join(map(repr, r)) + "\n" for r in rows.tolist())
    r = server.post("/v1/trajectory", content=csv, headers={"content-type": "text/csv"})
    assert r.status_code == 400 and r.json()["message"].startswith("row 52 is beyond"), r.text


DEEP = '{"type": "imu", "seq": 0, "samples": ' + "[" * 100_000 + "]" * 100_000 + "}"
BIG_INT = '{"type": "imu", "seq": ' + "9" * 5000 + ', "samples": []}'


@pytest.mark.parametrize("raw", [DEEP, BIG_INT, "[" * 9 + "]" * 9], ids=["deep", "int", "nine"])
def test_deep_or_huge_json_is_bad_json_and_survived(server: Server, raw: str) -> None:
    if len(raw.encode()) > int(SERVER_ENV["IONET_MAX_FRAME_BYTES"]):
        raw = raw[:30_000] + raw[-30_000:]  # the same depth problem, under the frame limit
    frames = [raw, json_frame(0, SAMPLES[:11])]
    msgs = asyncio.run(session(server, "deep", *frames))
    assert [m["code"] for m in msgs if m["type"] == "error"] == ["bad_json"]
    assert [m["type"] for m in msgs][-2:] == ["pose", "end"]


@pytest.mark.parametrize(
    "body",
    [
        DEEP.replace('"type": "imu", "seq": 0, ', ""),
        '{"samples": [[' + "1" * 5000 + ",0,0,9.8,0,0,0]]}",
    ],
)
def test_rest_deep_or_huge_json_is_bad_json(server: Server, body: str) -> None:
    r = server.post("/v1/trajectory", content=body, headers={"Content-Type": "application/json"})
    assert r.status_code == 400 and r.json()["code"] == "bad_json"


def test_binary_count_is_checked_before_counting(server: Server) -> None:
    lying = np.array([(7, MAX_RECORDS, 0)], dtype=HEADER).tobytes()
    before = server.metric("ionet_samples_total")
    msgs = asyncio.run(session(server, "liar", lying))
    assert [m["code"] for m in msgs if m["type"] == "error"] == ["bad_frame"]
    assert server.metric("ionet_samples_total") == before  # it held no record at all


def test_the_frame_limit_counts_bytes(server: Server) -> None:
    limit = int(SERVER_ENV["IONET_MAX_FRAME_BYTES"])
    text = json.dumps({"type": "attachment", "value": "ü" * (limit // 2 + 100)}, ensure_ascii=False)
    assert len(text) < limit < len(text.encode())
    got, code, _ = asyncio.run(closing(f"{server.ws}/v1/stream?device_id=wide", text))
    assert got[-1]["code"] == "frame_too_big" and code == 1009


def test_new_segment_recovers_from_a_clock_jump(server: Server) -> None:
    jumped = SAMPLES[200:201].copy()
    jumped[0, 0] = 1e6  # a clock that leapt 11 days ahead, then came back
    frames = [json_frame(k, SAMPLES[lo : lo + 10]) for k, lo in enumerate(range(0, 200, 10))]
    frames += [json_frame(20, jumped), json_frame(21, SAMPLES[201:211])]  # time_backwards
    frames += ['{"type": "new_segment"}']
    frames += [
        json_frame(22 + k, SAMPLES[lo : lo + 10]) for k, lo in enumerate(range(211, 401, 10))
    ]
    msgs = asyncio.run(session(server, "jumpy", *frames))
    assert [m["code"] for m in msgs if m["type"] == "error"] == ["time_backwards"]
    poses = [m for m in msgs if m["type"] == "pose"]
    after = [p for p in poses if 2.11 < p["t"] < 1e5]
    # The segment restarting at t=2.11 s gives a pose a stride on, then every 0.1 s.
    assert len(after) == 18 and after[0]["t"] == pytest.approx(2.21)
    assert msgs[-1]["counters"]["segments"] == 3  # before, the jumped sample, after


def test_every_error_body_has_code_and_message(server: Server) -> None:
    cases = {
        ("GET", "/no/such/path"): (404, "not_found"),
        ("GET", "/v1/trajectory"): (405, "method_not_allowed"),
        ("DELETE", "/v1/models"): (405, "method_not_allowed"),
    }
    for (method, path), (status, code) in cases.items():
        r = httpx.request(method, server.http + path, timeout=10, trust_env=False)
        assert (r.status_code, r.json()["code"]) == (status, code) and r.json()["message"]
        assert set(r.json()) == {"code", "message"}


def test_openapi_matches_the_checks(server: Server, models: list[dict]) -> None:
    spec = server.get("/openapi.json").json()
    body = spec["paths"]["/v1/trajectory"]["post"]["requestBody"]["content"]["application/json"]
    props = body["schema"]["properties"]
    assert props["samples"]["minItems"] == 1
    assert props["samples"]["items"]["minItems"] == props["samples"]["items"]["maxItems"] == 7
    assert props["attachment"]["enum"] == ["auto", *(m["attachment"] for m in models)]
    r = server.post("/v1/trajectory", json={"samples": []})
    assert r.status_code == 400 and r.json()["code"] == "bad_samples"
    r = server.post("/v1/trajectory", json={"samples": SAMPLES[:20].tolist(), "attachment": "car"})
    assert r.status_code == 422 and r.json()["code"] == "bad_attachment"
