"""The phone page, served by `ionet serve` at `/`, in a real headless Chromium.

Synthetic `DeviceMotionEvent`s built from a real recording (W3C fields: m/s^2 with gravity,
rotation rates in deg/s; once in the W3C sign convention, once inverted as iOS reports it)
are dispatched into the page from its Start tap on; the page must check the sign from
gravity, stream them, and show the poses REST gives for the same samples, with its guide,
the heading in [0, 360), labelled axes that fit, and the track as CSV and GeoJSON downloads.
Chromium's own virtual sensors then show which axis each rotationRate field is. Screenshots
at 360 x 740 and 1280 x 820 are written to the test's folder (and to docs/figures/ with
IONET_SCREENSHOTS=1).
"""

from __future__ import annotations

import asyncio
import base64
import io
import json
import math
import os
import shutil
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest
from browser import DevTools, chromium, needs_chromium
from ionet_stack import ROOT, ionet_server
from phone_feed import FEED, open_page, recording, sensor_logger_pushes, start_and_feed, w3c_events
from plot_reading import TITLES, ticks_by_axis

from ionet.pose_csv import COLUMNS, write_poses

pytestmark = needs_chromium
FIGURES = ROOT / "docs" / "figures"
VISIBLE_GUIDE = (
    "[...document.querySelectorAll('[data-guide]')].filter((e) => !e.hidden)"
    ".map((e) => [e.innerText, e.getBoundingClientRect().bottom])"
)


async def walk(
    devtools: str, base: str, events: list[list[float]], width: int, downloads: Path
) -> dict[str, Any]:
    from websockets.asyncio.client import connect

    async with connect(devtools, max_size=None, proxy=None) as ws:
        dt = DevTools(ws)
        await open_page(dt, base, width)
        await dt.js(FEED + f"document.getElementById('device').value = 'phone-{width}';")
        assert await dt.js("document.getElementById('source').value") == "phone"
        guide = await dt.js(VISIBLE_GUIDE)
        await dt.js(start_and_feed(events))
        await dt.wait_for(
            f"window.fed === {len(events)}"
            " && state.sent + state.motion.skipped === state.motion.events",
            120,
            "JSON.stringify({fed: window.fed, sent: state.sent, events: state.motion.events,"
            " skipped: state.motion.skipped, pending: state.motion.pending.length,"
            " queued: state.link.queue.length, log: document.getElementById('log').innerText})",
        )
        await dt.wait_for("state.poses.length > 0", 20)
        await dt.js("document.getElementById('stop').click()")
        await dt.wait_for(
            "document.getElementById('s-status').textContent.startsWith('closed')", 60
        )
        await dt.wait_for("!document.getElementById('dl-geojson').disabled", 10)
        csv = await dt.download("dl-csv", downloads, f"ionet-phone-{width}-*.csv", 30)
        geojson = await dt.download("dl-geojson", downloads, f"ionet-phone-{width}-*.geojson", 30)
        await dt.js("window.scrollTo(0, 0)")
        shot = await dt.call("Page.captureScreenshot", format="png")
        return {
            "asked": await dt.js("window.asked === true"),
            "guide": guide,
            "status": await dt.js("document.getElementById('s-status').textContent"),
            "frame": await dt.js("document.getElementById('s-frame').textContent"),
            "heading": await dt.js("document.getElementById('s-psi').textContent"),
            "sent_t": await dt.js("state.sentT"),
            "skipped": await dt.js("state.motion ? state.motion.skipped : -1"),
            "poses": await dt.js("state.poses"),
            "log": await dt.js("document.getElementById('log').innerText"),
            "overflow": await dt.js("document.documentElement.scrollWidth - innerWidth"),
            "plot": await dt.js(
                "(() => { const c = document.getElementById('plot'), r = c.getBoundingClientRect();"
                " return {w: c.clientWidth, h: c.clientHeight, bottom: r.bottom,"
                " screen: innerHeight, labels: drawTrack(c, state.poses)}; })()"
            ),
            "painted": await dt.js(
                "(() => { const c = document.getElementById('plot');"
                " const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;"
                " let n = 0; for (let i = 0; i < d.length; i += 4)"
                "   if (d[i] === 0x1f && d[i + 1] === 0x77 && d[i + 2] === 0xb4) n++;"
                " return n; })()"
            ),
            "csv": csv.read_text(),
            "geojson": json.loads(geojson.read_text()),
            "png": base64.b64decode(shot["data"]),
        }


