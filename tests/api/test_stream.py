"""`/v1/stream` against a real server: poses, parity with REST, binary frames, overrides."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path

import numpy as np
import pytest
from websockets.asyncio.client import connect as ws_connect

from conftest import Server, stream, walk
from ionet.core.baselines.ionet_method import ionet
from ionet.core.readers import load_recording
from ionet.core.readers.user import samples_to_recording
from ionet.evaluation.runner import prepare
from ionet_client import connect


def test_a_pose_per_stride_at_10_hz_of_device_time(server: Server) -> None:
    samples = walk("handheld", 10.0)
    samples[:, 0] += 1234.5  # the device clock's origin is arbitrary
    sent_before = server.metric("ionet_pose_latency_seconds_count")
    got = asyncio.run(stream(server, samples, "tenhz", attachment="handheld"))
    t = np.array([p["t"] for p in got.poses])
    # Stride k ends at sample 10k: the first pose comes after 0.1 s, left-padded (windows.py).
    assert len(t) == (len(samples) - 1) // 10 == 100
    np.testing.assert_allclose(t, samples[10::10, 0][: len(t)], rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.diff(t), 0.1, rtol=0, atol=1e-9)
    assert got.end["poses"] == 100 and got.end["dropped_poses"] == 0 and not got.errors
    keys = ("type", "t", "x", "y", "psi", "attachment", "moving", "cov", "sigma_heading", "frame")
    assert {tuple(p) for p in got.poses} == {keys}  # as the client's parse leaves them
    assert {type(p["moving"]) for p in got.poses} == {bool}
    assert server.metric("ionet_pose_latency_seconds_count") == sent_before + 100


def recording(data_root: Path | None) -> np.ndarray:
    """60 s of a test-split OxIOD sequence, or of a synthetic walk without ../shared."""
    if data_root is None:
        return walk("handheld", 60.0, seed=11)
    rec = load_recording(data_root / "oxiod/handheld/data1/syn/imu4.csv")  # split.json: test
    keep = rec.t < rec.t[0] + 60.0
    return np.column_stack([rec.t[keep], rec.imu[keep]])


@pytest.fixture(scope="module")
def real_samples(request: pytest.FixtureRequest) -> np.ndarray:
    try:
        return recording(request.getfixturevalue("data_root"))
    except pytest.skip.Exception:
        return recording(None)


def test_stream_equals_rest(server: Server, real_samples: np.ndarray) -> None:
    rng = np.random.default_rng(0)
    frames = rng.integers(1, 38, size=len(real_samples)).tolist()  # frames of 1 to 37 samples
    got = asyncio.run(stream(server, real_samples, "parity", frames=frames))
    rest = server.post("/v1/trajectory", json={"samples": real_samples.tolist()}).json()
    assert len(got.poses) == len(rest["poses"]) > 500
    s = np.array([[p["t"], p["x"], p["y"], p["psi"]] for p in got.poses])
    r = np.array([[p["t"], p["x"], p["y"], p["psi"]] for p in rest["poses"]])
    worst = float(np.abs(s - r).max())
    print(f"stream vs REST: {len(s)} poses, max |difference| {worst:.3g}")
    assert worst <= 1e-6
    assert [p["attachment"] for p in got.poses] == [p["attachment"] for p in rest["poses"]]
    assert [p["moving"] for p in got.poses] == [p["moving"] for p in rest["poses"]]


def test_binary_frames_equal_json_frames(server: Server) -> None:
    samples = walk("trolley", 8.0, seed=5)
    samples[:, 1:] = samples[:, 1:].astype(np.float32)  # what a binary frame can carry
    as_json = asyncio.run(stream(server, samples, "json-dev", frames=[25] * 33))
    as_binary = asyncio.run(stream(server, samples, "bin-dev", binary=True, frames=[25] * 33))
    assert len(as_json.poses) == 80
    assert as_binary.poses == as_json.poses


def test_ready_comes_first_even_without_hello(server: Server, models: list) -> None:
    async def go() -> list[dict]:
        async with ws_connect(f"{server.ws}/v1/stream?device_id=nohello") as ws:
            rows = walk("handheld", 1.0)[:21].tolist()
            await ws.send(json.dumps({"type": "imu", "seq": 0, "samples": rows}))
            await ws.send(json.dumps({"type": "end"}))
            return [json.loads(m) async for m in ws]

    msgs = asyncio.run(go())
    assert msgs[0]["type"] == "ready" and msgs[0]["models"] == models
    assert [m["type"] for m in msgs[1:]] == ["pose", "pose", "end"]


def test_initial_pose_and_override(server: Server, models: list) -> None:
    first, second = models[0]["attachment"], models[1]["attachment"]
    samples = walk(first, 6.0, seed=2)
    before = server.metric("ionet_attachment_switches_total")

    async def go() -> tuple[list[dict], list[dict]]:
        client = await connect(server.ws, "override", attachment=first, initial=(5.0, 6.0, 1.0))
        for lo in range(0, 301, 10):
            await client.send(samples[lo : lo + 10])
        await client.set_attachment(second)
        await client.set_attachment("car")
        for lo in range(310, len(samples), 10):
            await client.send(samples[lo : lo + 10])
        await client.end()
        msgs = [m async for m in client]
        return [m for m in msgs if m["type"] == "pose"], [m for m in msgs if m["type"] == "error"]

    poses, errors = asyncio.run(go())
    assert len(poses) == 60
    assert abs(poses[0]["x"] - 5.0) < 0.5 and abs(poses[0]["y"] - 6.0) < 0.5
    assert abs(poses[0]["psi"] - 1.0) < 0.5
    assert {p["attachment"] for p in poses[:30]} == {first}
    assert {p["attachment"] for p in poses[30:]} == {second}
    assert [e["code"] for e in errors] == ["bad_attachment"]
    assert server.metric("ionet_attachment_switches_total") == before + 1


def test_rest_equals_ionet_evaluate(server: Server, real_samples: np.ndarray) -> None:
    """`ionet evaluate --method ionet` scores exactly the poses the service returns."""
    rec = samples_to_recording(real_samples, name="parity")
    (grid,) = prepare([rec])  # what `ionet evaluate` does before running a method
    evaluated = ionet(grid)
    rest = server.post("/v1/trajectory", json={"samples": real_samples.tolist()}).json()
    r = np.array([[p["t"], p["x"], p["y"]] for p in rest["poses"]])
    e = np.column_stack([evaluated.t, evaluated.xy])
    assert r.shape == e.shape
    assert float(np.abs(r - e).max()) <= 1e-6


def test_an_outlier_fix_is_told_at_once_and_the_poses_are_rests(server: Server) -> None:
    """A fix hundreds of metres off the track is rejected by the filter's gate: the stream
    says so with `fix_rejected` while it goes on, counts it, and its poses are REST's."""
    samples = walk("handheld", 60.0, seed=4)
    plain = server.post("/v1/trajectory", json={"samples": samples.tolist()}).json()["poses"]
    fixes = [
        {"t": 1.0, "x": 100.0, "y": 200.0, "sigma_m": 1.0},
        {"t": 30.0, "x": 100.0 + plain[290]["x"], "y": 200.0 + plain[290]["y"], "sigma_m": 1.0},
        {"t": 45.0, "x": 900.0, "y": 200.0, "sigma_m": 1.0},
    ]
    rest = server.post("/v1/trajectory", json={"samples": samples.tolist(), "fixes": fixes}).json()
    assert rest["fixes_rejected"] == 1

    async def go() -> list[dict]:
        client = await connect(server.ws, "outlier-dev")
        for f in fixes:
            await client.send_fix(f["t"], f["x"], f["y"], f["sigma_m"])
        for lo in range(0, len(samples), 10):
            await client.send(samples[lo : lo + 10])
        await client.end()
        return [dict(msg) async for msg in client]

    got = asyncio.run(go())
    assert [m["code"] for m in got if m["type"] == "error"] == ["fix_rejected"]
    (end,) = [m for m in got if m["type"] == "end"]
    assert end["counters"]["fixes_rejected"] == 1 and end["counters"]["fixes_used"] == 2
    assert [m for m in got if m["type"] == "pose"] == [{"type": "pose", **p} for p in rest["poses"]]


