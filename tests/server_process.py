"""Servers as child processes for the tests (`ionet serve`, Prometheus): started with their
output in a log file, waited for until a URL answers 200, stopped with SIGTERM.

Every wait is bounded in time, and a failure says why with the end of the process's log.
"""

from __future__ import annotations

import contextlib
import os
import socket
import ssl
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[1]
HOST = "127.0.0.1"


def free_port() -> int:
    with socket.socket() as s:
        s.bind((HOST, 0))
        return int(s.getsockname()[1])


def child_env(extra: dict[str, str] | None = None) -> dict[str, str]:
    """Environment for child processes: the source tree first, as pytest's `pythonpath`.
    Servers admit by the hard cap alone (IONET_ADMIT_LOAD=0): what other tests check must not
    depend on how busy the box is; tests/api/test_admission.py turns the measured load on."""
    path = os.pathsep.join([str(ROOT / "service"), str(ROOT / "clients" / "python")])
    old = os.environ.get("PYTHONPATH")
    return {
        **os.environ,
        "PYTHONPATH": f"{path}{os.pathsep}{old}" if old else path,
        "IONET_ADMIT_LOAD": "0",
        **(extra or {}),
    }


def ionet_serve(port: int, *args: str) -> list[str]:
    """The `ionet serve` command line on HOST:`port`, run from the source tree."""
    return [sys.executable, "-m", "ionet.cli", "serve", "--host", HOST, "--port", str(port), *args]


def tail(log: Path, n: int = 8000) -> str:
    try:
        return log.read_text(errors="replace")[-n:]
    except OSError:
        return "<no log>"


def wait_ready(
    proc: subprocess.Popen[bytes],
    url: str,
    log: Path,
    timeout: float = 90.0,
    verify: ssl.SSLContext | bool = True,
) -> None:
    """Poll `url` until it answers 200; raises if the process exits, the service says it
    failed (models that do not load), or `timeout` passes."""
    deadline = time.monotonic() + timeout
    last = "no answer"
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"{proc.args!r} exited {proc.returncode}:\n{tail(log)}")
        try:
            r = httpx.get(url, timeout=5.0, verify=verify, trust_env=False)
            if r.status_code == 200:
                return
            last = f"HTTP {r.status_code}: {r.text[:200]}"
            if '"failed"' in r.text:
                break
        except httpx.TransportError as err:
            last = repr(err)
        time.sleep(0.2)
    raise RuntimeError(f"{url} not ready ({last}):\n{tail(log)}")


def stop(proc: subprocess.Popen[bytes], grace: float = 15.0) -> None:
    """SIGTERM (a graceful shutdown), then SIGKILL after `grace` seconds."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(grace)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)


@contextlib.contextmanager
def running(
    cmd: list[str],
    log: Path,
    ready_url: str,
    env: dict[str, str] | None = None,
    cwd: Path = ROOT,
    timeout: float = 90.0,
    verify: ssl.SSLContext | bool = True,
) -> Iterator[subprocess.Popen[bytes]]:
    """`cmd` running (output to `log`) once `ready_url` answers 200; stopped on exit."""
    with log.open("wb") as fh:
        proc = subprocess.Popen(
            cmd, cwd=cwd, env=env, stdout=fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL
        )
    try:
        wait_ready(proc, ready_url, log, timeout, verify)
        yield proc
    finally:
        stop(proc)
