"""Streams beside heavy neighbours and a failing Redis: one `ionet serve` with a real
redis-server, 20 real-time devices (benchmarks.stream_load's), and one neighbour per scenario
during the measured window:

    python -m benchmarks.neighbours                    # every scenario
    python -m benchmarks.neighbours --only poses,hang

poses     30 concurrent readers of a device's 1-hour pose log, every page of it
watchers  30 watchers of that device without `since` (the whole log each, then closed)
json      four 1 MiB JSON frames
vanish    60 clients that each send a 1 MiB binary frame and vanish
restart   Redis restarted empty
hang      Redis stopped (SIGSTOP) for 20 s
backlog   a 10-minute walk pushed as 1 s Sensor Logger batches as fast as they are answered
push      one 20 MB Sensor Logger push

Bars (issue 21): the devices' p99 <= 100 ms and none closed; the event loop's longest stall
<= 50 ms, seen as the slowest of /healthz probes sent every 20 ms (each needs the loop for
a few turns, so it is an upper bound);
vanish: the 60 slots free within 2 s of the last departure; restart and hang: checkpoints
saved again within 5 s of Redis answering; backlog: every batch answered 200 (or 503, then
200 after its Retry-After) and every pose REST's on the same samples. The log's server runs
with IONET_STREAM_RATE=0 so that the 1-hour log is streamed in seconds (the devices are real
time anyway); the other scenarios run on a second server with the defaults. Results:
--out (results.md, results.json).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import multiprocessing
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict
from multiprocessing.sharedctypes import Synchronized
from multiprocessing.synchronize import Event as EventType
from pathlib import Path

import httpx
import numpy as np
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect as ws_connect

from benchmarks.data import load_sources, save_sources
from benchmarks.processes import free_port
from benchmarks.progress import log, publish
from benchmarks.server import Server, start_server, wait_idle
from benchmarks.step import run_step
from benchmarks.stream_load import parse_args
from ionet.api.wire import layout
from ionet.core.synthetic import synthesize
from ionet_client import RestClient, connect_sync

ROOT = Path(__file__).resolve().parents[1]
# The push last: its session works off 20 MB of samples and then idles for minutes.
SCENARIOS = ("poses", "watchers", "json", "vanish", "restart", "hang", "backlog", "push")
LOG_SCENARIOS = ["poses", "watchers"]  # on a server of their own, holding the hour's log
DEVICES, P99_MS, STALL_MS = 20, 100.0, 50.0
LOG_DEVICE, LOG_S = "hour-log", 3600.0
HANG_S = 20.0
BACKLOG_S = 600.0
MIB = 1 << 20


class Redis:
    """A fresh, unpersisted redis-server on a free port, which a scenario restarts or hangs."""

    def __init__(self, workdir: Path) -> None:
        exe = shutil.which("redis-server")
        if exe is None:
            raise SystemExit("redis-server is not installed (apt-get install redis-server)")
        self.port = free_port()
        self.cmd = [
            exe,
            "--port",
            str(self.port),
            "--bind",
            "127.0.0.1",
            "--save",
            "",
            "--appendonly",
            "no",
            "--dir",
            str(workdir),
        ]
        self.url = f"redis://127.0.0.1:{self.port}/0"
        self.proc = self._start()

    def _start(self) -> subprocess.Popen[bytes]:
        proc = subprocess.Popen(self.cmd, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + 30
        while True:
            try:
                with socket.create_connection(("127.0.0.1", self.port), timeout=1) as s:
                    s.sendall(b"PING\r\n")
                    if s.recv(16).startswith(b"+PONG"):
                        return proc
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.05)

    def restart(self) -> None:
        self.stop()
        self.proc = self._start()

    def stop(self) -> None:
        self.proc.terminate()
        self.proc.wait(10)


def _probe(base: str, stop: EventType, slowest: Synchronized) -> None:
    with httpx.Client(base_url=base, trust_env=False, timeout=30) as http:
        while not stop.wait(0.02):
            t0 = time.perf_counter()
            http.get("/healthz")
            slowest.value = max(slowest.value, time.perf_counter() - t0)


class StallProbe:
    """/healthz every 20 ms from a process of its own (the neighbours' threads here would
    delay it): each answer needs the server's event loop, so the slowest one bounds its
    longest stall (plus a loopback round trip)."""

    def __init__(self, base: str) -> None:
        ctx = multiprocessing.get_context("spawn")
        self._stop = ctx.Event()
        self._slowest = ctx.Value("d", 0.0)
        self._proc = ctx.Process(target=_probe, args=(base, self._stop, self._slowest))

    def __enter__(self) -> StallProbe:
        self._proc.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._proc.join()

    @property
    def max_ms(self) -> float:
        return 1e3 * float(self._slowest.value)


def saved(server: Server) -> float:
    return server.scrape().get(("ionet_checkpoints_total", (("result", "saved"),)), 0.0)


def until(test: Callable[[], bool], timeout_s: float) -> float:
    """Seconds until `test()` holds (polled every 50 ms); inf past `timeout_s`."""
    t0 = time.monotonic()
    while not test():
        if time.monotonic() - t0 > timeout_s:
            return float("inf")
        time.sleep(0.05)
    return time.monotonic() - t0


def rows_of(seconds: float, seed: int) -> np.ndarray:
    rec = synthesize("handheld", duration_s=seconds, seed=seed)
    return np.column_stack([rec.t, rec.imu])


def fill_log(base: str) -> None:
    """A device with an hour of poses (binary frames, as fast as the server takes them)."""
    rows = rows_of(LOG_S + 1.0, seed=5)
    ws = "ws" + base.removeprefix("http")
    with connect_sync(ws, LOG_DEVICE, attachment="handheld", binary=True) as client:
        for lo in range(0, len(rows), 2000):
            client.send(rows[lo : lo + 2000])
        client.end()
        for _ in client:
            pass


def read_poses(base: str) -> int:
    with RestClient(base) as rest:
        return read_with(rest)


def read_with(rest: RestClient) -> int:
    return len(rest.device_poses(LOG_DEVICE)["poses"])


def watch_all(base: str, count: int) -> int:
    url = "ws" + base.removeprefix("http") + f"/v1/watch?device_id={LOG_DEVICE}"
    got = 0
    with ws_connect(url, max_size=None) as ws:
        while got < count:
            got += json.loads(ws.recv())["type"] == "pose"
    return got


def pushed_rows(seconds: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """(times in ns since the epoch, wire rows with t = ns / 1e9) of a synthetic walk."""
    rows = rows_of(seconds, seed)
    ns = 1_765_800_000 * 10**9 + np.round((rows[:, 0] - rows[0, 0]) * 1e9).astype(np.int64)
    return ns, np.column_stack([ns / 1e9, rows[:, 1:]])


def payload_of(ns: np.ndarray, rows: np.ndarray) -> list[dict]:
    """Sensor Logger entries (Android: total acceleration in m/s^2, gyroscope) of `rows`."""
    payload = []
    for k, name in ((1, "totalacceleration"), (4, "gyroscope")):
        for t, v in zip(ns.tolist(), rows[:, k : k + 3].tolist(), strict=True):
            payload.append({"name": name, "time": t, "values": dict(zip("xyz", v, strict=True))})
    return payload


def push_body(megabytes: float) -> bytes:
    """One Sensor Logger push of about `megabytes`."""
    ns, rows = pushed_rows(megabytes * 35.0, seed=6)  # ~29 KB of entries per second
    push = {
        "messageId": 1,
        "sessionId": "big",
        "deviceId": "pusher",
        "payload": payload_of(ns, rows),
    }
    return json.dumps(push).encode()


def push_backlog(base: str, seconds: float, extra: dict) -> None:
    """`seconds` of a walk pushed as 1 s batches as fast as they are answered (an app after a
    dead spot), each 503 waited out as its Retry-After says; then every pose compared with
    REST's on the same samples."""
    ns, rows = pushed_rows(seconds, seed=7)
    answers: dict[int, int] = {}
    with httpx.Client(base_url=base, trust_env=False, timeout=60) as http:
        for i, lo in enumerate(range(0, len(ns), 100)):
            body = {
                "messageId": i,
                "sessionId": "backlog",
                "deviceId": "backlog",
                "payload": payload_of(ns[lo : lo + 100], rows[lo : lo + 100]),
            }
            while (r := http.post("/v1/ingest/sensor-logger", json=body)).status_code == 503:
                answers[503] = answers.get(503, 0) + 1
                time.sleep(float(r.headers["Retry-After"]))
            answers[r.status_code] = answers.get(r.status_code, 0) + 1
        extra["answers"] = answers
        want = http.post("/v1/trajectory", json={"samples": rows.tolist()}).json()["poses"]
    with RestClient(base) as rest:
        extra["caught_up_s"] = round(
            until(lambda: len(rest.device_poses("backlog")["poses"]) >= len(want), 300.0), 1
        )
        got = rest.device_poses("backlog")["poses"]
    g = np.array([[p["t"], p["x"], p["y"], p["psi"]] for p in got])
    w = np.array([[p["t"], p["x"], p["y"], p["psi"]] for p in want])
    same = g.shape == w.shape and bool(np.array_equal(g[:, 0], w[:, 0]))
    extra["poses"] = f"{len(got)}/{len(want)}"
    extra["max_diff_vs_rest"] = float(np.abs(g - w).max()) if same else float("inf")


