"""`POST /v1/trajectory`: JSON and CSV bodies, limits and every bad-input code."""

from __future__ import annotations

import io
import json
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from conftest import SERVER_ENV, Server, serve, walk
from ionet.api.jobs.schemas import TrajectoryResponse

SAMPLES = walk("pocket", 6.0, seed=3)
JSON = "application/json"


def csv_body(samples: np.ndarray) -> bytes:
    buf = io.StringIO()
    np.savetxt(buf, samples, delimiter=",", fmt="%.17g", header="t,ax,ay,az,gx,gy,gz", comments="")
    return buf.getvalue().encode()


def test_json_trajectory(server: Server, models: list[dict[str, str]]) -> None:
    r = server.post(
        "/v1/trajectory",
        json={
            "samples": SAMPLES.tolist(),
            "attachment": "pocket",
            "initial": {"x": 1.0, "y": -2.0, "psi": 0.5},
        },
    )
    assert r.status_code == 200, r.text
    body = r.json()
    poses = body["poses"]
    assert len(poses) == (len(SAMPLES) - 1) // 10
    assert {p["attachment"] for p in poses} == {"pocket"}
    # A stream's pose fields, in its order, `moving` a JSON boolean (docs/protocol.md).
    assert {tuple(p) for p in poses} == {
        ("t", "x", "y", "psi", "attachment", "moving", "cov", "sigma_heading", "frame")
    }
    assert {type(p["moving"]) for p in poses} == {bool}
    assert body["segments"] == [{"t0": poses[0]["t"], "t1": poses[-1]["t"], "attachment": "pocket"}]
    assert body["model"]["models"] == models
    assert body["counters"]["samples"] == len(SAMPLES)
    # The initial pose is where integration starts: the first stride moves little from it.
    assert abs(poses[0]["x"] - 1.0) < 0.5 and abs(poses[0]["y"] + 2.0) < 0.5


def test_the_answer_is_the_documented_schema(server: Server) -> None:
    # The worker writes the JSON by hand (api/jobs/process.py); the schema documents it.
    body = server.post("/v1/trajectory", json={"samples": SAMPLES.tolist()}).json()
    assert TrajectoryResponse.model_validate(body, strict=True).model_dump() == body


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


def test_non_finite_rows_are_dropped_and_counted_as_on_a_stream(server: Server) -> None:
    rows = SAMPLES.copy()
    rows[30, 6] = np.nan
    rows[60, 0] = np.inf
    before = server.metric("ionet_samples_dropped_total", reason="non_finite")
    as_csv = server.post(
        "/v1/trajectory", content=csv_body(rows), headers={"Content-Type": "text/csv"}
    )
    assert as_csv.status_code == 200, as_csv.text
    body = as_csv.json()
    assert body["counters"]["dropped_nonfinite"] == 2
    assert body["counters"]["samples"] == len(rows) - 2
    assert np.isfinite([[p["x"], p["y"], p["psi"]] for p in body["poses"]]).all()
    text = json.dumps({"samples": rows.tolist()})  # NaN and Infinity, as Python's json writes
    as_json = server.post("/v1/trajectory", content=text, headers={"Content-Type": JSON})
    assert as_json.status_code == 200, as_json.text
    assert as_json.json()["poses"] == body["poses"]
    assert server.metric("ionet_samples_dropped_total", reason="non_finite") == before + 4


BAD = [
    ("bad_json", 400, b'{"samples": [[0, 1,', "application/json"),
    ("bad_samples", 400, b'{"samples": [[0, 1, 2, 3]]}', "application/json"),
    ("bad_samples", 400, b'{"samples": []}', "application/json"),
    ("bad_samples", 400, b'{"attachment": "pocket"}', "application/json"),
    ("bad_samples", 400, b"t,ax,ay\n0,1,2\n", "text/csv"),
    (
        "bad_attachment",
        422,
        b'{"samples": [[0,0,0,9.8,0,0,0]], "attachment": "car"}',
        "application/json",
    ),
    (
        "bad_initial",
        422,
        b'{"samples": [[0,0,0,9.8,0,0,0]], "initial": {"x": "a"}}',
        "application/json",
    ),
    (
        "bad_initial",
        422,
        b'{"samples": [[0,0,0,9.8,0,0,0]], "initial": {"y": 1e308}}',
        "application/json",
    ),
    ("unsupported_media_type", 415, b"<xml/>", "application/xml"),
]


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
    r = server.post(
        "/v1/trajectory", content=b" " * (limit + 1), headers={"Content-Type": "application/json"}
    )
    assert r.status_code == 413
    assert r.json() == {
        "code": "too_large",
        "message": f"body of {limit + 1} bytes; the limit is {limit}",
    }


