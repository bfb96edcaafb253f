"""`ionet serve` as the benchmarks run it: a subprocess on a free loopback port, waited for
until /readyz answers 200, with the service settings a benchmark's options ask for.

(The test suite has its own helper, tests/server_process.py: the benchmarks are run from the
repository root as a package, the tests from pytest's path, and neither imports the other.)
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import httpx

from benchmarks.processes import HOST, ROOT, free_port, wait_or_kill
from benchmarks.procstat import rss_bytes
from benchmarks.progress import log
from benchmarks.server_metrics import scrape

READY_S = 120.0  # loading and warming every model at every batch size


@dataclass
class Server:
    """What a benchmark drives: devices connect to `base`, which is the one `ionet serve` or
    nginx in front of several (benchmarks.cluster); metrics and CPU cover all of them."""

    base: str
    pid: int | None  # the (first) replica's: what a profiler attaches to
    popen: subprocess.Popen[bytes] | None = None
    replicas: list[str] = field(default_factory=list)  # each replica's own base URL
    processes: dict[str, int] = field(default_factory=dict)  # server side, by name, metered

    def scrape(self) -> dict[tuple[str, tuple[tuple[str, str], ...]], float]:
        """Every replica's /metrics, summed sample by sample."""
        total: dict[tuple[str, tuple[tuple[str, str], ...]], float] = {}
        for base in self.replicas or [self.base]:
            for key, value in scrape(base).items():
                total[key] = total.get(key, 0.0) + value
        return total

    def rss_mb(self) -> float:
        """Resident memory of the replicas (not nginx) [MiB]."""
        pids = [p for name, p in self.processes.items() if name.startswith("server")]
        return sum(rss_bytes(p) for p in pids) / 2**20 if pids else float("nan")


def server_env(args: argparse.Namespace) -> dict[str, str]:
    env = {"IONET_MAX_SESSIONS_PER_CLIENT": "100000"}  # every simulated phone is 127.0.0.1
    for opt, var in (
        ("precision", "IONET_PRECISION"),
        ("batch_size", "IONET_BATCH_SIZE"),
        ("deadline_ms", "IONET_BATCH_DEADLINE_MS"),
        ("intra_threads", "IONET_INTRA_THREADS"),
    ):
        value = getattr(args, opt)
        if value is not None:
            env[var] = str(value)
    if args.models:
        env["IONET_MODELS"] = str(Path(args.models).resolve())
    if getattr(args, "admit_load", None) is not None:
        env["IONET_ADMIT_LOAD"] = str(args.admit_load)
    return env


def effective_settings(env: dict[str, str]):
    """The service's Settings as the subprocess will see them."""
    from ionet.api.settings import Settings

    saved = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:
        return Settings()
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def spawn(
    port: int,
    log_path: Path,
    env: dict[str, str],
    prefix: list[str] | None = None,
    append: bool = False,
) -> subprocess.Popen[bytes]:
    """`ionet serve` on HOST:`port` (run by `prefix`, e.g. a profiler, instead of this
    interpreter), its output in `log_path`, `env` over this process's."""
    cmd = [
        *(prefix or [sys.executable]),
        "-m",
        "ionet.cli",
        "serve",
        "--host",
        HOST,
        "--port",
        str(port),
    ]
    with log_path.open("ab" if append else "wb") as fh:
        return subprocess.Popen(
            cmd,
            stdout=fh,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            cwd=ROOT,
            env={**os.environ, **env},
        )


def wait_ready(popen: subprocess.Popen[bytes], base: str, log_path: Path) -> None:
    """Until `base`/readyz answers 200; raises if the server exits, fails or takes READY_S."""
    deadline = time.monotonic() + READY_S
    while True:
        if popen.poll() is not None:
            raise RuntimeError(f"ionet serve exited ({popen.returncode}); see {log_path}")
        with contextlib.suppress(httpx.HTTPError):
            r = httpx.get(f"{base}/readyz", timeout=2, trust_env=False)
            if r.status_code == 200:
                return
            if '"failed"' in r.text:
                raise RuntimeError(f"ionet serve failed to start: {r.text}; see {log_path}")
        if time.monotonic() > deadline:
            raise TimeoutError(f"ionet serve not ready after {READY_S:.0f} s; see {log_path}")
        time.sleep(0.25)


@contextlib.contextmanager
def start_server(
    args: argparse.Namespace, out: Path, prefix: list[str] | None = None, tag: str = "server"
) -> Iterator[Server]:
    """`ionet serve`, or with `args.replicas` > 1 that many behind nginx (benchmarks.cluster)."""
    from benchmarks.cluster import nginx

    n = getattr(args, "replicas", 1)
    env = {**server_env(args), "IONET_LOG_LEVEL": "warning"}
    tags = [tag] if n == 1 else [f"{tag}-{k}" for k in range(n)]
    ports = [free_port() for _ in tags]
    popens = [spawn(p, out / f"{t}.log", env, prefix) for p, t in zip(ports, tags, strict=True)]
    bases = [f"http://{HOST}:{p}" for p in ports]
    try:
        for popen, base, t in zip(popens, bases, tags, strict=True):
            wait_ready(popen, base, out / f"{t}.log")
            log(f"{t}: ionet serve pid {popen.pid} ready at {base}")
        processes = {f"server{k}": p.pid for k, p in enumerate(popens)}
        if n == 1:
            yield Server(bases[0], popens[0].pid, popens[0], bases, processes)
        else:
            with nginx([b.removeprefix("http://") for b in bases], out / "nginx") as (front, ng):
                yield Server(front, popens[0].pid, popens[0], bases, {**processes, "nginx": ng.pid})
    finally:
        for popen in popens:
            if popen.poll() is None:
                popen.send_signal(signal.SIGINT)  # graceful: lets cProfile write its output
        for popen in popens:
            wait_or_kill(popen, 30)


def wait_idle(server: Server, timeout: float = 60.0) -> None:
    """Until the previous step's sessions are gone (ionet_sessions == 0 on every replica)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if server.scrape().get(("ionet_sessions", ()), 1.0) == 0.0:
            return
        time.sleep(0.5)
    log(f"warning: sessions still open after {timeout:.0f} s")
