"""IONET_LOG_FORMAT=json: every line a real `ionet serve` logs is one JSON object.

The server is given a model folder whose manifest is not JSON, so that within a second it logs
uvicorn's start-up, ionet's failures with their tracebacks (the server's and its REST
worker's) and, asked for /healthz with a token in the URL, an access line; then it is
stopped, logging its shutdown.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import httpx

from server_process import HOST, child_env, free_port, ionet_serve, running

FIELDS = {"time", "level", "logger", "message"}


def broken_server_log(tmp_path: Path, **env: str) -> list[str]:
    """The lines a server with a broken manifest logs, start to stop."""
    models = tmp_path / "models"
    models.mkdir()
    (models / "manifest.json").write_text("{")
    port = free_port()
    base, log = f"http://{HOST}:{port}", tmp_path / "serve.log"
    env = child_env({"IONET_LOG_LEVEL": "info", **env})
    # /metrics answers 200 throughout; /healthz turns 503 once loading failed.
    with running(ionet_serve(port, "--models", str(models)), log, f"{base}/metrics", env):
        deadline = time.monotonic() + 60
        # A token in a URL, as a WebSocket may carry one: logged redacted.
        healthz = f"{base}/healthz?token=tok-in-a-url"
        while httpx.get(healthz, timeout=10, trust_env=False).status_code != 503:
            assert time.monotonic() < deadline, log.read_text()
            time.sleep(0.1)
    return log.read_text().splitlines()


def test_json_lines_for_uvicorn_and_ionet_with_tracebacks(tmp_path: Path) -> None:
    lines = broken_server_log(tmp_path, IONET_LOG_FORMAT="json")
    records = []
    for line in lines:
        record = json.loads(line)  # every line, the REST worker's included
        assert FIELDS <= set(record) <= FIELDS | {"exception"}, record
        assert record["time"].endswith("+00:00"), record
        records.append(record)
    by_logger = {r["logger"] for r in records}
    assert {"uvicorn.error", "uvicorn.access", "ionet.api.service"} <= by_logger, by_logger
    (failed,) = [r for r in records if r["message"] == "loading models failed"]
    assert failed["level"] == "ERROR" and failed["logger"] == "ionet.api.service"
    assert failed["exception"].startswith("Traceback") and "ModelError" in failed["exception"]
    assert any('"GET /healthz?token=REDACTED HTTP/1.1" 503' in r["message"] for r in records)
    assert not any("tok-in-a-url" in line for line in lines)
    assert any(r["message"].startswith("Uvicorn running on") for r in records)
    worker = [r for r in records if r["logger"] == "concurrent.futures"]
    assert worker and all("ModelError" in r["exception"] for r in worker), worker


def test_text_stays_the_default(tmp_path: Path) -> None:
    lines = broken_server_log(tmp_path)
    assert "ERROR:    loading models failed" in lines
    assert not any(line.startswith("{") for line in lines)
