"""A real redis-server (Debian's, installed by .ci/run) on a free loopback port, which a test
may restart empty or hang (SIGSTOP) as an operator's Redis would."""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import redis

from server_process import free_port


class RedisServer:
    def __init__(self, workdir: Path) -> None:
        exe = shutil.which("redis-server")
        if exe is None:
            pytest.skip("redis-server not installed (.ci/run installs Debian's redis-server)")
        self.port = free_port()
        self.log = workdir / "redis.log"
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
            "--logfile",
            str(self.log),
        ]
        self.url = f"redis://127.0.0.1:{self.port}/0"
        self.proc = self._start()

    def _start(self) -> subprocess.Popen[bytes]:
        proc = subprocess.Popen(self.cmd, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
        client = redis.Redis.from_url(self.url)
        deadline = time.monotonic() + 30
        while True:
            assert proc.poll() is None, f"redis-server exited: {self.log.read_text()}"
            try:
                if client.ping():
                    break
            except redis.ConnectionError:
                assert time.monotonic() < deadline, "redis-server did not answer in 30 s"
                time.sleep(0.05)
        client.close()
        return proc

    def restart(self) -> None:
        """Stop it and start it again on the same port, empty (no persistence)."""
        self.stop()
        self.proc = self._start()

    @contextlib.contextmanager
    def hung(self) -> Iterator[None]:
        """SIGSTOP for the block: connections are accepted, nothing is answered."""
        os.kill(self.proc.pid, signal.SIGSTOP)
        try:
            yield
        finally:
            os.kill(self.proc.pid, signal.SIGCONT)

    def stop(self) -> None:
        self.proc.terminate()
        self.proc.wait(10)


@contextlib.contextmanager
def redis_server(workdir: Path) -> Iterator[str]:
    """redis://127.0.0.1:PORT/0 of a fresh, unpersisted redis-server until the block ends."""
    with running_redis(workdir) as server:
        yield server.url


@contextlib.contextmanager
def running_redis(workdir: Path) -> Iterator[RedisServer]:
    server = RedisServer(workdir)
    try:
        yield server
    finally:
        server.stop()