def assert_axes(plot: dict[str, Any]) -> None:
    """Both axes labelled, every label whole inside the canvas, none overlapping, and the
    numbers where they belong: linear in position, the same metres a pixel on both axes."""
    labels, w, h = plot["labels"], plot["w"], plot["h"]
    assert sorted(b["text"] for b in labels if b["text"] in TITLES) == list(TITLES), labels
    for b in labels:
        assert 0 <= b["x0"] < b["x1"] <= w and 0 <= b["y0"] < b["y1"] <= h, (b, w, h)
    for i, a in enumerate(labels):
        for b in labels[i + 1 :]:
            apart_x = a["x1"] <= b["x0"] or b["x1"] <= a["x0"]
            assert apart_x or a["y1"] <= b["y0"] or b["y1"] <= a["y0"], (a, b)
    slopes = []
    for value, centre in ticks_by_axis(labels):
        assert len(value) >= 3, labels
        slope, offset = np.polyfit(value, centre, 1)
        assert np.abs(slope * value + offset - centre).max() < 0.5, (value, centre)
        slopes.append(slope)
    assert slopes[0] > 0 > slopes[1] and math.isclose(slopes[0], -slopes[1], rel_tol=1e-6)


async def server_csv(poses: list[dict[str, Any]]) -> str:
    """What `ionet replay` would write for the same pose messages (service/ionet/pose_csv.py)."""

    async def messages() -> AsyncIterator[dict[str, Any]]:
        for p in poses:
            yield p

    out = io.StringIO()
    await write_poses(messages(), out, "page")
    return COLUMNS + "\n" + out.getvalue()


def parsed(csv: str) -> list[list[Any]]:
    header, *rows = (line.split(",") for line in csv.splitlines())
    return [
        header,
        *([*map(float, r[:4]), r[4], int(r[5]), *map(float, r[6:10]), int(r[10])] for r in rows),
    ]


@pytest.mark.parametrize(
    ("inverted", "width"), [(False, 360), (True, 1280)], ids=["w3c-360px", "inverted-1280px"]
)
def test_phone_page_streams_motion_events_as_rest(
    tmp_path: Path, inverted: bool, width: int
) -> None:
    rows = recording()
    (tmp_path / "downloads").mkdir()
    with ionet_server(tmp_path) as base, chromium(tmp_path) as devtools:
        got = asyncio.run(
            walk(devtools, base, w3c_events(rows, inverted), width, tmp_path / "downloads")
        )
        sent_t = np.array(got["sent_t"])
        # Headless Chromium, having no sensors, also fires one event with null values: skipped.
        assert len(sent_t) == len(rows) and got["skipped"] <= 1, got["log"]
        # The page sends float32 values (binary frames): REST gets the same samples.
        values = rows[:, 1:].astype(np.float32).astype(np.float64)
        samples = np.column_stack([sent_t, values])
        r = httpx.post(
            base + "/v1/trajectory", json={"samples": samples.tolist()}, timeout=60, trust_env=False
        )
        assert r.status_code == 200, r.text
        want = r.json()["poses"]
    name = f"phone-{width}.png"
    (tmp_path / name).write_bytes(got["png"])
    if os.environ.get("IONET_SCREENSHOTS") == "1":
        shutil.copy(tmp_path / name, FIGURES / name)
    assert got["asked"], "DeviceMotionEvent.requestPermission was not asked in the tap"
    assert got["frame"] == (
        "readings upside down (iPhone style), flipped" if inverted else "readings the right way up"
    )
    assert got["status"].startswith("closed (1000"), got["log"]
    assert "error" not in got["log"].replace("WebSocket error", "!"), got["log"]
    poses = got["poses"]
    assert len(poses) == len(want) > 100
    p = np.array([[q["t"], q["x"], q["y"], q["psi"]] for q in poses])
    w = np.array([[q["t"], q["x"], q["y"], q["psi"]] for q in want])
    worst = float(np.abs(p - w).max())
    print(
        f"page vs REST ({'inverted' if inverted else 'w3c'}, {width} px): "
        f"{len(p)} poses, max |difference| {worst:.3g}"
    )
    np.testing.assert_allclose(p, w, rtol=0, atol=1e-5)
    assert [q["attachment"] for q in poses] == [q["attachment"] for q in want]
    assert got["overflow"] <= 0, f"the page is wider than {width} px"
    assert got["painted"] > 50, "no handheld-coloured track on the canvas"
    # The guide, on the first screen before Start.
    ((guide, guide_bottom),) = got["guide"]
    assert all(word in guide for word in ("upright", "Start", "walk")), guide
    assert guide_bottom <= got["plot"]["screen"]
    # The heading in [0, 360), from the last pose's unwrapped psi.
    assert got["heading"] == str(math.floor(math.degrees(poses[-1]["psi"]) + 0.5) % 360)
    # Labelled axes, and the whole plot (x labels included) on the first screen.
    assert_axes(got["plot"])
    assert got["plot"]["bottom"] <= got["plot"]["screen"], got["plot"]
    # The downloads: the server's pose CSV columns and values, and the track as GeoJSON.
    assert parsed(got["csv"]) == parsed(asyncio.run(server_csv(poses)))
    (feature,) = got["geojson"]["features"]
    assert got["geojson"]["type"] == "FeatureCollection" and feature["type"] == "Feature"
    assert feature["geometry"] == {
        "type": "LineString",
        "coordinates": [[q["x"], q["y"]] for q in poses],
    }
    props = feature["properties"]
    assert props["device_id"] == f"phone-{width}" and props["t"] == [q["t"] for q in poses]
    assert "local metric" in props["frame"] and "not longitude/latitude" in props["frame"]


