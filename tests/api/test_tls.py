"""`ionet serve --ssl-certfile --ssl-keyfile`: https and wss with a certificate made here.

Phones' browsers give motion sensors only to secure pages, so this is how a phone on the
same network reaches the service (docs/phone.md). The certificate is self-signed for
127.0.0.1 by the openssl CLI, and the clients trust exactly it.
"""

from __future__ import annotations

import asyncio
import shutil
import ssl
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from conftest import SERVER_ENV, walk
from ionet_client import connect
from server_process import child_env, free_port, ionet_serve, running

pytestmark = pytest.mark.skipif(shutil.which("openssl") is None, reason="no openssl CLI")


def self_signed(tmp: Path) -> tuple[Path, Path]:
    cert, key = tmp / "cert.pem", tmp / "key.pem"
    subprocess.run(
        [
            "openssl",
            "req",
            "-x509",
            "-newkey",
            "rsa:2048",
            "-nodes",
            "-days",
            "1",
            "-keyout",
            str(key),
            "-out",
            str(cert),
            "-subj",
            "/CN=127.0.0.1",
            "-addext",
            "subjectAltName=IP:127.0.0.1,DNS:localhost",
        ],
        check=True,
        capture_output=True,
        timeout=60,
    )
    return cert, key


@pytest.fixture(scope="module")
def tls_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[str, Path]]:
    tmp = tmp_path_factory.mktemp("tls")
    cert, key = self_signed(tmp)
    port = free_port()
    cmd = ionet_serve(port, "--ssl-certfile", str(cert), "--ssl-keyfile", str(key))
    log = tmp / "ionet.log"
    base = f"127.0.0.1:{port}"
    trust = ssl.create_default_context(cafile=str(cert))
    with running(cmd, log, f"https://{base}/readyz", child_env(SERVER_ENV), verify=trust):
        yield base, cert
    assert "Traceback" not in log.read_text(), log.read_text()


def test_https_answers_and_plain_http_does_not(tls_server: tuple[str, Path]) -> None:
    base, cert = tls_server
    trust = ssl.create_default_context(cafile=str(cert))
    r = httpx.get(f"https://{base}/healthz", verify=trust, trust_env=False)
    assert r.json() == {"status": "ok"}
    with pytest.raises(httpx.HTTPError):
        httpx.get(f"https://{base}/healthz", trust_env=False)  # the self-signed cert is untrusted
    with pytest.raises(httpx.HTTPError):
        httpx.get(f"http://{base}/healthz", trust_env=False, timeout=5)


def test_wss_streams_poses(tls_server: tuple[str, Path]) -> None:
    base, cert = tls_server
    samples = walk("handheld", 3.0)

    async def run() -> tuple[list[dict], dict]:
        client = await connect(
            f"wss://{base}", "tls-dev", ssl=ssl.create_default_context(cafile=str(cert))
        )
        await client.send(samples)
        await client.end()
        poses, end = [], {}
        async for msg in client:
            if msg["type"] == "pose":
                poses.append(msg)
            elif msg["type"] == "end":
                end = msg
        return poses, end

    poses, end = asyncio.run(run())
    assert len(poses) == (len(samples) - 1) // 10 == end["poses"]


def test_serve_needs_both_files(tmp_path: Path) -> None:
    cert, _ = self_signed(tmp_path)
    out = subprocess.run(
        [sys.executable, "-m", "ionet.cli", "serve", "--ssl-certfile", str(cert)],
        capture_output=True,
        text=True,
        env=child_env(),
        timeout=60,
    )
    assert out.returncode != 0
    assert "give both --ssl-certfile and --ssl-keyfile" in out.stderr
