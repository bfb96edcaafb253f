"""What the phone page reads out, in a real headless Chromium against a real `ionet serve`:
the heading in [0, 360) from the service's unwrapped psi, and the pose rate over the wall
time that actually passed when a watcher gets a session's earlier poses in one burst."""

from __future__ import annotations

import asyncio
import json
import math
import time
from pathlib import Path

import httpx
from browser import DevTools, chromium, needs_chromium
from ionet_stack import ionet_server
from phone_feed import PHONE, open_page, recording, sensor_logger_pushes

pytestmark = needs_chromium
RATE = "document.getElementById('s-rate').textContent"
NOTHING_YET = "\u2013"  # what the page shows where it has no number (an en dash)
# Unwrapped headings in degrees (turns add up) and what the page must show for each.
HEADINGS = {654: "294", -30: "330", 359.6: "0", -0.2: "0", 720: "0", -359.6: "0", 90.4: "90"}


async def headings_shown(devtools: str, base: str) -> list[str]:
    from websockets.asyncio.client import connect

    async with connect(devtools, max_size=None, proxy=None) as ws:
        dt = DevTools(ws)
        await open_page(dt, base, PHONE[0])
        await dt.js("resetTrack()")  # what Start does before the first pose
        shown = []
        for i, deg in enumerate(HEADINGS):
            pose = {
                "type": "pose",
                "t": 2 + i / 10,
                "x": 0,
                "y": 0,
                "psi": math.radians(deg),
                "attachment": "handheld",
                "moving": True,
            }
            await dt.js(f"onMessage({json.dumps(pose)})")
            shown.append(await dt.js("document.getElementById('s-psi').textContent"))
        return shown


def test_page_shows_the_heading_wrapped_to_0_360(tmp_path: Path) -> None:
    with ionet_server(tmp_path) as base, chromium(tmp_path) as devtools:
        shown = asyncio.run(headings_shown(devtools, base))
    assert shown == list(HEADINGS.values())


async def watch_backlog(devtools: str, base: str, backlog: int) -> dict:
    from websockets.asyncio.client import connect

    async with connect(devtools, max_size=None, proxy=None) as ws:
        dt = DevTools(ws)
        await open_page(dt, base, PHONE[0])
        await dt.js(
            "const s = document.getElementById('source'); s.value = 'watch';"
            "s.dispatchEvent(new Event('change'));"
            "document.getElementById('device').value = 'logger-2';"
            "document.getElementById('start').click()"
        )
        await dt.wait_for(f"state.poses.length === {backlog}", 30, "state.poses.length")
        # The burst came within milliseconds; the rate waits for a second of wall time.
        await dt.wait_for(f"{RATE} !== '{NOTHING_YET}'", 30, RATE)
        first = float(await dt.js(RATE))
        # No pose comes after the burst: once it is out of the window, the rate reads 0.
        await dt.wait_for(f"{RATE} === '0.0'", 30, RATE)
        await dt.js("document.getElementById('stop').click()")
        await dt.wait_for("!state.running", 10)
        return {"first": first, "poses": await dt.js("state.poses.length")}


def test_watching_a_backlog_shows_poses_over_the_wall_time_elapsed(tmp_path: Path) -> None:
    rows = recording()[:600]
    backlog = (len(rows) - 1) // 10
    with ionet_server(tmp_path) as base, chromium(tmp_path) as devtools:
        with httpx.Client(base_url=base, trust_env=False, timeout=30) as http:
            for push in sensor_logger_pushes(rows, "logger-2"):
                assert http.post("/v1/ingest/sensor-logger", json=push).status_code == 200
            # The ingest answers at once and tracks after: wait for the last pose to be logged.
            deadline = time.monotonic() + 30
            while len(http.get("/v1/devices/logger-2/poses").json()["poses"]) < backlog:
                assert time.monotonic() < deadline, "the pushed poses were not logged"
                time.sleep(0.1)
        got = asyncio.run(watch_backlog(devtools, base, backlog))
    # Over at least a second, never the old poses / 1 ms (59000/s).
    assert 0 < got["first"] <= got["poses"] == backlog, got