def test_fixes_stream_as_rest_gives_them(server: Server) -> None:
    """Fixes sent on the stream at random frame boundaries, each before its time's samples,
    give REST's poses for the same fixes, covariance and frame included."""
    samples = walk("handheld", 30.0, seed=6)
    fixes = [
        {"t": 3.0, "x": 5.0, "y": 7.0, "sigma_m": 2.0},
        {"t": 20.0, "x": 9.0, "y": 12.0, "sigma_m": 2.0},
    ]
    rest = server.post("/v1/trajectory", json={"samples": samples.tolist(), "fixes": fixes}).json()

    async def go() -> list[dict]:
        client = await connect(server.ws, "fix-dev")
        poses: list[dict] = []

        async def receive() -> None:
            async for msg in client:
                if msg["type"] == "pose":
                    poses.append(dict(msg))

        reader = asyncio.create_task(receive())
        rng, pending = np.random.default_rng(2), list(fixes)
        for lo in range(0, len(samples), 10):
            while pending and (pending[0]["t"] <= samples[lo + 9, 0] or rng.random() < 0.02):
                f = pending.pop(0)
                await client.send_fix(f["t"], f["x"], f["y"], f["sigma_m"])
            await client.send(samples[lo : lo + 10])
        await client.end()
        await asyncio.wait_for(reader, 60)
        return poses

    got = asyncio.run(go())
    assert got == [{"type": "pose", **p} for p in rest["poses"]]
    assert got[-1]["frame"] == "world" and rest["fixes_used"] == 2
