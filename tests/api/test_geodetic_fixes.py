"""Geodetic fixes (lat, lon) against a real server: REST answers in the east-north frame of the
first one with its anchor, the stream gives REST's poses and a `frame_anchor`, bad ones are
refused (`bad_fix`) and a stream survives them."""

from __future__ import annotations

import asyncio
import json
from typing import Any

import pymap3d
import pytest

from conftest import Server, walk
from ionet.api.jobs.schemas import TrajectoryResponse
from ionet_client import connect

LAT0, LON0 = 51.7520, -1.2577
SAMPLES = walk("handheld", 30.0, seed=8)


def latlon(east: float, north: float) -> tuple[float, float]:
    lat, lon, _ = pymap3d.enu2geodetic(east, north, 0.0, LAT0, LON0, 0.0)
    return float(lat), float(lon)


def geodetic_fixes(plain: list[dict[str, Any]]) -> list[dict[str, float]]:
    """Fixes on the walk's own dead reckoning, its pose at 1 s put at (LAT0, LON0): at 1 s,
    15 s and 25 s (the poses of strides 9, 149 and 249)."""
    fixes = [{"t": 1.0, "lat": LAT0, "lon": LON0, "sigma_m": 1.0}]
    for t, k in ((15.0, 149), (25.0, 249)):
        lat, lon = latlon(plain[k]["x"] - plain[9]["x"], plain[k]["y"] - plain[9]["y"])
        fixes.append({"t": t, "lat": lat, "lon": lon, "sigma_m": 1.0})
    return fixes


def post(server: Server, fixes: list[dict[str, Any]]) -> dict[str, Any]:
    r = server.post("/v1/trajectory", json={"samples": SAMPLES.tolist(), "fixes": fixes})
    assert r.status_code == 200, r.text
    return dict(r.json())


@pytest.fixture(scope="module")
def plain(server: Server) -> list[dict[str, Any]]:
    return list(post(server, [])["poses"])


def test_rest_answers_in_the_east_north_frame_of_the_first_fix(
    server: Server, plain: list[dict[str, Any]]
) -> None:
    fixes = geodetic_fixes(plain)
    body = post(server, fixes)
    assert body["anchor"] == {"lat": LAT0, "lon": LON0}
    assert TrajectoryResponse.model_validate(body, strict=True).model_dump() == body
    assert body["fixes_used"] == 3 and body["fixes_rejected"] == 0
    poses = body["poses"]
    assert {p["frame"] for p in poses if p["t"] >= 1.0} == {"world"}
    # Metres east and north of the anchor: the metric fixes pymap3d makes of them give the
    # same poses, bit for bit (and such an answer has no anchor).
    metric = []
    for f in fixes:
        east, north, _ = pymap3d.geodetic2enu(f["lat"], f["lon"], 0.0, LAT0, LON0, 0.0)
        metric.append({"t": f["t"], "x": float(east), "y": float(north), "sigma_m": 1.0})
    twin = post(server, metric)
    assert twin["poses"] == poses and twin["anchor"] is None
    # The walk, where the fixes put it: its pose at 1 s at the anchor, facing as before.
    end = (plain[-1]["x"] - plain[9]["x"], plain[-1]["y"] - plain[9]["y"])
    assert abs(poses[-1]["x"] - end[0]) < 2.0 and abs(poses[-1]["y"] - end[1]) < 2.0
    assert abs(end[0]) + abs(end[1]) > 10.0  # a walk that went somewhere


@pytest.mark.parametrize(
    ("fix", "message"),
    [
        ({"x": 0.0, "y": 0.0, "lat": LAT0, "lon": LON0}, "exactly one pair"),
        ({}, "exactly one pair"),
        ({"lat": LAT0, "y": 0.0}, "exactly one pair"),
        ({"lat": LAT0}, "exactly one pair"),
        ({"lat": 90.5, "lon": LON0}, "fixes.0.lat"),
        ({"lat": LAT0, "lon": -180.5}, "fixes.0.lon"),
        ({"lat": "51.75", "lon": LON0}, "fixes.0.lat"),
    ],
    ids=["both-pairs", "neither", "half-of-each", "half-a-pair", "lat-range", "lon-range", "text"],
)
def test_malformed_geodetic_fixes_are_refused(
    server: Server, fix: dict[str, Any], message: str
) -> None:
    fixes = [{"t": 1.0, "sigma_m": 3.0, **fix}]
    r = server.post("/v1/trajectory", json={"samples": SAMPLES[:500].tolist(), "fixes": fixes})
    assert r.status_code == 422 and r.json()["code"] == "bad_fix", r.text
    assert message in r.json()["message"]