def sparse_rows(n: int, step_s: float = 0.24) -> np.ndarray:
    """`n` samples `step_s` apart: each step just under the 0.25 s gap rule."""
    rows = walk("handheld", n / 100.0)[:n].copy()
    rows[:, 0] = np.arange(n) * step_s
    return rows


def test_sparse_timestamps_are_refused_by_their_grid_cost(server: Server) -> None:
    # ~470 KB of CSV, under the row limit; bridged at 24 grid samples a row it made 32 000
    # windows (15 s here, 78 s and 1.5 GB on the box); now its grid cost is known
    # from the timestamps and refused before any window is cut.
    limit = int(SERVER_ENV["IONET_MAX_REST_SAMPLES"])
    rows = sparse_rows(13_450)
    body = csv_body(rows)
    assert len(rows) <= limit and len(body) > 400_000
    windows = sum(v for (k, _), v in server.metrics().items() if k == "ionet_windows_total")
    start = time.monotonic()
    r = server.post("/v1/trajectory", content=body, headers={"Content-Type": "text/csv"})
    took = time.monotonic() - start
    assert r.status_code == 413, r.text
    assert r.json()["code"] == "too_large" and "grid samples" in r.json()["message"]
    assert f"the limit is {limit}" in r.json()["message"]
    assert sum(v for (k, _), v in server.metrics().items() if k == "ionet_windows_total") == windows
    assert took < 30.0  # parse and count only (about a second unloaded)


def test_sparse_timestamps_under_the_limit_give_a_bounded_result(server: Server) -> None:
    rows = sparse_rows(2_000)
    before = server.metric("ionet_errors_total", code="sparse_gap")
    r = server.post("/v1/trajectory", json={"samples": rows.tolist()})
    assert r.status_code == 200, r.text
    c = r.json()["counters"]
    # At most 26 + 5 grid samples a row, so at most a tenth of that in windows.
    assert c["gaps_sparse"] > 1000 and c["segments"] == c["gaps_sparse"] + 1
    assert c["windows"] <= (26 + 5 * len(rows)) // 10 < 24 * len(rows) // 10
    assert server.metric("ionet_errors_total", code="sparse_gap") == before + c["gaps_sparse"]


def children(pid: int) -> set[int]:
    """Direct child processes of `pid` (Linux /proc)."""
    out = set()
    for task in Path(f"/proc/{pid}/task").iterdir():
        out |= {int(p) for p in (task / "children").read_text().split()}
    return out


