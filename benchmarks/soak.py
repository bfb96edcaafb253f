"""Soak: devices streaming for a long time through nginx to replicas that restart under them.

    python -m benchmarks.soak              # 50 devices, 30 min, a restart every 10 min
    python -m benchmarks.soak --devices 5 --minutes 2 --restart-every 0.5

Starts a real redis-server, `--replicas` `ionet serve` processes sharing it
(IONET_STATE_URL) and a real nginx running deploy/nginx/ionet.conf in front of them. N
devices (`ionet_client.ResumingStream`, one asyncio loop here) stream synthetic walks in real
time, 10 samples per frame, through nginx. Every `--restart-every` minutes one replica, in
turn, gets SIGTERM (it drains: poses sent, sessions checkpointed, closed 1012) and is started
again on its port; its devices resume on the other replica meanwhile. At the end each device
sends `end`. A session is lost when its device got no `end` or more than one stride fewer
poses than the strides it sent. Replica RSS is sampled every 10 s; "growth" is the largest
rise over a replica's lifetime after its first minute.

Results go to --out (default out/benchmarks/soak-<time>/): results.md and results.json.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from benchmarks.cluster import nginx_conf
from benchmarks.processes import HOST, ROOT, free_port, wait_or_kill
from benchmarks.procstat import rss_bytes
from benchmarks.progress import log
from benchmarks.server import spawn, wait_ready
from ionet_client import ResumingStream


@dataclass
class Replica:
    port: int
    log_path: Path
    env: dict[str, str]
    popen: subprocess.Popen[bytes] | None = None
    started: float = 0.0
    rss: list[tuple[float, int]] = field(default_factory=list)  # (s since its start, bytes)
    growth_mb: list[float] = field(default_factory=list)  # one per lifetime

    def start(self) -> None:
        """On its port again; one log across its lifetimes."""
        self.popen = spawn(self.port, self.log_path, self.env, append=True)
        wait_ready(self.popen, f"http://{HOST}:{self.port}", self.log_path)
        self.started, self.rss = time.monotonic(), []

    def stop(self) -> None:
        """SIGTERM (a drain) and wait; closes this lifetime's RSS record."""
        if self.popen is not None and self.popen.poll() is None:
            self.popen.send_signal(signal.SIGTERM)
            self.popen.wait(60)
        settled = [b for s, b in self.rss if s >= 60.0]
        if len(settled) > 1:
            self.growth_mb.append((max(settled) - settled[0]) / 2**20)

    def sample(self) -> None:
        if self.popen is not None and self.popen.poll() is None:
            self.rss.append((time.monotonic() - self.started, rss_bytes(self.popen.pid)))


@contextlib.contextmanager
def process(cmd: list[str], log_path: Path) -> Iterator[subprocess.Popen[bytes]]:
    with log_path.open("wb") as fh:
        popen = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT)
    try:
        yield popen
    finally:
        popen.terminate()
        wait_or_kill(popen, 10)  # one that ignores SIGTERM must not outlive the soak


@dataclass
class Device:
    name: str
    strides: int = 0  # strides of the samples sent
    poses: int = 0
    reconnects: int = 0
    ended: bool = False
    error: str = ""


async def device(dev: Device, url: str, rows: np.ndarray, until: float) -> None:
    stream = ResumingStream(url, dev.name)
    try:
        await stream.open()

        async def read() -> None:
            async for msg in stream:
                if msg["type"] == "pose":
                    dev.poses += 1
                elif msg["type"] == "end":
                    dev.ended = True
                    return

        reader = asyncio.create_task(read())
        start, k = time.monotonic(), 0
        while time.monotonic() < until and not reader.done():
            lo = (k * 10) % (len(rows) - 10)
            frame = rows[lo : lo + 10].copy()
            frame[:, 0] = (k * 10 + np.arange(10)) / 100.0  # one clock across the loops
            await stream.send(frame)
            k += 1
            dev.strides = (k * 10 - 1) // 10
            await asyncio.sleep(max(0.0, start + k * 0.1 - time.monotonic()))
        await stream.end()
        await asyncio.wait_for(reader, 120)
    except Exception as err:  # a lost session: what happened goes in the report
        dev.error = f"{type(err).__name__}: {err}"
    finally:
        dev.reconnects = max(0, len(stream.readies) - 1)
        with contextlib.suppress(Exception):
            await stream.close()


