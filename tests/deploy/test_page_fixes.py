"""A fix tapped on the phone page's plot, in a real headless Chromium against a real
`ionet serve`: half of a real walk is streamed as DeviceMotion events, the plot is tapped
(a touch at 360 px, a click at 1280 px) at a point whose metres the axis labels give, the rest
of the walk follows. The fix the page sends must carry those metres, the latest pose's time
and the radius typed; the server must put the poses after it in the world frame, at the fix,
and they must be the poses REST gives for the same samples and that fix. The page must say
the frame changed, draw the fix and the ellipse, and log the end's fix counters. Screenshots
phone-fix-360.png and phone-fix-1280.png (docs/figures/ with IONET_SCREENSHOTS=1).
"""

from __future__ import annotations

import asyncio
import base64
import json
import math
import os
import shutil
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
from browser import DevTools, chromium, needs_chromium
from ionet_stack import ROOT, ionet_server
from phone_feed import FEED, PERIOD_MS, open_page, recording, start_and_feed, w3c_events
from plot_reading import COLOURS_AT, FIX_RGB, PlotScale, ticks_by_axis

pytestmark = needs_chromium
FIGURES = ROOT / "docs" / "figures"
SIGMA = 2.5  # the fix radius typed into the page (its default is 3)
ALL_SENT = "state.sent + state.motion.skipped === state.motion.events"
PROGRESS = (
    "JSON.stringify({fed: window.fed, sent: state.sent, poses: state.poses.length,"
    " log: document.getElementById('log').innerText})"
)
CANVAS = (
    "(() => { const c = document.getElementById('plot'), r = c.getBoundingClientRect();"
    " return {labels: drawTrack(c, state.poses, state.fixes), w: c.width,"
    " left: r.left + c.clientLeft, top: r.top + c.clientTop}; })()"
)


def rest(base: str, sent_t: list[float], rows: np.ndarray, fixes: list[dict]) -> dict[str, Any]:
    """POST /v1/trajectory of the samples the page sent (binary frames: float32 values)."""
    values = rows[: len(sent_t), 1:].astype(np.float32).astype(np.float64)
    samples = np.column_stack([sent_t, values]).tolist()
    r = httpx.post(
        base + "/v1/trajectory",
        json={"samples": samples, "fixes": fixes},
        timeout=60,
        trust_env=False,
    )
    assert r.status_code == 200, r.text
    return r.json()


async def tap(dt: DevTools, x: float, y: float, touch: bool) -> None:
    """A tap on a phone's touch screen, or a laptop's mouse click, at viewport (x, y)."""
    if touch:
        await dt.call("Emulation.setTouchEmulationEnabled", enabled=True, maxTouchPoints=1)
        await dt.call("Input.dispatchTouchEvent", type="touchStart", touchPoints=[{"x": x, "y": y}])
        await dt.call("Input.dispatchTouchEvent", type="touchEnd", touchPoints=[])
        return
    for kind in ("mousePressed", "mouseReleased"):
        await dt.call("Input.dispatchMouseEvent", type=kind, x=x, y=y, button="left", clickCount=1)


async def walk_with_a_fix(
    devtools: str, base: str, rows: np.ndarray, events: list[list[float]], width: int
) -> dict[str, Any]:
    from websockets.asyncio.client import connect

    half = len(events) // 2
    async with connect(devtools, max_size=None, proxy=None) as ws:
        dt = DevTools(ws)
        await open_page(dt, base, width)
        default = await dt.js("document.getElementById('fix-sigma').value")
        await dt.js(
            FEED + f"document.getElementById('device').value = 'fix-{width}';"
            f"document.getElementById('fix-sigma').value = '{SIGMA}';"
        )
        await dt.js(start_and_feed(events[:half]))
        await dt.wait_for(f"window.fed === {half} && {ALL_SENT}", 120, PROGRESS)
        # The feed pauses: once the page has every pose of what it sent, the plot stays still.
        before = len(rest(base, await dt.js("state.sentT"), rows, [])["poses"])
        await dt.wait_for(f"state.poses.length === {before}", 60, PROGRESS)
        await dt.js("window.scrollTo(0, 0)")
        canvas = await dt.js(CANVAS)
        (vx, _), (vy, _) = ticks_by_axis(canvas["labels"])
        scale = PlotScale(canvas["labels"])
        # A point inside the axes, up and to the right of the track (between the last two
        # ticks of each axis), on whole viewport pixels as a screen gives them.
        tx, ty = scale.px(float(vx[-2] + vx[-1]) / 2, float(vy[-2] + vy[-1]) / 2)
        at = round(canvas["left"] + tx), round(canvas["top"] + ty)
        await tap(dt, *at, touch=width < 800)
        await dt.wait_for("state.fixes.length === 1", 10, PROGRESS)
        # The pixel holding the fix's centre as the fix is placed, where the plot's labels
        # say: its cross's two strokes (2 px wide, drawn over the track) cover that pixel
        # whole. (Later the pose, its heading unknown, holds at the fix: its arrow covers it.)
        placed = await dt.js(CANVAS)
        fix = await dt.js("state.fixes[0]")
        cx, cy = PlotScale(placed["labels"]).px(fix["x"], fix["y"])
        centre = await dt.js(f"{COLOURS_AT}([[{math.floor(cx)}, {math.floor(cy)}]])[0]")
        await dt.js(f"window.fed = 0; window.feed({json.dumps(events[half:])}, {PERIOD_MS})")
        await dt.wait_for(f"window.fed === {len(events) - half} && {ALL_SENT}", 120, PROGRESS)
        await dt.js("document.getElementById('stop').click()")
        await dt.wait_for(
            "document.getElementById('s-status').textContent.startsWith('closed')", 60, PROGRESS
        )
        await dt.js("window.scrollTo(0, 0)")
        shot = await dt.call("Page.captureScreenshot", format="png")
        return {
            "default": default,
            "tapped": scale.metres(at[0] - canvas["left"], at[1] - canvas["top"]),
            "poses_before": before,
            "fix": fix,
            "poses": await dt.js("state.poses"),
            "sent_t": await dt.js("state.sentT"),
            "sigma": await dt.js("document.getElementById('s-sigma').textContent"),
            "frame": await dt.js("document.getElementById('s-posframe').textContent"),
            "log": await dt.js("document.getElementById('log').innerText"),
            "centre": centre,
            "png": base64.b64decode(shot["data"]),
        }