def test_rest_refuses_metric_and_geodetic_fixes_together(server: Server) -> None:
    fixes = [
        {"t": 1.0, "x": 0.0, "y": 0.0, "sigma_m": 3.0},
        {"t": 2.0, "lat": LAT0, "lon": LON0, "sigma_m": 3.0},
    ]
    r = server.post("/v1/trajectory", json={"samples": SAMPLES[:500].tolist(), "fixes": fixes})
    assert r.status_code == 422 and r.json()["code"] == "bad_fix", r.text
    assert "the fix at t=2 s is geodetic" in r.json()["message"]
    assert "one kind of fix" in r.json()["message"]


async def _stream(server: Server, device: str, fixes: list[dict[str, Any]]) -> list[dict]:
    """SAMPLES in frames of 10, each fix sent before the frame holding its time; every
    message that comes back but `ready`."""
    client = await connect(server.ws, device)
    pending = list(fixes)
    for lo in range(0, len(SAMPLES), 10):
        while pending and pending[0]["t"] <= SAMPLES[min(lo + 9, len(SAMPLES) - 1), 0]:
            await client.ws.send(json.dumps({"type": "fix", **pending.pop(0)}))
        await client.send(SAMPLES[lo : lo + 10])
    await client.end()
    return [dict(m) async for m in client]


def test_the_stream_gives_rest_poses_and_the_frame_anchor(
    server: Server, plain: list[dict[str, Any]]
) -> None:
    fixes = geodetic_fixes(plain)
    rest = post(server, fixes)
    got = asyncio.run(_stream(server, "geo-stream", fixes))
    poses = [m for m in got if m["type"] == "pose"]
    assert poses == [{"type": "pose", **p} for p in rest["poses"]]
    anchors = [i for i, m in enumerate(got) if m["type"] == "frame_anchor"]
    assert [got[i] for i in anchors] == [{"type": "frame_anchor", "lat": LAT0, "lon": LON0}]
    first_world = next(i for i, m in enumerate(got) if m.get("frame") == "world")
    assert anchors[0] < first_world  # told before any pose in that frame
    assert got[-1]["type"] == "end" and got[-1]["counters"]["fixes_used"] == 3


def test_a_stream_refuses_a_second_kind_of_fix_and_goes_on(server: Server) -> None:
    fixes = [
        {"t": 1.0, "lat": LAT0, "lon": LON0, "sigma_m": 3.0},
        {"t": 2.0, "x": 5.0, "y": 5.0, "sigma_m": 3.0},
        {"t": 3.0, "lat": LAT0, "lon": LON0, "x": 1.0, "sigma_m": 3.0},
    ]
    errors_before = server.metric("ionet_errors_total", code="bad_fix")
    got = asyncio.run(_stream(server, "geo-mixed", fixes))
    errors = [m for m in got if m["type"] == "error"]
    assert [e["code"] for e in errors] == ["bad_fix", "bad_fix"], errors
    assert "one kind of fix per session" in errors[0]["message"]
    assert "exactly one pair" in errors[1]["message"]
    assert got[-1]["type"] == "end" and got[-1]["counters"]["fixes_used"] == 1
    assert sum(m["type"] == "pose" for m in got) == (len(SAMPLES) - 1) // 10
    assert server.metric("ionet_errors_total", code="bad_fix") == errors_before + 2


def test_a_resumed_session_is_told_its_anchor_again(server: Server) -> None:
    async def go() -> tuple[dict, dict]:
        client = await connect(server.ws, "geo-resume")
        await client.ws.send(
            json.dumps({"type": "fix", "t": 0.5, "lat": LAT0, "lon": LON0, "sigma_m": 3.0})
        )
        await client.send(SAMPLES[:101])
        poses = 0
        while poses < 10:  # every window done: the checkpoint at close covers them
            poses += (await client.recv())["type"] == "pose"
        await client.close()
        again = await connect(server.ws, "geo-resume", resume=True)
        first = await again.recv()
        await again.close()
        return dict(again.ready), dict(first)

    ready, first = asyncio.run(go())
    assert ready["resumed"] is True
    assert first == {"type": "frame_anchor", "lat": LAT0, "lon": LON0}
