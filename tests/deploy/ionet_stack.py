"""Real processes for the deploy tests: `ionet serve`, the `prometheus` binary, IMU streamers.

Everything listens on 127.0.0.1 only, and every wait is bounded in time (tests/server_process.py).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import subprocess
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from itertools import zip_longest
from pathlib import Path

import httpx
import numpy as np

from ionet.api.wire.layout import encode
from server_process import HOST, ROOT, child_env, free_port, ionet_serve, running, tail

DEPLOY = ROOT / "deploy"
DASHBOARD = DEPLOY / "grafana" / "dashboards" / "ionet.json"
RATE_HZ = 100
FRAME = 10  # samples per frame: one frame every 0.1 s, one stride each


@contextlib.contextmanager
def ionet_server(tmp: Path, env: dict[str, str] | None = None) -> Iterator[str]:
    """`ionet serve` on a free loopback port; yields its base URL once /readyz is OK."""
    port = free_port()
    base = f"http://{HOST}:{port}"
    env = child_env({"IONET_LOG_LEVEL": "warning", **(env or {})})
    with running(ionet_serve(port), tmp / "ionet.log", f"{base}/readyz", env):
        yield base


@contextlib.contextmanager
def prometheus_server(
    binary: str, tmp: Path, target: str, rule_files: list[Path]
) -> Iterator[Prometheus]:
    """The real Prometheus scraping `target` (host:port) every second, on its own port."""
    port = free_port()
    config = tmp / "prometheus.yml"
    config.write_text(
        json.dumps(  # JSON is YAML: no YAML writer is needed
            {
                "global": {
                    "scrape_interval": "1s",
                    "scrape_timeout": "900ms",
                    "evaluation_interval": "1s",
                },
                "rule_files": [str(p) for p in rule_files],
                "scrape_configs": [
                    {
                        "job_name": "ionet",
                        "metrics_path": "/metrics",
                        "static_configs": [{"targets": [target]}],
                    }
                ],
            },
            indent=2,
        )
    )
    storage = tmp / "tsdb"
    storage.mkdir()
    cmd = [
        binary,
        f"--config.file={config}",
        f"--storage.tsdb.path={storage}",
        f"--web.listen-address={HOST}:{port}",
        "--storage.tsdb.retention.time=1h",
        "--log.level=warn",
    ]
    base, log = f"http://{HOST}:{port}", tmp / "prometheus.log"
    with running(cmd, log, f"{base}/-/ready", timeout=60) as proc:
        yield Prometheus(base, proc, log)


@dataclass
class Prometheus:
    base: str
    proc: subprocess.Popen[bytes]
    log: Path

    def query(self, expr: str, at: float | None = None) -> list[dict]:
        """Instant query; the result vector (raises on a PromQL or HTTP error)."""
        params = {"query": expr}
        if at is not None:
            params["time"] = f"{at:.3f}"
        r = httpx.get(f"{self.base}/api/v1/query", params=params, timeout=10.0, trust_env=False)
        body = r.json()
        if r.status_code != 200 or body.get("status") != "success":
            raise AssertionError(f"query failed: {expr}\n{r.status_code} {body}")
        data = body["data"]
        if data["resultType"] == "scalar":
            return [{"metric": {}, "value": data["result"]}]
        return list(data["result"])

    def wait_for(self, expr: str, timeout: float) -> list[dict]:
        """Poll until `expr` has a result, at most `timeout` seconds."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"prometheus exited {self.proc.returncode}:\n{tail(self.log)}")
            result = self.query(expr)
            if result:
                return result
            time.sleep(0.5)
        raise TimeoutError(f"no result for {expr!r} within {timeout:.0f} s")


@dataclass
class Script:
    """What one simulated device sends: uniform 100 Hz samples and scheduled extras.

    `events` maps a frame index to text messages sent just before that frame; before each
    frame index in `replays` the previous frame's samples are sent again under a new seq
    (times going backwards: the service drops those samples and reports it).
    """

    device_id: str
    t: np.ndarray
    imu: np.ndarray
    hello: dict | None = None
    events: dict[int, list[str]] = field(default_factory=dict)
    replays: frozenset[int] = frozenset()


@dataclass
class Outcome:
    device_id: str
    frames_sent: int = 0
    poses: list[dict] = field(default_factory=list)
    errors: list[dict] = field(default_factory=list)
    ready: dict | None = None
    end: dict | None = None
    closed: str = ""


