"""The phone page against a service with IONET_AUTH_SECRET set, in a real headless Chromium.

Opened as `/?device_id=D&token=T`, the page fills in both and passes the token as `?token=`
on the sockets it opens: it streams a CSV (`stream`) and watches the device (`watch`). With
the token field emptied, both sockets are refused (`no_token`, close 1008) and said so.
"""

from __future__ import annotations

import asyncio
from pathlib import Path
from urllib.parse import urlencode

import numpy as np
from browser import DevTools, chromium, needs_chromium
from ionet_stack import imu_sources, ionet_server

from ionet.api.auth import Scope, issue

pytestmark = needs_chromium
SECRET = "a-page-test-secret-of-thirty-two-characters"
DEVICE = "page-phone"
SECONDS = 4.0
STATUS = "document.getElementById('s-status').textContent"
LOG = "document.getElementById('log').innerText"


async def click_start(dt: DevTools, source: str) -> None:
    # A click on a disabled Start does nothing, and the waits after it would only time out.
    # For a CSV or a watch, Start sets `state.running` before the click returns.
    started = await dt.js(
        f"{{ const s = document.getElementById('source'); s.value = '{source}';"
        "s.dispatchEvent(new Event('change'));"
        "document.getElementById('start').click(); state.running }"
    )
    assert started, f"Start did nothing for {source}: {await dt.js(LOG)}"


async def drive(devtools: str, base: str, tok: str, csv: Path, n_rows: int) -> dict:
    from websockets.asyncio.client import connect

    async with connect(devtools, max_size=None, proxy=None) as ws:
        dt = DevTools(ws)
        await dt.call("Page.enable")
        query = urlencode({"device_id": DEVICE, "token": tok})
        await dt.call("Page.navigate", url=f"{base}/?{query}")
        await dt.wait_for("document.readyState === 'complete' && typeof state === 'object'", 15)
        out = {
            "device": await dt.js("document.getElementById('device').value"),
            "token": await dt.js("document.getElementById('token').value"),
        }
        await dt.js("document.getElementById('speed').value = '20'")
        doc = await dt.call("DOM.getDocument")
        node = await dt.call("DOM.querySelector", nodeId=doc["root"]["nodeId"], selector="#file")
        await dt.call("DOM.setFileInputFiles", files=[str(csv)], nodeId=node["nodeId"])
        # The page reads the file after this returns; until then Start is enabled for the
        # default source (the phone) and disabled once the source is the CSV.
        await dt.wait_for(f"state.samples?.length === {n_rows}", 10, LOG)

        await click_start(dt, "csv")
        # Deadlines against a hang, not timings: a loaded 2-core box once needed over 30 s.
        await dt.wait_for(f"{STATUS}.startsWith('closed')", 120, LOG)
        out["streamed"] = {"status": await dt.js(STATUS), "poses": await dt.js("state.poses")}

        await click_start(dt, "watch")
        await dt.wait_for(f"state.poses.length >= {len(out['streamed']['poses'])}", 60, LOG)
        out["watched"] = await dt.js("state.poses")
        await dt.js("document.getElementById('stop').click()")
        await dt.wait_for("!state.running", 10, LOG)

        await dt.js("document.getElementById('token').value = ''")
        for source in ("csv", "watch"):
            await click_start(dt, source)
            await dt.wait_for(f"{STATUS}.startsWith('closed')", 60, LOG)
            out[f"{source}_without_token"] = await dt.js(STATUS)
        out["log"] = await dt.js(LOG)
        return out


def test_page_passes_the_token_of_its_url_to_stream_and_watch(tmp_path: Path) -> None:
    ((_, t, imu),) = imu_sources(None, 1, SECONDS)
    csv = tmp_path / "walk.csv"
    rows = np.column_stack([t, imu])
    np.savetxt(csv, rows, delimiter=",", header="t,ax,ay,az,gx,gy,gz", comments="", fmt="%.6f")
    tok = issue(SECRET, DEVICE, 600, [Scope.STREAM, Scope.WATCH])
    env = {"IONET_AUTH_SECRET": SECRET, "IONET_LOG_LEVEL": "info"}
    with ionet_server(tmp_path, env) as base, chromium(tmp_path) as devtools:
        got = asyncio.run(drive(devtools, base, tok, csv, len(rows)))
    log = got["log"]
    assert (got["device"], got["token"]) == (DEVICE, tok)
    assert got["streamed"]["status"].startswith("closed (1000"), log
    streamed = [(p["t"], p["x"], p["y"]) for p in got["streamed"]["poses"]]
    assert len(streamed) == (len(rows) - 1) // 10, log
    assert [(p["t"], p["x"], p["y"]) for p in got["watched"]] == streamed
    assert f"watching {DEVICE}" in log
    for source in ("csv", "watch"):
        assert got[f"{source}_without_token"].startswith("closed (1008"), log
    assert log.count("error no_token") == 2, log
    # uvicorn logs the page's and the sockets' URLs: with the token redacted.
    assert tok not in (tmp_path / "ionet.log").read_text()
