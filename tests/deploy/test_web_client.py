"""clients/web/index.html in a real headless Chromium against a real `ionet serve`.

The page is driven over the Chrome DevTools Protocol: a CSV is put into its file input, it
streams at 5x real time, the attachment is overridden mid-stream, and the page must show
every pose, the server's `end` summary and a drawn track. Skipped where no Chromium is
installed (`apt-get install chromium`).
"""

from __future__ import annotations

import asyncio
import base64
import json
from pathlib import Path

import numpy as np
from browser import DevTools, chromium, needs_chromium
from ionet_stack import ROOT, imu_sources, ionet_server

pytestmark = needs_chromium
PAGE = ROOT / "clients" / "web" / "index.html"
SECONDS = 20.0
SPEED = 5


async def drive(devtools_url: str, service_ws: str, csv: Path, n_rows: int) -> dict:
    from websockets.asyncio.client import connect

    async with connect(devtools_url, max_size=None, proxy=None) as ws:
        dt = DevTools(ws)
        await dt.call("Page.enable")
        await dt.call("Page.navigate", url=PAGE.as_uri())
        await dt.wait_for("document.readyState === 'complete'", 15)
        await dt.js(
            f"document.getElementById('url').value = {json.dumps(service_ws)};"
            f"document.getElementById('device').value = 'web-test';"
            f"document.getElementById('attachment').value = 'handheld';"
            f"document.getElementById('speed').value = '{SPEED}';"
        )
        doc = await dt.call("DOM.getDocument")
        node = await dt.call("DOM.querySelector", nodeId=doc["root"]["nodeId"], selector="#file")
        await dt.call("DOM.setFileInputFiles", files=[str(csv)], nodeId=node["nodeId"])
        # Start is enabled for the phone source before any file: wait for the CSV itself.
        await dt.wait_for(f"document.getElementById('s-total').textContent === '{n_rows}'", 10)
        assert await dt.js("!document.getElementById('start').disabled")
        await dt.js("document.getElementById('start').click()")
        await dt.wait_for("Number(document.getElementById('s-poses').textContent) > 20", 20)
        await dt.js(
            "const a = document.getElementById('attachment'); a.value = 'pocket';"
            "a.dispatchEvent(new Event('change'));"
        )
        await dt.wait_for(
            "document.getElementById('s-status').textContent.startsWith('closed')",
            SECONDS / SPEED + 20,
        )
        shot = await dt.call("Page.captureScreenshot", format="png")
        return {
            "status": await dt.js("document.getElementById('s-status').textContent"),
            "poses": int(await dt.js("document.getElementById('s-poses').textContent")),
            "sent": int(await dt.js("document.getElementById('s-sent').textContent")),
            "attachment": await dt.js("document.getElementById('s-att').textContent"),
            "state": await dt.js("document.getElementById('s-state').textContent"),
            "log": await dt.js("document.getElementById('log').innerText"),
            "track": await dt.js("state.poses.map(p => [p.x, p.y, p.attachment, p.moving])"),
            "painted": await dt.js(
                "(() => { const c = document.getElementById('plot');"
                " const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;"
                " let n = 0; for (let i = 0; i < d.length; i += 4)"
                "   if (d[i] === 0xd6 && d[i + 1] === 0x27 && d[i + 2] === 0x28) n++;"
                " return n; })()"
            ),
            "png": base64.b64decode(shot["data"]),
        }


def test_page_streams_a_csv_and_draws_the_track(tmp_path: Path) -> None:
    ((_, t, imu),) = imu_sources(None, 1, SECONDS)
    csv = tmp_path / "walk.csv"
    rows = np.column_stack([t, imu])
    np.savetxt(csv, rows, delimiter=",", header="t,ax,ay,az,gx,gy,gz", comments="", fmt="%.6f")
    with ionet_server(tmp_path) as base, chromium(tmp_path) as devtools:
        result = asyncio.run(drive(devtools, "ws" + base.removeprefix("http"), csv, len(rows)))
    (tmp_path / "page.png").write_bytes(result["png"])
    strides = (len(rows) - 1) // 10
    assert result["status"].startswith("closed (1000"), result["log"]
    assert result["sent"] == len(rows)
    assert result["poses"] == strides, result["log"]
    assert f"end: {strides} poses, 0 dropped" in result["log"]
    assert "ready: session" in result["log"] and "error" not in result["log"]
    track = result["track"]
    assert track[0][2] == "handheld" and track[-1][2] == "pocket"
    assert np.isfinite(np.array([p[:2] for p in track], dtype=float)).all()
    assert all(isinstance(p[3], bool) for p in track)
    assert result["state"] == ("moving" if track[-1][3] else "still")
    assert result["painted"] > 50, "no pocket-coloured track on the canvas"
