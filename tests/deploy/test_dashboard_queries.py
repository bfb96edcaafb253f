"""Every PromQL expression of the Grafana dashboard, evaluated by a real Prometheus.

`ionet serve` runs as a subprocess; the `prometheus` binary scrapes it every second while four
devices stream IMU data over real WebSockets for about 20 s (real OxIOD recordings where
../shared is present, synthetic walks otherwise). One device switches attachment, sends an
invalid JSON message and re-sends old samples, so that the error, drop and switch panels have
data too. Then each dashboard query is evaluated at the end of streaming and must return at
least one series with a finite value: a panel that would show "No data" fails the test.
"""

from __future__ import annotations

import json
import math
import re
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import httpx
import numpy as np
import pytest
from ionet_stack import (
    DASHBOARD,
    DEPLOY,
    FRAME,
    Outcome,
    Prometheus,
    Script,
    imu_sources,
    ionet_server,
    prometheus_server,
    stream_devices,
)

PROMETHEUS = shutil.which("prometheus")
pytestmark = pytest.mark.skipif(
    PROMETHEUS is None,
    reason="the `prometheus` binary is not installed (apt-get install prometheus; .ci/run does)",
)

STREAM_S = 20.0
DEVICES = 4


def _dashboard() -> dict:
    return json.loads(DASHBOARD.read_text())


def _variables(dash: dict) -> dict[str, str]:
    """Template variable -> the value that selects everything (its allValue)."""
    return {v["name"]: v.get("allValue") or ".*" for v in dash["templating"]["list"]}


def _substitute(expr: str, variables: dict[str, str]) -> str:
    for name, value in variables.items():
        expr = re.sub(rf"\$\{{{name}(?::[a-z]+)?\}}|\${name}\b", value, expr)
    assert "$" not in expr, f"unresolved template variable in {expr!r}"
    return expr


def dashboard_queries() -> list[tuple[str, str]]:
    """(panel title / refId, PromQL) for every target of every panel, variables resolved."""
    dash = _dashboard()
    variables = _variables(dash)
    found = []
    for panel in dash["panels"]:
        for target in panel.get("targets", []):
            found.append(
                (f"{panel['title']} / {target['refId']}", _substitute(target["expr"], variables))
            )
    return found


QUERIES = dashboard_queries()


@dataclass
class Run:
    prom: Prometheus
    base: str
    at: float  # evaluation time: the end of streaming
    outcomes: list[Outcome]
    attachments: tuple[str, str]


def _switchable_attachments() -> tuple[str, str]:
    """Two attachments the service accepts, from the shipped manifest."""
    from ionet.core.registry import DEFAULT_MODELS_DIR, MANIFEST

    manifest = json.loads((DEFAULT_MODELS_DIR / MANIFEST).read_text())
    classes = list((manifest.get("classifier") or {}).get("classes") or manifest["defaults"])
    assert len(classes) >= 2, f"need two attachments to switch between, manifest has {classes}"
    return classes[0], classes[1]


def _scripts(data_root: Path | None, attachments: tuple[str, str]) -> list[Script]:
    sources = imu_sources(data_root, DEVICES, STREAM_S)
    scripts = [
        Script(f"deploy-test-{i}", t, imu, hello={"type": "hello", "attachment": "auto"})
        for i, (_, t, imu) in enumerate(sources)
    ]
    first, second = attachments
    # Device 0: fixed attachment, then a switch; an invalid JSON message; old samples again.
    # All early, so that every new series has many scrapes inside the 1 min rate windows.
    scripts[0].hello = {"type": "hello", "attachment": first}
    scripts[0].events = {
        10: ["{not json"],
        30: [json.dumps({"type": "attachment", "value": second})],
    }
    scripts[0].replays = frozenset({20})
    return scripts


def rest_requests(base: str, script: Script) -> None:
    """HTTP traffic beside the scrapes, before streaming (so that it is in every [1m] rate at
    the end): a trajectory of the script's first 3 s, and a device's poses (404: not yet)."""
    samples = np.column_stack([script.t, script.imu])[:300].tolist()
    r = httpx.post(f"{base}/v1/trajectory", json={"samples": samples}, timeout=60, trust_env=False)
    assert r.status_code == 200, r.text
    r = httpx.get(f"{base}/v1/devices/{script.device_id}/poses", timeout=10, trust_env=False)
    assert r.status_code == 404, r.text