async def engine_rows(devtools: str, base: str) -> list[list[float]]:
    """Rows the page sent while Chromium's virtual sensors held fixed readings."""
    from websockets.asyncio.client import connect

    async with connect(devtools, max_size=None, proxy=None) as ws:
        dt = DevTools(ws)
        await open_page(dt, base, 360)
        readings = {
            "accelerometer": (0.5, 4.0, 9.0),
            "linear-acceleration": (0.0, 0.0, 0.0),
            "gravity": (0.5, 4.0, 9.0),
            "gyroscope": (0.1, 0.2, 0.3),
        }
        for kind, (x, y, z) in readings.items():
            await dt.call("Emulation.setSensorOverrideEnabled", enabled=True, type=kind)
            await dt.call(
                "Emulation.setSensorOverrideReadings",
                type=kind,
                reading={"xyz": {"x": x, "y": y, "z": z}},
            )
        await dt.js(
            "state.rows = []; const push = Link.prototype.push;"
            "Link.prototype.push = function (rows) { state.rows.push(...rows);"
            " push.call(this, rows); };"
            "document.getElementById('start').click()"
        )
        await dt.wait_for("state.rows.length >= 20", 30)
        rows = await dt.js("state.rows")
        await dt.js("document.getElementById('stop').click()")
        return list(rows)


def test_chromium_rotation_rate_alpha_is_about_x(tmp_path: Path) -> None:
    """The engine's own mapping (docs/phone.md): gyroscope x, y, z -> alpha, beta, gamma."""
    with ionet_server(tmp_path) as base, chromium(tmp_path) as devtools:
        rows = np.array(asyncio.run(engine_rows(devtools, base)))
    # The spec limits precision to 0.1 deg/s and 0.1 m/s^2.
    np.testing.assert_allclose(rows[:, 1:4], [[0.5, 4.0, 9.0]] * len(rows), atol=0.051)
    np.testing.assert_allclose(rows[:, 4:7], [[0.1, 0.2, 0.3]] * len(rows), atol=0.1 * np.pi / 180)


async def checkpoint_saved(base: str, timeout_s: float = 30.0) -> None:
    """Wait until the service has saved a stream's checkpoint (its metrics say so)."""
    saved = 'ionet_checkpoints_total{result="saved"} '
    deadline = asyncio.get_running_loop().time() + timeout_s
    async with httpx.AsyncClient(base_url=base, trust_env=False, timeout=10) as http:
        while True:
            lines = (await http.get("/metrics")).text.splitlines()
            if any(line.startswith(saved) and float(line.split()[-1]) >= 1 for line in lines):
                return
            assert asyncio.get_running_loop().time() < deadline, "no checkpoint saved"
            await asyncio.sleep(0.1)


