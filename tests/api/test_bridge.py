"""`ionet bridge sensorserver` against a stand-in speaking SensorServer's protocol.

The stand-in serves `/sensors/connect?types=[...]` as the app does (SensorWebSocketServer.kt:
a JSON array of at least two known types, else close 4003/4006/4007/4001) and sends one
message per SensorEvent, `{"type", "values", "timestamp", "accuracy"}`, timestamps on a boot
clock in ns. The bridge runs as a real `ionet bridge` process against the real server.
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from urllib.parse import parse_qs, urlsplit

import numpy as np
import pytest
from websockets.sync.server import ServerConnection, serve

from conftest import Server, walk
from server_process import ROOT, child_env, free_port

BOOT_NS = 734_112_345_678_901  # about 8.5 days of uptime
KNOWN = {"android.sensor.accelerometer", "android.sensor.gyroscope"}


@contextmanager
def sensorserver(rows: np.ndarray, gyro_offset_ns: int, close: int = 1000) -> Iterator[str]:
    """The stand-in on a free loopback port, sending `rows` once per connection."""
    requests: list[str] = []

    def handler(ws: ServerConnection) -> None:
        assert ws.request is not None
        requests.append(ws.request.path)
        url = urlsplit(ws.request.path)
        if url.path != "/sensors/connect":
            return ws.close(4002, "unsupported request")
        raw = parse_qs(url.query).get("types")
        if raw is None:
            return ws.close(4003, "<Types> parameter required")
        try:
            types = json.loads(raw[0])
        except json.JSONDecodeError:
            return ws.close(4006, "Syntax error")
        if len(types) < 2:
            return ws.close(4007, "At least two sensor types must be specified")
        if close != 1000 or not set(types) <= KNOWN:
            return ws.close(4001, "Sensor of type ... not found")
        ns = BOOT_NS + np.round((rows[:, 0] - rows[0, 0]) * 1e9).astype(np.int64)
        for i, t in enumerate(ns.tolist()):
            if i % 10 == 0:  # a phone streams in real time; here at 5x, not in one burst
                time.sleep(0.02)
            for kind, values, offset in (
                ("accelerometer", rows[i, 1:4], 0),
                ("gyroscope", rows[i, 4:7], gyro_offset_ns),
            ):
                ws.send(
                    json.dumps(
                        {
                            "type": f"android.sensor.{kind}",
                            "values": values.tolist(),
                            "timestamp": t + offset,
                            "accuracy": 3,
                        }
                    )
                )
        ws.close()

    with serve(handler, "127.0.0.1", 0) as server:
        thread = threading.Thread(target=server.serve_forever, daemon=True)
        thread.start()
        port = server.socket.getsockname()[1]
        try:
            yield f"ws://127.0.0.1:{port}"
        finally:
            server.shutdown()
            thread.join(10)
    assert all(p.startswith("/sensors/connect?types=") for p in requests), requests


def run_bridge(
    server: Server, phone: str, out: Path, device: str, *extra: str
) -> subprocess.CompletedProcess:
    cmd = [
        sys.executable,
        "-m",
        "ionet.cli",
        "bridge",
        "sensorserver",
        phone,
        "--url",
        server.ws,
        "--device-id",
        device,
        "--out",
        str(out),
        *extra,
    ]
    return subprocess.run(
        cmd, cwd=ROOT, env=child_env(), capture_output=True, text=True, timeout=120
    )


def expected_rows(rows: np.ndarray, gyro_offset_ns: int) -> np.ndarray:
    """Rows at the accelerometer's times, the gyroscope interpolated (held at the edges)."""
    ns = np.round((rows[:, 0] - rows[0, 0]) * 1e9).astype(np.int64)
    gyro = np.column_stack(
        [
            np.interp(ns.astype(float), (ns + gyro_offset_ns).astype(float), rows[:, k])
            for k in (4, 5, 6)
        ]
    )
    return np.column_stack([ns / 1e9, rows[:, 1:4], gyro])


@pytest.mark.parametrize("gyro_offset_ns", [0, 3_000_000], ids=["same-times", "gyro-3ms-later"])
def test_bridge_streams_sensorserver_events_as_rest(
    server: Server, tmp_path: Path, gyro_offset_ns: int
) -> None:
    rows = walk("handheld", 12.0, seed=4)
    out = tmp_path / "poses.csv"
    with sensorserver(rows, gyro_offset_ns) as phone:
        # The attachment is given: the bridge's interpolation is not bit-identical to
        # np.interp's, and a classifier vote near a tie may flip on the last bit.
        done = run_bridge(
            server, phone, out, f"bridge-{gyro_offset_ns}", "--attachment", "handheld"
        )
    assert done.returncode == 0, done.stderr
    # 100 Hz: no advice about the sampling rate.
    assert "Sampling Rate" not in done.stderr, done.stderr
    lines = out.read_text().splitlines()
    assert lines[0] == "t,x,y,psi,attachment,moving,cxx,cxy,cyy,sigma_heading,world"
    got = np.array([[float(v) for v in line.split(",")[:4]] for line in lines[1:]])
    rest = server.post(
        "/v1/trajectory",
        json={"samples": expected_rows(rows, gyro_offset_ns).tolist(), "attachment": "handheld"},
    )
    want = np.array([[p["t"], p["x"], p["y"], p["psi"]] for p in rest.json()["poses"]])
    assert len(got) == len(want) == (len(rows) - 1) // 10
    moving = [line.split(",")[5] for line in lines[1:]]
    assert moving == [str(int(p["moving"])) for p in rest.json()["poses"]]
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
    assert f"{len(want)} poses, 0 dropped" in done.stderr


def test_bridge_reports_a_missing_sensor(server: Server, tmp_path: Path) -> None:
    with sensorserver(walk("handheld", 1.0), 0, close=4001) as phone:
        done = run_bridge(server, phone, tmp_path / "poses.csv", "bridge-missing")
    assert done.returncode == 1
    assert done.stderr.strip().splitlines()[-1] == (
        "ionet bridge: error: SensorServer closed (4001): a sensor is not found on the phone"
    )


def test_bridge_to_a_service_that_is_down_says_so_first(tmp_path: Path) -> None:
    out = tmp_path / "poses.csv"
    port = free_port()  # nothing listens there
    down = Server(f"http://127.0.0.1:{port}", f"ws://127.0.0.1:{port}", tmp_path / "no.log")
    with sensorserver(walk("handheld", 1.0), 0) as phone:
        done = run_bridge(down, phone, out, "bridge-nowhere")
    assert done.returncode == 1
    (line,) = done.stderr.strip().splitlines()
    assert line.startswith("ionet bridge: error: cannot connect to ws://127.0.0.1:"), line
    assert "`ionet serve`" in line and "--url" in line
    assert not out.exists()  # nothing written before the error


def test_bridge_advises_on_a_low_sampling_rate(server: Server, tmp_path: Path) -> None:
    slow = walk("handheld", 8.0, seed=1)[::20]  # 5 Hz: the app's default 200000 µs
    with sensorserver(slow, 0) as phone:
        done = run_bridge(server, phone, tmp_path / "poses.csv", "bridge-slow")
    assert done.returncode == 0, done.stderr
    assert "set its Sampling Rate to 10000 µs" in done.stderr
