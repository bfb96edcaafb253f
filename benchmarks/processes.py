"""What every benchmark that starts processes needs: the repository, the host they listen on,
a free port, and an end for a process asked to stop. Below benchmarks.server and
benchmarks.cluster, which both start processes (and so do not import each other for it)."""

from __future__ import annotations

import socket
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
HOST = "127.0.0.1"


def free_port() -> int:
    with socket.socket() as s:
        s.bind((HOST, 0))
        return int(s.getsockname()[1])


def wait_or_kill(popen: subprocess.Popen[bytes], grace_s: float) -> None:
    """Wait up to `grace_s` for a process asked to end, then kill it."""
    try:
        popen.wait(grace_s)
    except subprocess.TimeoutExpired:
        popen.kill()
        popen.wait(10)
