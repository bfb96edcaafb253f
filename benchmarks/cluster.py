"""Several `ionet serve` replicas on this machine behind the shipped nginx configuration, as
the deployment scales out (deploy/nginx/ionet.conf: consistent hashing on ?device_id=): one
event loop per replica, so a box's cores all serve streams.

Replicas keep their checkpoints in memory: nginx sends every connection of a device to the
same replica, and nothing here kills one (tests/api/test_scale_out.py covers failover, with
Redis).
"""

from __future__ import annotations

import contextlib
import re
import shutil
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import httpx

from benchmarks.processes import HOST, ROOT, free_port, wait_or_kill
from benchmarks.progress import log

CONF = ROOT / "deploy" / "nginx" / "ionet.conf"
READY_S = 20.0


def nginx_conf(upstreams: list[str], port: int, workdir: Path) -> str:
    """A whole nginx.conf around deploy/nginx/ionet.conf, with its example upstreams, port and
    log path replaced."""
    site = CONF.read_text()
    params = re.search(r"    server 127\.0\.0\.1:\d+ ([^\n]*)\n", site)
    if params is None:
        raise RuntimeError(f"{CONF} lost its upstream servers")
    servers = "".join(f"    server {u} {params[1]}\n" for u in upstreams)
    site = re.sub(r"(    server 127\.0\.0\.1:\d+ [^\n]*\n)+", servers, site)
    site = site.replace("listen 127.0.0.1:8080;", f"listen {HOST}:{port};")
    site = re.sub(r"access_log [^;]*;", "access_log off;", site)  # no file to write per request
    temp = "\n".join(
        f"    {kind}_temp_path {workdir}/tmp/{kind};"
        for kind in ("client_body", "proxy", "fastcgi", "uwsgi", "scgi")
    )
    return (
        f"pid {workdir}/nginx.pid;\nerror_log {workdir}/error.log warn;\n"
        "worker_processes 1;\nevents { worker_connections 4096; }\n"
        f"http {{\n    access_log off;\n{temp}\n{site}\n}}\n"
    )


@contextlib.contextmanager
def nginx(upstreams: list[str], workdir: Path) -> Iterator[tuple[str, subprocess.Popen[bytes]]]:
    """http://HOST:PORT of nginx in front of `upstreams` (host:port), and its process."""
    exe = shutil.which("nginx") or "/usr/sbin/nginx"
    if not Path(exe).exists():
        raise RuntimeError("--replicas needs nginx (Debian: apt-get install nginx)")
    workdir = workdir.resolve()  # nginx reads relative paths against its prefix (-p)
    (workdir / "tmp").mkdir(parents=True, exist_ok=True)
    port = free_port()
    conf = workdir / "nginx.conf"
    conf.write_text(nginx_conf(upstreams, port, workdir))
    cmd = [exe, "-p", str(workdir), "-c", str(conf), "-g", "daemon off;"]
    popen = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT, cwd=ROOT)
    base = f"http://{HOST}:{port}"
    try:
        deadline = time.monotonic() + READY_S
        while True:
            if popen.poll() is not None:
                raise RuntimeError(f"nginx exited; see {workdir / 'error.log'}")
            with contextlib.suppress(httpx.HTTPError):
                httpx.get(f"{base}/healthz", timeout=2, trust_env=False)
                break
            if time.monotonic() > deadline:
                raise TimeoutError(f"nginx not answering after {READY_S:.0f} s")
            time.sleep(0.1)
        log(f"nginx pid {popen.pid} at {base} in front of {', '.join(upstreams)}")
        yield base, popen
    finally:
        popen.terminate()
        wait_or_kill(popen, 10)
