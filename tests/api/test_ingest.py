"""Sensor Logger HTTP push against a real server: poses via GET and the watch socket.

A recording is cut into 1 s pushes as the app sends them, in Android's convention (m/s^2,
+9.81 up; half the pushes with `totalacceleration`, half with `accelerometer` + `gravity`)
and in iOS's (in g, sign-flipped), with one push sent twice, two swapped and the app's test
message first. The poses read back equal REST's on the same samples.
"""

from __future__ import annotations

import asyncio
import json
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pymap3d
import pytest
from websockets.asyncio.client import connect as ws_connect

from conftest import Server, serve, walk
from ionet.api.ingest.convention import STANDARD_GRAVITY
from ionet.api.ingest.routes import INLINE_BYTES
from ionet.core.readers import load_recording

EPOCH_NS = 1_765_800_000_000_000_000
SECONDS = 20


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    """A server of this module's own: pushed sessions stay open (until 5 min without a
    push), which other modules' checks that every session closed must not see."""
    with serve(tmp_path_factory.mktemp("ingest") / "ionet.log") as srv:
        yield srv
    assert "Traceback" not in srv.log.read_text(), srv.log.read_text()


def _recording(data_root: Path | None) -> np.ndarray:
    if data_root is None:
        return walk("handheld", SECONDS + 1.0, seed=3)[: SECONDS * 100]
    rec = load_recording(data_root / "oxiod/handheld/data1/syn/imu4.csv")
    return np.column_stack([rec.t, rec.imu])[: SECONDS * 100]


@pytest.fixture(scope="module")
def samples(request: pytest.FixtureRequest) -> tuple[np.ndarray, np.ndarray]:
    """(times in ns since the epoch, rows [t, ax..gz] with t = ns / 1e9)."""
    try:
        rows = _recording(request.getfixturevalue("data_root"))
    except pytest.skip.Exception:
        rows = _recording(None)
    ns = EPOCH_NS + np.round((rows[:, 0] - rows[0, 0]) * 1e9).astype(np.int64)
    return ns, np.column_stack([ns / 1e9, rows[:, 1:]])


def _entries(name: str, ns: np.ndarray, xyz: np.ndarray, as_str: bool) -> list[dict[str, Any]]:
    return [
        {
            "name": name,
            "time": str(t) if as_str else int(t),
            "accuracy": 3,
            "values": {"x": v[0], "y": v[1], "z": v[2]},
        }
        for t, v in zip(ns.tolist(), xyz.tolist(), strict=True)
    ]


def pushes(ns: np.ndarray, rows: np.ndarray, ios: bool) -> list[dict[str, Any]]:
    """1 s pushes of the app; gravity is the acceleration's 1 s moving mean."""
    acc, gyro = rows[:, 1:4], rows[:, 4:7]
    kernel = np.ones(100) / 100
    gravity = np.column_stack([np.convolve(acc[:, k], kernel, "same") for k in range(3)])
    out = []
    for i, lo in enumerate(range(0, len(ns), 100)):
        s = slice(lo, lo + 100)
        if ios:  # CoreMotion: in g, the negative of specific force
            payload = _entries(
                "accelerometer", ns[s], -(acc[s] - gravity[s]) / STANDARD_GRAVITY, True
            )
            payload += _entries("gravity", ns[s], -gravity[s] / STANDARD_GRAVITY, True)
        elif i % 2 == 0:
            payload = _entries("totalacceleration", ns[s], acc[s], False)
        else:
            payload = _entries("accelerometer", ns[s], acc[s] - gravity[s], False)
            payload += _entries("gravity", ns[s], gravity[s], False)
        payload += _entries("gyroscope", ns[s], gyro[s], ios)
        payload += [{"name": "orientation", "time": int(ns[lo]), "values": {"qw": 1.0}}]
        out.append(
            {"messageId": i, "sessionId": "rec-1", "deviceId": "app-uuid", "payload": payload}
        )
    return out