@pytest.mark.parametrize("width", [360, 1280], ids=["touch-360px", "click-1280px"])
def test_a_tap_on_the_plot_is_a_fix_the_server_applies(tmp_path: Path, width: int) -> None:
    rows = recording()
    with ionet_server(tmp_path) as base, chromium(tmp_path) as devtools:
        got = asyncio.run(walk_with_a_fix(devtools, base, rows, w3c_events(rows, False), width))
        name = f"phone-fix-{width}.png"
        (tmp_path / name).write_bytes(got["png"])
        if os.environ.get("IONET_SCREENSHOTS") == "1":
            shutil.copy(tmp_path / name, FIGURES / name)
        fix, poses, k = got["fix"], got["poses"], got["poses_before"]
        assert len(got["sent_t"]) == len(rows), got["log"]
        # The message: the tapped metres, the latest pose's time, the radius typed.
        assert got["default"] == "3"
        assert fix["type"] == "fix" and fix["sigma_m"] == SIGMA
        assert fix["t"] == poses[k - 1]["t"], (fix, poses[k - 1])
        np.testing.assert_allclose([fix["x"], fix["y"]], got["tapped"], rtol=0, atol=1e-6)
        # The server: local poses before it, world poses from the next one on. The fix came
        # after its stride (protocol.md, Fixes: a late fix): the filter re-ran that stride with
        # it, so the first world pose is one stride on from the fix.
        assert [p["frame"] for p in poses] == ["local"] * k + ["world"] * (len(poses) - k)
        assert len(poses) > k + 20
        first = poses[k]
        assert math.dist([first["x"], first["y"]], [fix["x"], fix["y"]]) < 0.5
        # REST, given the same samples and the fix at its own time: the same poses from the
        # fix's arrival on, and its pose at the fix.
        want = rest(base, got["sent_t"], rows, [{n: fix[n] for n in ("t", "x", "y", "sigma_m")}])
    assert want["fixes_used"] == 1 and want["fixes_rejected"] == 0
    assert len(want["poses"]) == len(poses)
    at = want["poses"][k - 1]
    np.testing.assert_allclose([at["x"], at["y"]], [fix["x"], fix["y"]], atol=1e-9)
    np.testing.assert_allclose(at["cov"], [SIGMA**2, 0, SIGMA**2], atol=1e-9)
    numbers = ("t", "x", "y", "psi", "sigma_heading")
    p = np.array([[q[n] for n in numbers] + q["cov"] for q in poses[k:]])
    w = np.array([[q[n] for n in numbers] + q["cov"] for q in want["poses"][k:]])
    np.testing.assert_allclose(p, w, rtol=0, atol=1e-5)
    assert [q["frame"] for q in want["poses"][k:]] == [q["frame"] for q in poses[k:]]
    # The page: the end's counters, the readouts, the log of the change.
    assert "fixes 1 used, 0 rejected" in got["log"], got["log"]
    last = poses[-1]
    major = math.sqrt(
        max(
            np.linalg.eigvalsh([[last["cov"][0], last["cov"][1]], [last["cov"][1], last["cov"][2]]])
        )
    )
    assert got["sigma"] == f"±{major:.1f} m"
    assert got["frame"] == f"world since {first['t']:.1f} s"
    assert f"poses now in the world frame from t {first['t']:.2f} s" in got["log"], got["log"]
    # The fix drawn where it is (test_page_uncertainty.py checks the cross's shape).
    assert np.abs(np.array(got["centre"]) - FIX_RGB).max() <= 2, got["centre"]
