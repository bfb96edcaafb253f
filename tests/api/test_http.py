"""Health, readiness, the manifest, metrics and the OpenAPI document of a real server."""

from __future__ import annotations

import asyncio
import json
import shutil
import subprocess
import time
from pathlib import Path

import httpx
import pytest
from test_stream_errors import closing

from conftest import Server, serve, walk
from ionet.api.cpus import usable_cpus
from ionet.api.drops import DROP_REASONS
from ionet.api.errors import Code
from ionet.core.registry import DEFAULT_MODELS_DIR, MANIFEST
from ionet_client import connect
from metric_contract import METRICS


def test_health_and_readiness(server: Server) -> None:
    assert server.get("/healthz").json() == {"status": "ok"}
    assert server.get("/readyz").json() == {"status": "ready", "state_store": "up"}


def test_metrics_include_the_process_and_python_collectors(server: Server) -> None:
    names = {name for name, _ in server.metrics()}
    assert {"process_cpu_seconds_total", "process_resident_memory_bytes", "python_info"} <= names
    assert any(n.startswith("python_gc_") for n in names)


def test_without_cors_origins_a_preflight_is_refused(server: Server) -> None:
    asked = {"Origin": "https://app.example", "Access-Control-Request-Method": "POST"}
    r = httpx.options(f"{server.http}/v1/trajectory", headers=asked, trust_env=False)
    assert r.status_code == 405 and "access-control-allow-origin" not in r.headers


def test_models_is_the_shipped_manifest(server: Server) -> None:
    r = server.get("/v1/models")
    assert r.status_code == 200
    assert r.json() == json.loads((DEFAULT_MODELS_DIR / MANIFEST).read_text())


def test_metrics_exposes_the_dashboard_names(server: Server) -> None:
    r = server.get("/metrics")
    assert r.headers["content-type"].startswith("text/plain")
    types = {
        line.split()[2]: line.split()[3]
        for line in r.text.splitlines()
        if line.startswith("# TYPE ionet_")
    }
    assert types == METRICS
    labels = server.metrics()
    buckets = sorted(
        float(dict(lbl)["le"]) for (name, lbl) in labels if name == "ionet_batch_size_bucket"
    )
    assert {1, 2, 4, 8, 16, 32, 64, 128} <= set(buckets)
    # Every reason and code exists from the start, so dashboards show zeros, not gaps.
    reasons = {dict(lbl)["reason"] for (name, lbl) in labels if name.startswith("ionet_samples_d")}
    assert reasons == set(DROP_REASONS)
    codes = {dict(lbl)["code"] for (name, lbl) in labels if name == "ionet_errors_total"}
    assert codes == {c.value for c in Code}
    assert not any("device" in dict(lbl) for (_, lbl) in labels)


@pytest.mark.skipif(shutil.which("promtool") is None, reason="promtool not installed")
def test_metrics_pass_promtool(server: Server) -> None:
    check = subprocess.run(
        ["promtool", "check", "metrics"],
        input=server.get("/metrics").text,
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert check.returncode == 0, check.stdout + check.stderr


def test_openapi_documents_trajectory_bodies(server: Server) -> None:
    spec = server.get("/openapi.json").json()
    op = spec["paths"]["/v1/trajectory"]["post"]
    content = op["requestBody"]["content"]
    assert set(content) == {"application/json", "text/csv"}
    schema = content["application/json"]["schema"]
    assert "$defs" not in json.dumps(schema)
    assert set(schema["properties"]) == {"samples", "attachment", "initial", "fixes", "smooth"}
    assert {"200", "400", "413", "415", "422", "503"} <= set(op["responses"])
    assert "bad_fix" in op["responses"]["422"]["description"]


def test_openapi_lists_the_token_refusals_of_every_http_endpoint(server: Server) -> None:
    paths = server.get("/openapi.json").json()["paths"]
    for path, method in [
        ("/v1/trajectory", "post"),
        ("/v1/models", "get"),
        ("/v1/devices/{device_id}/poses", "get"),
        ("/v1/ingest/sensor-logger", "post"),
    ]:
        answers = paths[path][method]["responses"]
        assert "no_token" in answers["401"]["description"], path
        assert "wrong_scope" in answers["403"]["description"], path
    assert (
        "unknown_device"
        in paths["/v1/devices/{device_id}/poses"]["get"]["responses"]["404"]["description"]
    )


def test_models_failing_to_load_make_the_server_unhealthy(tmp_path: Path) -> None:
    (tmp_path / "manifest.json").write_text("{")  # there, but broken: found only when loading
    with serve(tmp_path / "ionet.log", "--models", str(tmp_path), ready="/openapi.json") as srv:
        deadline = time.monotonic() + 30
        while (health := srv.get("/healthz")).status_code == 200:
            assert time.monotonic() < deadline
            time.sleep(0.1)
        assert health.status_code == 503
        assert health.json()["status"] == "failed" and str(tmp_path) in health.json()["message"]
        assert srv.get("/readyz").json() == {"status": "failed"}
        r = srv.post("/v1/trajectory", json={"samples": [[0, 0, 0, 9.8, 0, 0, 0]]})
        assert r.status_code == 503 and r.json()["code"] == "not_ready"
        got, code, _ = asyncio.run(closing(f"{srv.ws}/v1/stream?device_id=early"))
        assert [m["code"] for m in got] == ["not_ready"] and code == 1013


def test_streams_beyond_the_capacity_are_refused_1013_with_a_retry_hint(tmp_path: Path) -> None:
    rows = walk("handheld", 3.0)

    async def go(srv: Server) -> tuple[int, list[dict], int, int]:
        first = await connect(srv.ws, "first")
        got, code, _ = await closing(f"{srv.ws}/v1/stream?device_id=second")
        again = await connect(srv.ws, "first")  # the same device reconnecting is let in
        await again.send(rows)  # and the admitted stream carries on
        await again.end()
        poses = len([m async for m in again if m["type"] == "pose"])
        await first.close()
        return int(first.ready["capacity"]), got, code, poses

    env = {"IONET_MAX_SESSIONS": "1", "IONET_RETRY_AFTER_S": "7"}
    with serve(tmp_path / "ionet.log", env=env) as srv:
        capacity, got, code, poses = asyncio.run(go(srv))
        assert srv.metric("ionet_capacity_sessions") == 1
    assert capacity == 1 and code == 1013 and poses == 30
    assert [(m["code"], m["retry_after_s"]) for m in got] == [("overloaded", 7.0)]


def test_capacity_defaults_to_sessions_per_core(tmp_path: Path) -> None:
    """Per usable CPU: the affinity, capped by a container's CPU quota (tests/api/test_cpus)."""
    with serve(tmp_path / "ionet.log", env={"IONET_SESSIONS_PER_CORE": "3"}) as srv:
        assert srv.metric("ionet_capacity_sessions") == int(3 * usable_cpus())
