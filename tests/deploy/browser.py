"""Headless Chromium driven over the DevTools Protocol, for the web page's tests.

Skipped where no Chromium is installed (`apt-get install chromium`; .ci/run does it).
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import json
import shutil
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest

from server_process import free_port

BROWSER = next(
    (p for p in map(shutil.which, ("chromium", "chromium-browser", "google-chrome")) if p), None
)
needs_chromium = pytest.mark.skipif(
    BROWSER is None, reason="no Chromium to drive the page (apt-get install chromium)"
)


@contextlib.contextmanager
def chromium(tmp: Path) -> Iterator[str]:
    """Headless Chromium; yields the DevTools WebSocket URL of its page."""
    port = free_port()
    assert BROWSER is not None
    proc = subprocess.Popen(
        [
            BROWSER,
            "--headless=new",
            "--no-sandbox",
            "--disable-gpu",
            "--no-first-run",
            f"--remote-debugging-port={port}",
            "--remote-debugging-address=127.0.0.1",
            f"--user-data-dir={tmp / 'profile'}",
            "--window-size=1300,850",
            "about:blank",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 30
        while True:
            try:
                pages = httpx.get(f"http://127.0.0.1:{port}/json", trust_env=False).json()
                yield next(p["webSocketDebuggerUrl"] for p in pages if p["type"] == "page")
                break
            except (httpx.HTTPError, StopIteration):
                if time.monotonic() > deadline or proc.poll() is not None:
                    raise RuntimeError("Chromium did not open its DevTools port") from None
                time.sleep(0.2)
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()


class DevTools:
    def __init__(self, ws) -> None:
        self.ws = ws
        self.ids = itertools.count(1)

    async def call(self, method: str, **params) -> dict:
        i = next(self.ids)
        await self.ws.send(json.dumps({"id": i, "method": method, "params": params}))
        while True:
            msg = json.loads(await asyncio.wait_for(self.ws.recv(), 30))
            if msg.get("id") == i:
                assert "error" not in msg, msg
                return msg["result"]

    async def js(self, expr: str):
        out = await self.call("Runtime.evaluate", expression=expr, returnByValue=True)
        assert "exceptionDetails" not in out, out
        return out["result"].get("value")

    async def download(self, button: str, folder: Path, pattern: str, timeout: float) -> Path:
        """Click the element with id `button`; the file it downloads into `folder`."""
        await self.call("Browser.setDownloadBehavior", behavior="allow", downloadPath=str(folder))
        await self.js(f"document.getElementById({json.dumps(button)}).click()")
        deadline = time.monotonic() + timeout
        # Chromium writes NAME.crdownload and renames it when done: `pattern` sees whole files.
        while not (done := sorted(folder.glob(pattern))):
            if time.monotonic() > deadline:
                raise AssertionError(f"no {pattern} in {folder}: {sorted(folder.iterdir())}")
            await asyncio.sleep(0.1)
        return done[-1]

    async def wait_for(self, expr: str, timeout: float, detail: str = "''") -> None:
        """Poll `expr` until true; on timeout, fail with the value of `detail`."""
        deadline = time.monotonic() + timeout
        while not await self.js(expr):
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out waiting for {expr}: {await self.js(detail)}")
            await asyncio.sleep(0.25)