async def _run_device(base_ws: str, script: Script, stop_at: float, out: Outcome) -> None:
    from websockets.asyncio.client import connect
    from websockets.exceptions import ConnectionClosed

    url = f"{base_ws}/v1/stream?device_id={script.device_id}"
    async with connect(url, compression=None, proxy=None, open_timeout=10, close_timeout=5) as ws:

        async def receive() -> None:
            try:
                async for raw in ws:
                    msg = json.loads(raw)
                    kind = msg.get("type")
                    if kind == "pose":
                        out.poses.append(msg)
                    elif kind == "error":
                        out.errors.append(msg)
                    elif kind == "ready":
                        out.ready = msg
                    elif kind == "end":
                        out.end = msg
            except ConnectionClosed as err:
                out.closed = repr(err)

        reader = asyncio.create_task(receive())
        if script.hello is not None:
            await ws.send(json.dumps(script.hello))
        loop = asyncio.get_running_loop()
        start = loop.time()
        n_frames = len(script.t) // FRAME
        seq = 0
        for k in range(n_frames):
            if loop.time() >= stop_at:
                break
            for text in script.events.get(k, []):
                await ws.send(text)
            if k in script.replays and k > 0:
                prev = slice((k - 1) * FRAME, k * FRAME)
                await ws.send(encode(seq, script.t[prev], script.imu[prev]))
                seq += 1
            sl = slice(k * FRAME, (k + 1) * FRAME)
            await ws.send(encode(seq, script.t[sl], script.imu[sl]))
            seq += 1
            out.frames_sent += 1
            await asyncio.sleep(max(0.0, start + (k + 1) * FRAME / RATE_HZ - loop.time()))
        # `end`: the server completes every window, sends every pose and an `end` summary,
        # then closes (docs/protocol.md), so nothing in flight is lost to the test.
        await ws.send(json.dumps({"type": "end"}))
        await asyncio.wait_for(reader, 30)


async def _run_all(base_ws: str, scripts: list[Script], max_s: float) -> list[Outcome]:
    stop_at = asyncio.get_running_loop().time() + max_s
    outcomes = [Outcome(s.device_id) for s in scripts]
    await asyncio.wait_for(
        asyncio.gather(
            *(_run_device(base_ws, s, stop_at, o) for s, o in zip(scripts, outcomes, strict=True))
        ),
        max_s + 30,
    )
    return outcomes


def stream_devices(base_http: str, scripts: list[Script], max_s: float) -> list[Outcome]:
    """Stream every script concurrently in real time; at most `max_s` s of sending."""
    base_ws = "ws" + base_http.removeprefix("http")
    return asyncio.run(_run_all(base_ws, scripts, max_s))


def imu_sources(
    data_root: Path | None, count: int, seconds: float
) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """`count` (name, t [N], imu [N, 6]) streams of `seconds` on a uniform 100 Hz grid.

    Real OxIOD recordings when `data_root` is given (each device a different recording or a
    different stretch of one), else `ionet.core.synthetic` walks of every attachment.
    """
    n = round(seconds * RATE_HZ)
    out: list[tuple[str, np.ndarray, np.ndarray]] = []
    if data_root is not None:
        from ionet.core.readers import load_recording
        from ionet.core.resample import resample_recording_segments

        by_kind: dict[str, list[Path]] = {}
        for p in sorted((data_root / "oxiod").glob("*/*/syn/imu*.csv")):
            by_kind.setdefault(p.parents[2].name, []).append(p)
        # Interleave placements (handheld, pocket, trolley, ...) so devices differ.
        order = [q for group in zip_longest(*by_kind.values()) for q in group if q is not None]
        paths = order[: max(count, 1)]
        grids = []
        for p in paths:
            seg = max(resample_recording_segments(load_recording(p)), key=lambda r: len(r.t))
            if len(seg.t) >= n:
                grids.append(seg)
        if grids:
            for i in range(count):
                rec = grids[i % len(grids)]
                lo = min((i // len(grids)) * 7 * RATE_HZ, len(rec.t) - n)
                out.append((rec.name, rec.t[lo : lo + n], rec.imu[lo : lo + n]))
            return out
    from ionet.core.recording import ATTACHMENTS
    from ionet.core.synthetic import synthesize

    for i in range(count):
        rec = synthesize(ATTACHMENTS[i % len(ATTACHMENTS)], seconds + 1.0, seed=i)
        out.append((rec.name, rec.t[:n], rec.imu[:n]))
    return out
