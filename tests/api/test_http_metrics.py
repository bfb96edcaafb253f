"""HTTP request metrics by route template, and the build and model info, of a real server."""

from __future__ import annotations

import asyncio
import json

import httpx

from conftest import Server, walk
from ionet import __version__
from ionet.core.registry import DEFAULT_MODELS_DIR, MANIFEST
from ionet_client import connect

REQUESTS = "ionet_http_requests_total"
DURATION = "ionet_http_request_duration_seconds"


def requests(server: Server, route: str, method: str, status: int) -> float:
    return server.metric(REQUESTS, route=route, method=method, status=str(status))


def test_requests_are_counted_and_timed_by_route_template(server: Server) -> None:
    poses = "/v1/devices/{device_id}/poses"
    before = server.metrics()
    assert server.get("/v1/devices/never-seen-7/poses").status_code == 404
    rows = walk("handheld", 3.0).tolist()
    assert server.post("/v1/trajectory", json={"samples": rows}).status_code == 200
    assert server.post("/v1/trajectory", json={"samples": "none"}).status_code == 400
    after = server.metrics()

    def grew(name: str, **labels: str) -> float:
        key = (name, tuple(sorted(labels.items())))
        return after.get(key, 0.0) - before.get(key, 0.0)

    assert grew(REQUESTS, route=poses, method="GET", status="404") == 1
    assert grew(REQUESTS, route="/v1/trajectory", method="POST", status="200") == 1
    assert grew(REQUESTS, route="/v1/trajectory", method="POST", status="400") == 1
    assert grew(f"{DURATION}_count", route="/v1/trajectory", method="POST") == 2
    # Computing 3 s of poses takes longer than the quickest bucket.
    assert grew(f"{DURATION}_sum", route="/v1/trajectory", method="POST") > 0.001
    assert grew(f"{DURATION}_bucket", route=poses, method="GET", le="+Inf") == 1
    routes = {dict(labels).get("route") for name, labels in after if name == REQUESTS}
    assert not any("never-seen-7" in r for r in routes if r), routes


def test_unknown_paths_and_methods_do_not_grow_the_labels(server: Server) -> None:
    before = requests(server, "unmatched", "GET", 404), requests(server, "/v1/models", "other", 405)
    for k in range(3):
        r = httpx.get(f"{server.http}/no/such/{k}", timeout=10, trust_env=False)
        assert r.status_code == 404
        r = httpx.request(f"BREW{k}", f"{server.http}/v1/models", timeout=10, trust_env=False)
        assert r.status_code == 405
    after = requests(server, "unmatched", "GET", 404), requests(server, "/v1/models", "other", 405)
    assert (after[0] - before[0], after[1] - before[1]) == (3, 3)
    labels = [dict(lbl) for name, lbl in server.metrics() if name == REQUESTS]
    assert not any(lbl["route"].startswith("/no/") or "BREW" in lbl["method"] for lbl in labels)


def test_websockets_are_left_to_the_stream_metrics(server: Server) -> None:
    async def stream() -> None:
        async with await connect(server.ws, "http-metrics-ws") as client:
            await client.send(walk("handheld", 1.0))
            await client.end()
            async for _ in client:
                pass

    asyncio.run(stream())
    routes = {dict(lbl)["route"] for name, lbl in server.metrics() if name == REQUESTS}
    assert "/v1/stream" not in routes and "/v1/watch" not in routes


def test_build_and_model_info(server: Server) -> None:
    metrics = server.metrics()
    assert metrics[("ionet_build_info", (("version", __version__),))] == 1
    manifest = json.loads((DEFAULT_MODELS_DIR / MANIFEST).read_text())
    precision = manifest["default_precision"]
    want = set()
    for entry in manifest["models"]:
        own = precision if precision in entry["files"] else next(iter(entry["files"]))
        want.add((entry["name"], own, entry["files"][own]["sha256"]))
    classifier = manifest["classifier"]
    want.add((classifier["name"], classifier["precision"], classifier["sha256"]))
    got = {
        (dict(lbl)["model"], dict(lbl)["precision"], dict(lbl)["sha256"])
        for (name, lbl), value in metrics.items()
        if name == "ionet_model_info" and value == 1
    }
    assert got == want
