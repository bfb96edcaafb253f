"""`POST /v1/trajectory`: JSON and CSV bodies, limits and every bad-input code."""

from __future__ import annotations

import io

import numpy as np
import pytest

from conftest import SERVER_ENV, Server, walk

SAMPLES = walk("pocket", 6.0, seed=3)


def csv_body(samples: np.ndarray) -> bytes:
    buf = io.StringIO()
    np.savetxt(buf, samples, delimiter=",", fmt="%.17g", header="t,ax,ay,az,gx,gy,gz", comments="")
    return buf.getvalue().encode()


def test_json_trajectory(server: Server, models: list[dict[str, str]]) -> None:
    r = server.post(
        "/v1/trajectory",
        json={"samples": SAMPLES.tolist(), "attachment": "pocket",
              "initial": {"x": 1.0, "y": -2.0, "psi": 0.5}},
    )  # fmt: skip
    assert r.status_code == 200, r.text
    body = r.json()
    poses = body["poses"]
    assert len(poses) == (len(SAMPLES) - 1) // 10
    assert {p["attachment"] for p in poses} == {"pocket"}
    assert body["segments"] == [{"t0": poses[0]["t"], "t1": poses[-1]["t"], "attachment": "pocket"}]
    assert body["model"]["models"] == models
    assert body["counters"]["samples"] == len(SAMPLES)
    # The initial pose is where integration starts: the first stride moves little from it.
    assert abs(poses[0]["x"] - 1.0) < 0.5 and abs(poses[0]["y"] + 2.0) < 0.5


def test_csv_gives_the_json_poses(server: Server) -> None:
    as_json = server.post("/v1/trajectory", json={"samples": SAMPLES.tolist()}).json()
    as_csv = server.post(
        "/v1/trajectory", content=csv_body(SAMPLES), headers={"Content-Type": "text/csv"}
    )
    assert as_csv.status_code == 200, as_csv.text
    assert as_csv.json()["poses"] == as_json["poses"]


def test_dropped_samples_are_counted(server: Server) -> None:
    rows = SAMPLES.copy()
    rows[50, 0] = rows[49, 0]  # a duplicate time
    rows[80, 0] = rows[70, 0]  # a time going backwards
    before = server.metric("ionet_samples_dropped_total", reason="out_of_order")
    r = server.post("/v1/trajectory", json={"samples": rows.tolist()})
    counters = r.json()["counters"]
    assert counters["dropped_duplicate"] == 1 and counters["dropped_out_of_order"] == 1
    assert counters["samples"] == len(rows) - 2
    assert server.metric("ionet_samples_dropped_total", reason="out_of_order") == before + 1


BAD = [
    ("bad_json", 400, b'{"samples": [[0, 1,', "application/json"),
    ("bad_samples", 400, b'{"samples": [[0, 1, 2, 3]]}', "application/json"),
    ("bad_samples", 400, b'{"samples": []}', "application/json"),
    ("bad_samples", 400, b'{"samples": [[0, 0, 0, 9.8, 0, 0, NaN]]}', "application/json"),
    ("bad_samples", 400, b'{"attachment": "pocket"}', "application/json"),
    ("bad_samples", 400, b"t,ax,ay\n0,1,2\n", "text/csv"),
    ("bad_attachment", 422, b'{"samples": [[0,0,0,9.8,0,0,0]], "attachment": "car"}',
     "application/json"),
    ("bad_initial", 422, b'{"samples": [[0,0,0,9.8,0,0,0]], "initial": {"x": "a"}}',
     "application/json"),
    ("unsupported_media_type", 415, b"<xml/>", "application/xml"),
]  # fmt: skip


@pytest.mark.parametrize(("code", "status", "body", "media"), BAD, ids=[b[0] for b in BAD])
def test_bad_input(server: Server, code: str, status: int, body: bytes, media: str) -> None:
    before = server.metric("ionet_errors_total", code=code)
    r = server.post("/v1/trajectory", content=body, headers={"Content-Type": media})
    assert r.status_code == status, r.text
    assert r.json()["code"] == code and r.json()["message"]
    assert server.metric("ionet_errors_total", code=code) == before + 1


def test_too_many_samples_is_413(server: Server) -> None:
    limit = int(SERVER_ENV["IONET_MAX_REST_SAMPLES"])
    rows = walk("handheld", (limit + 1) / 100.0)[: limit + 1]
    r = server.post("/v1/trajectory", content=csv_body(rows), headers={"Content-Type": "text/csv"})
    assert r.status_code == 413
    assert r.json()["code"] == "too_large" and str(limit) in r.json()["message"]


def test_too_big_a_body_is_413(server: Server) -> None:
    limit = int(SERVER_ENV["IONET_MAX_BODY_BYTES"])
    r = server.post("/v1/trajectory", content=b" " * (limit + 1),
                    headers={"Content-Type": "application/json"})  # fmt: skip
    assert r.status_code == 413
    assert r.json() == {"code": "too_large", "message": f"body of {limit + 1} bytes; "
                        f"the limit is {limit}"}  # fmt: skip