async def dropped_walk(devtools: str, base: str, events: list[list[float]]) -> dict[str, Any]:
    from websockets.asyncio.client import connect

    async with connect(devtools, max_size=None, proxy=None) as ws:
        dt = DevTools(ws)
        await open_page(dt, base, 360)
        await dt.js(FEED + "document.getElementById('device').value = 'phone-drop';")
        await dt.js(start_and_feed(events))
        await dt.wait_for("state.poses.length >= 10", 30)
        await checkpoint_saved(base)  # so that the reconnect has a checkpoint to resume from
        before = await dt.js("state.poses.length")
        await dt.js("state.link.ws.close(4000, 'network lost')")  # as a dropped connection
        await dt.wait_for(
            f"window.fed === {len(events)} && state.link.reconnects === 1 && state.link.ready"
            " && state.sent + state.motion.skipped === state.motion.events",
            60,
            "JSON.stringify({fed: window.fed, sent: state.sent, status:"
            " document.getElementById('s-status').textContent})",
        )
        await dt.js("document.getElementById('stop').click()")
        await dt.wait_for(
            "document.getElementById('s-status').textContent.startsWith('closed')", 60
        )
        return {
            "before": before,
            "poses": await dt.js("state.poses"),
            "status": await dt.js("document.getElementById('s-status').textContent"),
            "log": await dt.js("document.getElementById('log').innerText"),
        }


def test_phone_page_reconnects_and_carries_on(tmp_path: Path) -> None:
    events = w3c_events(recording()[:600], inverted=False)
    with ionet_server(tmp_path) as base, chromium(tmp_path) as devtools:
        got = asyncio.run(dropped_walk(devtools, base, events))
    assert "connection closed: 4000" in got["log"], got["log"]
    assert got["log"].count("ready: session") == 2, got["log"]
    # The second connection resumed the session from its checkpoint (the rows after it sent
    # again), so the track is the one an unbroken stream gives: continuous, no pose twice.
    assert got["log"].count(" resumed after t = ") == 1, got["log"]
    assert got["status"].startswith("closed (1000"), got["log"]
    times = np.array([p["t"] for p in got["poses"]])
    assert (np.diff(times) > 0).all()
    xy = np.array([[p["x"], p["y"]] for p in got["poses"]])
    assert len(xy) > got["before"] + 10
    assert float(np.linalg.norm(np.diff(xy, axis=0), axis=1).max()) < 0.5


async def watch_pushed(devtools: str, base: str, rows: np.ndarray) -> tuple[list, list, list]:
    from websockets.asyncio.client import connect

    async with connect(devtools, max_size=None, proxy=None) as ws:
        dt = DevTools(ws)
        await open_page(dt, base, 360)
        await dt.js(
            "const s = document.getElementById('source'); s.value = 'watch';"
            "s.dispatchEvent(new Event('change'));"
            "document.getElementById('device').value = 'logger-1';"
        )
        guide = await dt.js(VISIBLE_GUIDE)
        await dt.js("document.getElementById('start').click()")
        await dt.wait_for(
            "document.getElementById('s-status').textContent === 'watching logger-1'", 15
        )
        async with httpx.AsyncClient(base_url=base, trust_env=False, timeout=30) as http:
            for push in sensor_logger_pushes(rows, "logger-1"):
                assert (await http.post("/v1/ingest/sensor-logger", json=push)).status_code == 200
            expected = (len(rows) - 1) // 10
            await dt.wait_for(f"state.poses.length >= {expected}", 30, "state.poses.length")
            logged = (await http.get("/v1/devices/logger-1/poses")).json()["poses"]
        return list(await dt.js("state.poses")), logged, guide


def test_phone_page_watches_a_device_fed_by_sensor_logger(tmp_path: Path) -> None:
    rows = recording()[:600]
    with ionet_server(tmp_path) as base, chromium(tmp_path) as devtools:
        watched, logged, guide = asyncio.run(watch_pushed(devtools, base, rows))
    ((text, _),) = guide
    assert "device id" in text and "Watch" in text, text
    assert len(watched) == len(logged) == (len(rows) - 1) // 10
    assert watched == [{"type": "pose", **p} for p in logged]