def alive(pid: int) -> bool:
    """Running (not gone, nor a zombie awaiting its reaper)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(") ")[1][0] != "Z"
    except FileNotFoundError:
        return False


def test_rest_beyond_its_queue_is_refused_503_and_workers_stop_with_the_server(
    tmp_path: Path,
) -> None:
    # A job of ~12 000 windows in the one worker; no request may wait behind it.
    big = csv_body(walk("handheld", 1200.0, seed=5))
    env = {
        "IONET_REST_QUEUE": "0",
        "IONET_MAX_REST_SAMPLES": "200000",
        "IONET_MAX_BODY_BYTES": str(2 * len(big)),
    }
    with serve(tmp_path / "ionet.log", env=env) as srv:
        workers = children(srv.pid)
        assert len(workers) >= 1  # the REST worker (and multiprocessing's tracker)
        with ThreadPoolExecutor(1) as pool:
            first = pool.submit(
                srv.post, "/v1/trajectory", content=big, headers={"Content-Type": "text/csv"}
            )
            time.sleep(1.0)
            refused = srv.post("/v1/trajectory", json={"samples": SAMPLES.tolist()})
            assert not first.done(), "the big job ended too soon to test a queue"
            assert refused.status_code == 503, refused.text
            assert refused.json()["code"] == "overloaded"
            assert int(refused.headers["Retry-After"]) >= 1
            assert first.result().status_code == 200
        after = srv.post("/v1/trajectory", json={"samples": SAMPLES.tolist()})
        assert after.status_code == 200, after.text
        assert srv.metric("ionet_errors_total", code="overloaded") == 1
    deadline = time.monotonic() + 10  # the resource tracker exits once the server has
    while (left := [p for p in workers if alive(p)]) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not left, [Path(f"/proc/{p}/cmdline").read_text() for p in left]
    assert "Traceback" not in srv.log.read_text(), srv.log.read_text()


def test_rest_workers_end_when_the_server_is_killed(tmp_path: Path) -> None:
    with serve(tmp_path / "ionet.log") as srv:
        workers = children(srv.pid)
        assert workers
        srv.kill()  # -9: no shutdown runs; the workers must notice on their own
    deadline = time.monotonic() + 15
    while (left := [p for p in workers if alive(p)]) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not left, [Path(f"/proc/{p}/cmdline").read_text() for p in left]


def test_fixes_put_every_pose_in_the_world_frame_and_an_outlier_is_rejected(server: Server) -> None:
    samples = walk("handheld", 60.0, seed=4)
    plain = server.post("/v1/trajectory", json={"samples": samples.tolist()}).json()["poses"]
    end = plain[-1]
    fixes = [
        {"t": 1.0, "x": 100.0, "y": 200.0, "sigma_m": 1.0},
        {"t": 30.0, "x": 100.0 + plain[290]["x"], "y": 200.0 + plain[290]["y"], "sigma_m": 1.0},
        {"t": 45.0, "x": 900.0, "y": 200.0, "sigma_m": 1.0},  # hundreds of metres off
    ]
    body = server.post("/v1/trajectory", json={"samples": samples.tolist(), "fixes": fixes}).json()
    assert (body["fixes_used"], body["fixes_rejected"]) == (2, 1)
    assert body["counters"]["fixes_rejected"] == 1
    poses = body["poses"]
    assert {p["frame"] for p in poses if p["t"] >= 1.0} == {"world"}
    assert poses[0]["frame"] == "local" and plain[-1]["frame"] == "local"
    assert plain[300]["cov"][0] < plain[-1]["cov"][0]  # without fixes it grows
    # The fixes agree with the dead reckoning shifted by (100, 200): so does its end.
    assert abs(poses[-1]["x"] - (end["x"] + 100.0)) < 2.0
    assert abs(poses[-1]["y"] - (end["y"] + 200.0)) < 2.0
    bad = server.post(
        "/v1/trajectory",
        json={"samples": samples.tolist(), "fixes": [{"t": 1.0, "x": 0, "y": 0, "sigma_m": 0}]},
    )
    assert bad.status_code == 422 and bad.json()["code"] == "bad_fix"


def test_smooth_answers_every_pose_in_the_world_frame(server: Server) -> None:
    samples = walk("handheld", 40.0, seed=8)
    plain = server.post("/v1/trajectory", json={"samples": samples.tolist()}).json()["poses"]
    fixes = [
        {"t": plain[k]["t"], "x": 50.0 - plain[k]["y"], "y": 20.0 + plain[k]["x"], "sigma_m": 1.0}
        for k in (20, 150, 390)
    ]  # the track turned 90 degrees
    body = {"samples": samples.tolist(), "fixes": fixes}
    forward = server.post("/v1/trajectory", json=body).json()
    smooth = server.post("/v1/trajectory", json=body | {"smooth": True}).json()
    assert {p["frame"] for p in smooth["poses"]} == {"world"} and smooth["fixes_used"] == 3
    assert forward["poses"][0]["frame"] == "local"
    # The fixes are the track itself, turned and moved: so is the smoothed track, at them.
    for k, fix in zip((20, 150, 390), fixes, strict=True):
        p = smooth["poses"][k]
        assert abs(p["x"] - fix["x"]) < 0.5 and abs(p["y"] - fix["y"]) < 0.5
    assert TrajectoryResponse.model_validate(smooth, strict=True).model_dump() == smooth