def json_frame_of(nbytes: int) -> str:
    """An imu message of just under `nbytes`."""
    still = [0.0, 0.0, 9.81, 0.0, 0.0, 0.0]
    samples = [[k * 0.01, *still] for k in range(nbytes // 30)]
    while len(text := json.dumps({"type": "imu", "seq": 0, "samples": samples})) > nbytes:
        del samples[-len(samples) // 20 :]
    return text


def send_and_vanish(base: str, k: int, frame: bytes) -> None:
    url = "ws" + base.removeprefix("http") + f"/v1/stream?device_id=vanish-{k}"
    with contextlib.suppress(OSError, ConnectionClosed), ws_connect(url, max_size=None) as ws:
        ws.send(frame)
        ws.socket.shutdown(socket.SHUT_RDWR)  # gone without a close frame


def sessions(server: Server) -> float:
    return server.scrape().get(("ionet_sessions", ()), 0.0)


def neighbour(name: str, server: Server, redis: Redis | None, extra: dict) -> None:
    """Run one scenario's neighbour; what it measured goes into `extra`."""
    base = server.base
    if name == "poses":
        readers = extra.pop("readers")
        with ThreadPoolExecutor(30) as pool, contextlib.ExitStack() as stack:
            for rest in readers:
                stack.enter_context(rest)
            extra["poses_read"] = sum(pool.map(read_with, readers))
    elif name == "watchers":
        count = read_poses(base)
        with ThreadPoolExecutor(30) as pool:
            extra["poses_watched"] = sum(pool.map(lambda _: watch_all(base, count), range(30)))
    elif name == "backlog":
        push_backlog(base, BACKLOG_S, extra)
    elif name == "push":
        body = extra.pop("body")
        extra["push_mb"] = round(len(body) / 1e6, 1)
        r = httpx.post(
            f"{base}/v1/ingest/sensor-logger", content=body, timeout=120, trust_env=False
        )
        extra["push_status"] = r.status_code
    elif name == "json":
        frame = json_frame_of(MIB - 1024)
        codes = []
        for k in range(4):
            url = "ws" + base.removeprefix("http") + f"/v1/stream?device_id=json-{k}"
            with ws_connect(url, max_size=None) as ws, contextlib.suppress(ConnectionClosed):
                ws.send(frame)
                for message in ws:
                    codes.append(json.loads(message).get("code"))
        extra["json_errors"] = sorted(set(codes))
    elif name == "vanish":
        still = np.tile([0.0, 0.0, 9.81, 0.0, 0.0, 0.0], (((MIB - 8) // 32), 1))
        frame = layout.encode(0, np.arange(len(still)) * 0.01, still)
        before = sessions(server)
        with ThreadPoolExecutor(20) as pool:
            list(pool.map(lambda k: send_and_vanish(base, k, frame), range(60)))
        extra["slots_free_s"] = round(until(lambda: sessions(server) <= before, 30.0), 2)
    elif name in ("restart", "hang"):
        assert redis is not None
        count = saved(server)
        if name == "restart":
            redis.restart()
        else:
            os.kill(redis.proc.pid, signal.SIGSTOP)
            time.sleep(HANG_S)
            count = saved(server)
            os.kill(redis.proc.pid, signal.SIGCONT)
        extra["checkpoints_again_s"] = round(until(lambda: saved(server) > count, 30.0), 2)


def passed(name: str, p99: float, closed: int, stall: float, extra: dict) -> bool:
    ok = p99 <= P99_MS and closed == 0 and stall <= STALL_MS
    if name == "vanish":
        ok = ok and extra["slots_free_s"] <= 2.0
    if name in ("restart", "hang"):
        ok = ok and extra["checkpoints_again_s"] <= 5.0
    if name == "backlog":
        ok = ok and set(extra["answers"]) <= {200, 503} and extra["max_diff_vs_rest"] <= 1e-5
    return ok


def markdown(rows: list[dict]) -> str:
    lines = [
        "| scenario | devices p99 / max ms | closed | lost | loop stall max ms | measured | pass |",
        "|---|---:|---:|---:|---:|---|:---:|",
    ]
    for r in rows:
        s = r["step"]
        extra = ", ".join(f"{k} {v}" for k, v in r["extra"].items())
        lines.append(
            f"| {r['name']} | {s['p99_ms']:.1f} / {s['max_ms']:.1f} | {s['closed']} "
            f"| {s['lost']} | {r['stall_ms']:.1f} | {extra} "
            f"| {'yes' if r['passed'] else 'no'} |"
        )
    return "\n".join(lines) + "\n"


def run_scenario(
    name: str, server: Server, redis: Redis, base: argparse.Namespace, npz: Path, n: int
) -> dict:
    # Built beforehand: the neighbour's own CPU is not the server's load (an HTTP client
    # loads its CA bundle, ~40 ms of CPU: 30 of them at once took a core for a second).
    extra: dict = {"body": push_body(20.0)} if name == "push" else {}
    if name == "poses":
        extra["readers"] = [RestClient(server.base) for _ in range(30)]
    # After the ramp and warm-up of run_step (3 s + N / 40, then --warmup), + 2 s.
    start = 3.0 + DEVICES / 40 + base.warmup + 2.0
    timer = threading.Timer(start, neighbour, (name, server, redis, extra))
    log(f"{name}: {DEVICES} real-time devices, the neighbour {start} s in")
    with StallProbe(server.base) as probe:
        timer.start()
        step = run_step(base, server, npz, n, DEVICES, Path(tempfile.gettempdir()), None)
        timer.join()
    stall = probe.max_ms
    ok = passed(name, step.p99_ms, step.closed, stall, extra)
    log(
        f"{name}: p99 {step.p99_ms:.1f} ms, stall {stall:.1f} ms, {extra}: "
        f"{'PASS' if ok else 'FAIL'}"
    )
    return {"name": name, "step": asdict(step), "stall_ms": stall, "extra": extra, "passed": ok}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m benchmarks.neighbours",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--only", default=",".join(SCENARIOS), help="comma-separated scenarios")
    p.add_argument("--warmup", type=float, default=6.0, help="seconds before measuring (6)")
    p.add_argument("--measure", type=float, default=30.0, help="seconds measured (30)")
    p.add_argument("--data", type=Path, help="datasets folder (default ../shared/datasets)")
    p.add_argument("--out", type=Path, help="results folder (default out/benchmarks/<time>)")
    args = p.parse_args(argv)
    names = args.only.split(",")
    base = parse_args(["--warmup", str(args.warmup), "--measure", str(args.measure)])
    base.data, base.no_ceiling, base.p99_ms = args.data, True, P99_MS
    out = args.out or ROOT / "out" / "benchmarks" / time.strftime("neighbours-%Y%m%d-%H%M%S")
    out.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix="ionet-neighbours-"))
    redis = Redis(work)
    os.environ["IONET_STATE_URL"] = redis.url
    try:
        kind, sources = load_sources(args.data)
        npz = work / "sources.npz"
        save_sources(sources, npz)
        log(f"devices replay {kind} recordings")
        rows = []
        for group in (LOG_SCENARIOS, [n for n in SCENARIOS if n not in LOG_SCENARIOS]):
            todo = [n for n in names if n in group]
            if not todo:
                continue
            # The hour's log is streamed unthrottled (in seconds, not 40 minutes); every
            # other scenario runs on the defaults.
            os.environ["IONET_STREAM_RATE"] = "0" if group is LOG_SCENARIOS else "1.5"
            with start_server(base, out) as server:
                if group is LOG_SCENARIOS:
                    log(f"{LOG_DEVICE}: streaming an hour of poses")
                    fill_log(server.base)
                for name in todo:
                    rows.append(run_scenario(name, server, redis, base, npz, len(sources)))
                    wait_idle(server)
        return publish(out, rows, markdown(rows))
    finally:
        redis.stop()
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
