"""A real nginx (Debian's, installed by .ci/run) running deploy/nginx/ionet.conf."""

from __future__ import annotations

import contextlib
import re
import shutil
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from server_process import ROOT, free_port

CONF = ROOT / "deploy" / "nginx" / "ionet.conf"


def nginx_binary() -> str:
    found = shutil.which("nginx") or (
        "/usr/sbin/nginx" if Path("/usr/sbin/nginx").exists() else None
    )
    if found is None:
        pytest.skip("nginx not installed (.ci/run installs Debian's nginx)")
    return found


@contextlib.contextmanager
def nginx(workdir: Path, upstreams: list[str]) -> Iterator[str]:
    """http://127.0.0.1:PORT of nginx serving deploy/nginx/ionet.conf with its example
    upstreams replaced by `upstreams` (host:port), until the block ends."""
    exe = nginx_binary()
    port = free_port()
    site = CONF.read_text()
    # The shipped server lines, with these addresses.
    params = re.search(r"    server 127\.0\.0\.1:\d+ ([^\n]*)\n", site)
    assert params is not None, "deploy/nginx/ionet.conf lost its upstream servers"
    servers = "".join(f"    server {u} {params[1]}\n" for u in upstreams)
    site, n = re.subn(r"(    server 127\.0\.0\.1:\d+ [^\n]*\n)+", servers, site)
    assert n == 1, "deploy/nginx/ionet.conf lost its upstream servers"
    site = site.replace("listen 127.0.0.1:8080;", f"listen 127.0.0.1:{port};")
    site = site.replace("/var/log/nginx/access.log", f"{workdir}/logs/access.log")
    for sub in ("logs", "tmp"):
        (workdir / sub).mkdir(exist_ok=True)
    main = f"""
pid {workdir}/nginx.pid;
error_log {workdir}/logs/error.log warn;
worker_processes 1;
events {{ worker_connections 256; }}
http {{
    access_log {workdir}/logs/access.log;
    client_body_temp_path {workdir}/tmp/body;
    proxy_temp_path {workdir}/tmp/proxy;
    fastcgi_temp_path {workdir}/tmp/fastcgi;
    uwsgi_temp_path {workdir}/tmp/uwsgi;
    scgi_temp_path {workdir}/tmp/scgi;
{site}
}}
"""
    conf = workdir / "nginx.conf"
    conf.write_text(main)
    cmd = [exe, "-p", str(workdir), "-c", str(conf), "-g", "daemon off;"]
    check = subprocess.run([*cmd[:-2], "-t"], capture_output=True, text=True)
    assert check.returncode == 0, check.stderr
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 20
        while True:
            assert proc.poll() is None, (workdir / "logs" / "error.log").read_text()
            try:
                httpx.get(url + "/healthz", timeout=2, trust_env=False)
                break
            except httpx.TransportError:
                assert time.monotonic() < deadline, "nginx did not answer in 20 s"
                time.sleep(0.05)
        yield url
    finally:
        proc.terminate()
        proc.wait(10)