async def soak(args: argparse.Namespace, url: str, replicas: list[Replica]) -> list[Device]:
    from ionet.core.synthetic import synthesize

    walks = [synthesize("handheld", 120.0, seed=i) for i in range(8)]
    sources = [np.column_stack([w.t, w.imu]) for w in walks]
    until = time.monotonic() + 60 * args.minutes
    devices = [Device(f"soak-{i}") for i in range(args.devices)]
    tasks = [
        asyncio.create_task(device(d, url, sources[i % 8], until)) for i, d in enumerate(devices)
    ]
    next_restart, turn = time.monotonic() + 60 * args.restart_every, 0
    while not all(t.done() for t in tasks):
        await asyncio.sleep(10.0 if time.monotonic() < until else 1.0)
        for r in replicas:
            r.sample()
        if time.monotonic() >= next_restart and time.monotonic() < until:
            r = replicas[turn % len(replicas)]
            log(f"restarting replica :{r.port} (SIGTERM)")
            await asyncio.to_thread(r.stop)
            await asyncio.to_thread(r.start)
            log(f"replica :{r.port} back")
            next_restart, turn = next_restart + 60 * args.restart_every, turn + 1
        alive = sum(not t.done() for t in tasks)
        log(f"{alive} devices streaming, poses {sum(d.poses for d in devices)}")
    return devices


def report(args: argparse.Namespace, devices: list[Device], replicas: list[Replica]) -> dict:
    lost = [d for d in devices if d.error or not d.ended or d.poses < d.strides - 1]
    return {
        "devices": args.devices,
        "minutes": args.minutes,
        "restart_every_min": args.restart_every,
        "replicas": len(replicas),
        "sessions_lost": len(lost),
        "lost": [asdict(d) for d in lost],
        "poses": sum(d.poses for d in devices),
        "strides": sum(d.strides for d in devices),
        "reconnects": sum(d.reconnects for d in devices),
        "rss_growth_mb": [round(g, 1) for r in replicas for g in r.growth_mb],
    }


def markdown(result: dict) -> str:
    growth = ", ".join(f"{g:.1f}" for g in result["rss_growth_mb"]) or "n/a (lifetimes < 2 min)"
    return "\n".join(
        [
            "| devices | minutes | restart every | sessions lost | poses / strides | reconnects "
            "| RSS growth per replica lifetime [MB] |",
            "|---|---|---|---|---|---|---|",
            f"| {result['devices']} | {result['minutes']:g} | {result['restart_every_min']:g} min "
            f"| {result['sessions_lost']} | {result['poses']} / {result['strides']} "
            f"| {result['reconnects']} | {growth} |",
        ]
    )


def main(argv: list[str] | None = None) -> int:
    raw = argparse.RawDescriptionHelpFormatter
    parser = argparse.ArgumentParser(
        "python -m benchmarks.soak", description=__doc__, formatter_class=raw
    )
    parser.add_argument("--devices", type=int, default=50)
    parser.add_argument("--minutes", type=float, default=30.0)
    parser.add_argument("--restart-every", type=float, default=10.0, help="minutes")
    parser.add_argument("--replicas", type=int, default=2)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args(argv)
    for exe in ("redis-server", "nginx"):
        if not (shutil.which(exe) or Path(f"/usr/sbin/{exe}").exists()):
            print(
                f"soak: {exe} not found (apt-get install {exe.split('-')[0]}-server or nginx)",
                file=sys.stderr,
            )
            return 2
    # Absolute: nginx resolves a relative -c against its -p prefix.
    out = (args.out or ROOT / "out" / "benchmarks" / time.strftime("soak-%Y%m%d-%H%M%S")).resolve()
    out.mkdir(parents=True, exist_ok=True)
    redis_port, front = free_port(), free_port()
    redis_cmd = [
        "redis-server",
        "--port",
        str(redis_port),
        "--bind",
        HOST,
        "--save",
        "",
        "--appendonly",
        "no",
        "--dir",
        str(out),
    ]
    env = {
        "IONET_STATE_URL": f"redis://{HOST}:{redis_port}/0",
        "IONET_LOG_LEVEL": "warning",
        "IONET_MAX_SESSIONS_PER_CLIENT": str(args.devices + 1),
    }
    replicas = [Replica(free_port(), out / f"replica-{k}.log", env) for k in range(args.replicas)]
    nginx = shutil.which("nginx") or "/usr/sbin/nginx"
    conf = out / "nginx.conf"
    (out / "tmp").mkdir(exist_ok=True)
    conf.write_text(nginx_conf([f"{HOST}:{r.port}" for r in replicas], front, out))
    with (
        process(redis_cmd, out / "redis.log"),
        process([nginx, "-p", str(out), "-c", str(conf), "-g", "daemon off;"], out / "nginx.log"),
    ):
        for r in replicas:
            r.start()
        try:
            devices = asyncio.run(soak(args, f"ws://{HOST}:{front}", replicas))
        finally:
            for r in replicas:
                r.stop()
    result = report(args, devices, replicas)
    (out / "results.json").write_text(json.dumps(result, indent=2))
    (out / "results.md").write_text(markdown(result) + "\n")
    print(markdown(result))
    log(f"results in {out}")
    return 0 if result["sessions_lost"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
