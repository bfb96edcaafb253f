"""The phone page's sensor check, in a real headless Chromium against a real `ionet serve`.

A laptop has no motion sensors: Chromium then fires one `devicemotion` event with every
value null (or none at all while DevTools overrides the sensors without readings). Within
1 s of Start the page must say so, count no sample, end the stream and offer the replay.
"""

from __future__ import annotations

import asyncio
from pathlib import Path
from typing import Any

import pytest
from browser import DevTools, chromium, needs_chromium
from ionet_stack import ionet_server
from phone_feed import PHONE, open_page

pytestmark = needs_chromium
SENSORS = ("accelerometer", "linear-acceleration", "gravity", "gyroscope")
LOG = "document.getElementById('log').innerText"
SHOWN = "(id) => !document.getElementById(id).hidden"


async def start_without_sensors(devtools: str, base: str, no_events: bool) -> dict[str, Any]:
    from websockets.asyncio.client import connect

    async with connect(devtools, max_size=None, proxy=None) as ws:
        dt = DevTools(ws)
        await open_page(dt, base, PHONE[0])
        if no_events:  # sensors overridden and never given a reading: no event at all
            for kind in SENSORS:
                await dt.call("Emulation.setSensorOverrideEnabled", enabled=True, type=kind)
        await dt.js(
            "document.getElementById('device').value = 'laptop';"
            "document.getElementById('start').click()"
        )
        await dt.wait_for(f"({SHOWN})('sensor-warning')", 30, LOG)
        await dt.wait_for(
            "document.getElementById('s-status').textContent.startsWith('closed')", 30, LOG
        )
        out = {
            "warning": await dt.js("document.getElementById('sensor-warning').innerText"),
            "frame": await dt.js("document.getElementById('s-frame').textContent"),
            "sent": await dt.js("document.getElementById('s-sent').textContent"),
            "events": await dt.js("state.motion.events"),
            "samples": await dt.js("state.motion.samples"),
            "running": await dt.js("state.running"),
            "log": await dt.js(LOG),
        }
        await dt.js("document.getElementById('use-replay').click()")
        out["after_offer"] = await dt.js(
            f"(() => {{ const shown = {SHOWN}; return {{"
            " source: document.getElementById('source').value,"
            " csv: shown('csv-box'), warning: shown('sensor-warning'),"
            " guides: [...document.querySelectorAll('[data-guide]')]"
            "   .filter((e) => !e.hidden).map((e) => e.dataset.guide) }; })()"
        )
        return out


@pytest.mark.parametrize("no_events", [False, True], ids=["one-null-event", "no-events"])
def test_page_without_motion_sensors_says_so_and_offers_the_replay(
    tmp_path: Path, no_events: bool
) -> None:
    with ionet_server(tmp_path) as base, chromium(tmp_path) as devtools:
        got = asyncio.run(start_without_sensors(devtools, base, no_events))
    if no_events:
        assert got["events"] == 0
        assert "No motion events in 1 s" in got["warning"], got
    else:
        # Chromium's null event is an event, not a sample.
        assert got["events"] >= 1
        assert f"{got['events']} motion event" in got["warning"], got
        assert "none with readings" in got["warning"], got
    assert got["samples"] == 0 and got["sent"] == "0", got
    assert "replay a CSV file instead" in got["warning"], got
    assert got["frame"] == "no readings" and not got["running"], got
    assert "no motion sensors" in got["log"], got["log"]
    assert got["after_offer"] == {"source": "csv", "csv": True, "warning": False, "guides": ["csv"]}
