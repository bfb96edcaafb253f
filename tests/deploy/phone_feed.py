"""What the phone page's tests feed it: a real walk as `DeviceMotionEvent`s, Sensor Logger
pushes, and the page itself opened at a phone's or a laptop's width."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np
from browser import DevTools
from ionet_stack import ROOT

SECONDS = 12.0
PERIOD_MS = 10  # one event every ~10 ms (timers are irregular: the resampler handles it)
DATA = Path(os.environ.get("IONET_DATA", ROOT.parent / "shared" / "datasets"))
PHONE = (360, 740)  # the viewport of issue 24's phone
LAPTOP = (1280, 820)


def recording() -> np.ndarray:
    """Rows [t, ax..gz] of a real OxIOD walk (a synthetic one without ../shared)."""
    n = round(SECONDS * 100)
    path = DATA / "oxiod/handheld/data1/syn/imu4.csv"
    if path.is_file():
        from ionet.core.readers import load_recording

        rec = load_recording(path)
        return np.column_stack([rec.t, rec.imu])[:n]
    from ionet.core.synthetic import synthesize

    rec = synthesize("handheld", SECONDS + 1, seed=7)
    return np.column_stack([rec.t, rec.imu])[:n]


def w3c_events(rows: np.ndarray, inverted: bool) -> list[list[float]]:
    """[x, y, z, alpha, beta, gamma] per event: accelerationIncludingGravity and rotationRate."""
    acc = -rows[:, 1:4] if inverted else rows[:, 1:4]
    return np.column_stack([acc, np.degrees(rows[:, 4:7])]).tolist()


# window.feed(events, period) dispatches them; started in the same task as the Start tap, so
# the first event comes long before the page's 1 s sensor check, however loaded the box.
FEED = """
window.fed = 0;
DeviceMotionEvent.requestPermission = async () => { window.asked = true; return "granted"; };
window.feed = (events, period) => {
  const id = setInterval(() => {
    if (window.fed >= events.length) { clearInterval(id); return; }
    const e = events[window.fed++];
    window.dispatchEvent(new DeviceMotionEvent("devicemotion", {
      accelerationIncludingGravity: { x: e[0], y: e[1], z: e[2] },
      rotationRate: { alpha: e[3], beta: e[4], gamma: e[5] }, interval: period }));
  }, period);
};
"""


def start_and_feed(events: list[list[float]]) -> str:
    """JavaScript: tap Start, and feed `events` from the same task on (see FEED)."""
    start = "document.getElementById('start').click();"
    return start + f"window.feed({json.dumps(events)}, {PERIOD_MS})"


async def open_page(dt: DevTools, base: str, width: int) -> None:
    await dt.call("Page.enable")
    await dt.call(
        "Emulation.setDeviceMetricsOverride",
        width=width,
        height=PHONE[1] if width < 800 else LAPTOP[1],
        deviceScaleFactor=1,
        mobile=width < 800,
    )
    await dt.call("Page.navigate", url=base + "/")
    await dt.wait_for("document.readyState === 'complete' && typeof state === 'object'", 15)


def sensor_logger_pushes(rows: np.ndarray, device: str) -> list[dict[str, Any]]:
    """1 s Sensor Logger pushes (Android convention, total acceleration) of `rows`."""
    ns = 1_765_800_000_000_000_000 + np.round((rows[:, 0] - rows[0, 0]) * 1e9).astype(np.int64)
    out = []
    for i, lo in enumerate(range(0, len(rows), 100)):
        payload = [
            {"name": name, "time": int(t), "values": dict(zip("xyz", v, strict=True))}
            for name, cols in (("totalacceleration", slice(1, 4)), ("gyroscope", slice(4, 7)))
            for t, v in zip(ns[lo : lo + 100], rows[lo : lo + 100, cols].tolist(), strict=True)
        ]
        out.append({"messageId": i, "sessionId": "s1", "deviceId": device, "payload": payload})
    return out