@pytest.fixture(scope="module")
def run(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory):
    try:
        data_root: Path | None = request.getfixturevalue("data_root")
    except pytest.skip.Exception:
        data_root = None  # ../shared absent: synthetic walks
    tmp = tmp_path_factory.mktemp("deploy-stack")
    attachments = _switchable_attachments()
    scripts = _scripts(data_root, attachments)
    with ionet_server(tmp) as base:
        target = base.removeprefix("http://")
        assert PROMETHEUS is not None
        with prometheus_server(PROMETHEUS, tmp, target, [DEPLOY / "alerts.yml"]) as prom:
            prom.wait_for('up{job="ionet"} == 1', timeout=30)
            rest_requests(base, scripts[0])
            outcomes = stream_devices(base, scripts, max_s=STREAM_S + 5)
            at = time.time() - 1.0
            # Two more scrapes so the samples up to `at` are in the TSDB.
            time.sleep(2.5)
            yield Run(prom, base, at, outcomes, attachments)


@pytest.mark.parametrize(("panel", "expr"), QUERIES, ids=[p for p, _ in QUERIES])
def test_dashboard_query_has_data(run: Run, panel: str, expr: str) -> None:
    result = run.prom.query(expr, at=run.at)
    assert result, f"{panel}: no series for {expr}"
    values = [float(r["value"][1]) for r in result]
    assert any(math.isfinite(v) for v in values), f"{panel}: only NaN/Inf ({values}) for {expr}"


def test_model_variable_lists_models(run: Run) -> None:
    dash = _dashboard()
    (var,) = [v for v in dash["templating"]["list"] if v["name"] == "model"]
    m = re.fullmatch(r"label_values\((\w+),\s*(\w+)\)", var["definition"])
    assert m, var["definition"]
    metric, label = m.groups()
    values = {r["metric"].get(label) for r in run.prom.query(metric, at=run.at)}
    assert values - {None}, f"{var['definition']} lists no values"


def test_streams_produced_a_pose_per_stride(run: Run) -> None:
    for out in run.outcomes:
        assert out.frames_sent >= 0.8 * STREAM_S * 100 / FRAME, out.device_id
        assert out.ready is not None and out.end is not None, (out.device_id, out.closed)
        # One stride per 10-sample frame; the first frame completes none.
        assert out.end["poses"] == out.frames_sent - 1, (out.device_id, out.end)
        assert len(out.poses) == out.end["poses"] - out.end["dropped_poses"], out.device_id
        times = [p["t"] for p in out.poses]
        assert times == sorted(times) and len(set(times)) == len(times), out.device_id
        assert all(math.isfinite(p["x"]) and math.isfinite(p["y"]) for p in out.poses)
    sent = sum(len(o.poses) for o in run.outcomes)
    (total,) = run.prom.query("sum(ionet_poses_total)")
    assert float(total["value"][1]) >= sent


def test_provoked_error_drop_and_switch_were_counted(run: Run) -> None:
    dev = run.outcomes[0]
    codes = {e.get("code") for e in dev.errors}
    assert "bad_json" in codes, dev.errors
    q = run.prom.query
    (bad_json,) = q('sum(ionet_errors_total{code="bad_json"})')
    assert float(bad_json["value"][1]) >= 1
    (dropped,) = q("sum(ionet_samples_dropped_total)")
    assert float(dropped["value"][1]) >= FRAME - 1  # the replayed frame's samples
    (switches,) = q("sum(ionet_attachment_switches_total)")
    assert float(switches["value"][1]) >= 1
    first, second = run.attachments
    seen = [p["attachment"] for p in dev.poses]
    assert seen[0] == first and second in seen, (run.attachments, sorted(set(seen)))


def test_http_panels_show_requests_by_route_template(run: Run) -> None:
    got = run.prom.query("sum by (route, status) (rate(ionet_http_requests_total[1m]))", at=run.at)
    seen = {(r["metric"]["route"], r["metric"]["status"]) for r in got}
    want = {
        ("/v1/trajectory", "200"),
        ("/v1/devices/{device_id}/poses", "404"),
        ("/metrics", "200"),
    }
    assert want <= seen, seen


def test_alert_rules_load_and_evaluate(run: Run) -> None:
    r = httpx.get(f"{run.prom.base}/api/v1/rules", timeout=10.0, trust_env=False).json()
    groups = {g["name"]: g for g in r["data"]["groups"]}
    assert "ionet" in groups, list(groups)
    rules = groups["ionet"]["rules"]
    assert len(rules) >= 4
    for rule in rules:
        assert rule["health"] == "ok", rule
        assert rule.get("lastError", "") == "", rule
    states = {rule["name"]: rule["state"] for rule in rules}
    assert states["IonetDown"] == "inactive", states