def shuffled(batches: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The test message, push 5 twice, pushes 8 and 9 swapped."""
    order = [*range(6), 5, *range(6, 8), 9, 8, *range(10, len(batches))]
    return [
        {"messageId": -1, "sessionId": "rec-1", "deviceId": "x", "payload": [{"name": "test"}]},
        *(batches[i] for i in order),
    ]


def rest_poses(server: Server, rows: np.ndarray) -> list[dict[str, Any]]:
    r = server.post("/v1/trajectory", json={"samples": rows.tolist()})
    assert r.status_code == 200, r.text
    return list(r.json()["poses"])


def poll_poses(server: Server, device: str, count: int) -> dict[str, Any]:
    deadline = time.monotonic() + 60
    while True:
        r = server.get(f"/v1/devices/{device}/poses?limit=2000")
        if r.status_code == 200 and len(r.json()["poses"]) >= count:
            return dict(r.json())
        assert time.monotonic() < deadline, f"{device}: {r.status_code} {r.text[:300]}"
        time.sleep(0.2)


def assert_same_poses(got: list[dict[str, Any]], want: list[dict[str, Any]]) -> None:
    assert len(got) == len(want) > 150
    g = np.array([[p["t"], p["x"], p["y"], p["psi"]] for p in got])
    w = np.array([[p["t"], p["x"], p["y"], p["psi"]] for p in want])
    np.testing.assert_array_equal(g[:, 0], w[:, 0])
    worst = float(np.abs(g - w).max())
    print(f"pushed vs REST: {len(g)} poses, max |difference| {worst:.3g}")
    np.testing.assert_allclose(g[:, 1:], w[:, 1:], rtol=0, atol=1e-5)
    assert [p["attachment"] for p in got] == [p["attachment"] for p in want]
    assert [p["moving"] for p in got] == [p["moving"] for p in want]


async def push_and_watch(
    server: Server, batches: list[dict[str, Any]], query: str, device: str, count: int
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """POST every batch while a watcher of `device` collects `count` poses; (answers, watched)."""
    import httpx

    watched: list[dict[str, Any]] = []
    async with ws_connect(f"{server.ws}/v1/watch?device_id={device}") as ws:
        first = json.loads(await ws.recv())
        assert first["type"] == "watching" and first["device_id"] == device

        async def collect() -> None:
            while len(watched) < count:
                msg = json.loads(await ws.recv())
                if msg["type"] == "pose":
                    watched.append(msg)

        watcher = asyncio.create_task(collect())
        answers = []
        async with httpx.AsyncClient(base_url=server.http, trust_env=False, timeout=30) as http:
            for batch in batches:
                r = await http.post(f"/v1/ingest/sensor-logger{query}", json=batch)
                answers.append({"status_code": r.status_code, **r.json()})
        await asyncio.wait_for(watcher, 60)
    return answers, watched


@pytest.mark.parametrize(
    ("ios", "query", "device"),
    [(False, "", "app-uuid"), (True, "?device_id=iphone-1", "iphone-1")],
    ids=["android", "ios"],
)
def test_sensor_logger_pushes_give_rest_poses(
    server: Server, samples: tuple[np.ndarray, np.ndarray], ios: bool, query: str, device: str
) -> None:
    ns, rows = samples
    want = rest_poses(server, rows)
    answers, watched = asyncio.run(
        push_and_watch(server, shuffled(pushes(ns, rows, ios)), query, device, len(want))
    )
    assert all(a["status_code"] == 200 for a in answers), answers
    assert answers[0]["test"] is True
    assert [a["status"] for a in answers[1:]].count("duplicate") == 1
    assert {a.get("frame") for a in answers[1:] if a["status"] == "ok"} == {
        "ios" if ios else "android"
    }
    assert answers[1]["ignored"] == 1  # the orientation entry
    got = poll_poses(server, device, len(want))
    assert got["session"] == answers[1]["session"]
    assert_same_poses(got["poses"], want)
    assert_same_poses(watched, want)
    later = server.get(f"/v1/devices/{device}/poses?since={want[-11]['t']}").json()["poses"]
    assert [p["t"] for p in later] == [p["t"] for p in want[-10:]]


def test_frame_parameter_overrides_the_posture_rule(
    server: Server, samples: tuple[np.ndarray, np.ndarray]
) -> None:
    ns, rows = samples
    upside_down = rows.copy()  # a phone started face down: the posture rule would guess iOS
    upside_down[:, [2, 3, 5, 6]] *= -1  # turned 180 degrees about its x axis
    batch = pushes(ns[:300], upside_down[:300], ios=False)[0]
    r = server.post("/v1/ingest/sensor-logger?frame=android&device_id=face-down", json=batch)
    assert r.status_code == 200 and r.json()["frame"] == "android", r.text
    r = server.post("/v1/ingest/sensor-logger?device_id=face-down-2", json=batch)
    assert r.json()["frame"] == "ios"


@pytest.mark.parametrize(
    ("query", "body", "status", "code"),
    [
        ("?device_id=d1", b"{not json", 400, "bad_json"),
        ("?device_id=d1", b'{"payload": 3}', 400, "bad_samples"),
        (
            "",
            b'{"payload": [{"name": "gyroscope", "time": 1, "values": {"x": 0, "y": 0, "z": 0}}]}',
            400,
            "bad_device_id",
        ),
        (
            "?device_id=d1&frame=windows",
            b'{"payload": [{"name": "gyroscope"}]}',
            400,
            "bad_parameter",
        ),
        (
            "?device_id=d1",
            b'{"payload": [{"name": "gyroscope", "time": "soon", "values": {}}]}',
            400,
            "bad_samples",
        ),
        (
            "?device_id=d1",
            b'{"payload": [{"name": "accelerometer", "time": 1, '
            b'"values": {"x": 0, "y": 0, "z": 1}}]}',
            400,
            "bad_samples",
        ),
        (
            "?device_id=d1",
            b'{"payload": [{"name": "gyroscope", "time": 9223372036854775808, '
            b'"values": {"x": 0, "y": 0, "z": 0}}]}',
            400,
            "bad_samples",
        ),
    ],
    ids=[
        "not-json",
        "payload-not-list",
        "no-device",
        "bad-frame",
        "bad-time",
        "no-gyroscope",
        "time-beyond-int64",
    ],
)
def test_bad_pushes_get_clear_errors(
    server: Server, query: str, body: bytes, status: int, code: str
) -> None:
    before = server.metric("ionet_errors_total", code=code)
    r = server.post(f"/v1/ingest/sensor-logger{query}", content=body)
    assert (r.status_code, r.json()["code"]) == (status, code), r.text
    assert r.json()["message"]
    assert server.metric("ionet_errors_total", code=code) == before + 1


def test_empty_payload_is_the_test_message(server: Server) -> None:
    r = server.post("/v1/ingest/sensor-logger", json={"messageId": 0, "payload": []})
    assert r.status_code == 200 and r.json() == {"status": "ok", "test": True}


def test_poses_of_an_unknown_device_or_bad_since(server: Server) -> None:
    r = server.get("/v1/devices/never-seen/poses")
    assert (r.status_code, r.json()["code"]) == (404, "unknown_device")
    r = server.get("/v1/devices/never-seen/poses?since=nan")
    assert (r.status_code, r.json()["code"]) == (400, "bad_parameter")


def test_a_new_session_id_starts_a_new_session(
    server: Server, samples: tuple[np.ndarray, np.ndarray]
) -> None:
    ns, rows = samples
    first = pushes(ns[:300], rows[:300], ios=False)
    url = "/v1/ingest/sensor-logger?device_id=switcher"
    answers = [server.post(url, json=batch).json() for batch in first]
    assert [a["status"] for a in answers] == ["ok"] * 3
    old = poll_poses(server, "switcher", 1)["session"]
    second = {**pushes(ns[300:600], rows[300:600], ios=False)[0], "sessionId": "rec-2"}
    r = server.post(url, json=second)
    assert r.status_code == 200 and r.json()["session"] != old
    assert server.get("/v1/devices/switcher/poses").json()["session"] == r.json()["session"]


def test_a_backlog_pushed_without_pause_lands_whole(tmp_path: Path) -> None:
    """A 100 s walk pushed as 1 s batches as fast as the client can (an app after a dead
    spot), to a server queueing 20 s of a device: every batch is answered 200, or 503 with a
    Retry-After and 200 when retried then, and every pose is REST's."""
    rows = walk("handheld", 101.0, seed=31)[:10_000]
    ns = EPOCH_NS + np.round((rows[:, 0] - rows[0, 0]) * 1e9).astype(np.int64)
    rows = np.column_stack([ns / 1e9, rows[:, 1:]])
    env = {"IONET_INGEST_QUEUE_S": "20"}
    with serve(tmp_path / "ionet.log", env=env) as srv:
        refused = []
        for push in pushes(ns, rows, ios=False):
            while (r := srv.post("/v1/ingest/sensor-logger", json=push)).status_code == 503:
                assert r.json()["code"] == "overloaded", r.text
                refused.append(float(r.headers["Retry-After"]))
                time.sleep(refused[-1])
            assert r.status_code == 200, r.text
        want = rest_poses(srv, rows)
        got = poll_poses(srv, "app-uuid", len(want))
    assert refused and all(1 <= wait <= 20 for wait in refused)
    assert_same_poses(got["poses"], want)


def test_a_big_push_is_read_by_a_worker_alike(server: Server) -> None:
    """A push over INLINE_BYTES is read in a REST worker process, not on the event loop: its
    poses are the same as REST's, and a bad one is refused alike."""
    rows = walk("handheld", 21.0, seed=32)[:2000]
    ns = EPOCH_NS + np.round((rows[:, 0] - rows[0, 0]) * 1e9).astype(np.int64)
    rows = np.column_stack([ns / 1e9, rows[:, 1:]])
    batches = pushes(ns, rows, ios=True)  # each with the same sensors: one push of all
    whole = {
        **batches[0],
        "sessionId": "big-1",
        "payload": [e for b in batches for e in b["payload"]],
    }
    body = json.dumps(whole).encode()
    assert len(body) > INLINE_BYTES
    r = server.post("/v1/ingest/sensor-logger?device_id=big-push", content=body)
    assert r.status_code == 200 and r.json()["samples"] == 2000, r.text
    got = poll_poses(server, "big-push", 199)
    assert_same_poses(got["poses"], rest_poses(server, rows))
    whole["payload"][5]["values"]["x"] = "1e999"
    bad = server.post("/v1/ingest/sensor-logger?device_id=big-bad", content=json.dumps(whole))
    assert (bad.status_code, bad.json()["code"]) == (400, "bad_samples"), bad.text


LAT0, LON0 = 51.7520, -1.2577


def test_location_entries_become_fixes_in_the_world_frame(
    server: Server, samples: tuple[np.ndarray, np.ndarray]
) -> None:
    """Location entries on the walk's dead reckoning every 4 s, one without an accuracy and one
    with iOS's invalid -1 (skipped, counted): the poses read back are REST's for the same
    geodetic fixes, in the world frame from the first fix on."""
    ns, rows = samples
    plain = rest_poses(server, rows)
    batches = pushes(ns, rows, ios=False)
    fixes = []
    for j in (1, 5, 9, 13, 17):  # the pose of stride 10j - 1 ends at sample 100j, 1 s apart
        east, north = (plain[10 * j - 1][k] - plain[9][k] for k in ("x", "y"))
        lat, lon, _ = pymap3d.enu2geodetic(east, north, 0.0, LAT0, LON0, 0.0)
        values = {
            "latitude": float(lat),
            "longitude": float(lon),
            "altitude": 60.0,
            "horizontalAccuracy": 2.0,
            "speed": 1.2,
            "bearing": 10.0,
        }
        batches[j]["payload"].append(
            {"name": "location", "time": int(ns[100 * j]), "values": values}
        )
        fixes.append(
            {"t": int(ns[100 * j]) / 1e9, "lat": float(lat), "lon": float(lon), "sigma_m": 2.0}
        )
    unusable = {"latitude": LAT0, "longitude": LON0}
    batches[3]["payload"].append({"name": "location", "time": int(ns[300]), "values": unusable})
    batches[7]["payload"].append(
        {
            "name": "location",
            "time": int(ns[700]),
            "values": {**unusable, "horizontalAccuracy": -1.0},
        }
    )
    answers = [
        server.post("/v1/ingest/sensor-logger?device_id=geo-logger", json=b).json() for b in batches
    ]
    assert sum(a["fixes"] for a in answers) == 5 and sum(a["fixes_skipped"] for a in answers) == 2
    assert answers[1]["fixes"] == 1 and answers[1]["ignored"] == 1  # the orientation entry
    r = server.post("/v1/trajectory", json={"samples": rows.tolist(), "fixes": fixes})
    assert r.status_code == 200, r.text[:300]
    assert r.json()["anchor"] == {"lat": fixes[0]["lat"], "lon": fixes[0]["lon"]}
    want = r.json()["poses"]
    got = poll_poses(server, "geo-logger", len(want))["poses"]
    assert_same_poses(got, want)
    assert [p["frame"] for p in got] == [p["frame"] for p in want]
    assert {p["frame"] for p in got if p["t"] >= fixes[0]["t"]} == {"world"}
    assert got[0]["frame"] == "local"
