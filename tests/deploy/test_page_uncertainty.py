"""The phone page's uncertainty, in a real headless Chromium against a real `ionet serve`:
for poses of known `cov`, the readout's sigma (the root of the larger eigenvalue), and the
1-sigma ellipse drawn on the plot's metric scale (inside and just outside each semi-axis, as
the axis labels measure it, at the eigenvectors' angle), wholly inside the plot's view; and
each fix placed drawn as a cross with its sigma circle, the view holding every circle."""

from __future__ import annotations

import asyncio
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from browser import DevTools, chromium, needs_chromium
from ionet_stack import ionet_server
from phone_feed import PHONE, open_page
from plot_reading import COLOURS_AT, PlotScale

pytestmark = needs_chromium


def cov_of(major: float, minor: float, angle_deg: float) -> list[float]:
    """[cxx, cxy, cyy] of an ellipse with these semi-axes (m), the major at angle_deg CCW."""
    c, s = math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))
    rot = np.array([[c, -s], [s, c]])
    m = rot @ np.diag([major**2, minor**2]) @ rot.T
    return [float(m[0, 0]), float(m[0, 1]), float(m[1, 1])]


# (semi-axes and angle, the readout). The first two are drawn and measured; the third's
# ellipse is larger than the default view, which must grow to hold it.
ELLIPSES = [
    ((0.6, 0.3, 0.0), "±0.6 m"),
    ((0.66, 0.3, 30.0), "±0.7 m"),
    ((12.0, 4.0, -50.0), "±12.0 m"),
]
TINT = 16  # blue minus red of a pixel under the handheld ellipse's fill (white or grid: <= 6)


async def ellipses_drawn(devtools: str, base: str) -> list[dict[str, Any]]:
    from websockets.asyncio.client import connect

    async with connect(devtools, max_size=None, proxy=None) as ws:
        dt = DevTools(ws)
        await open_page(dt, base, PHONE[0])
        await dt.js("resetTrack()")  # what Start does before the first pose
        shown = []
        for i, ((major, minor, angle), _) in enumerate(ELLIPSES):
            pose = {
                "type": "pose",
                "t": 2 + i / 10,
                "x": 0.0,
                "y": 0.0,
                "psi": math.pi / 2,
                "attachment": "handheld",
                "moving": True,
                "cov": cov_of(major, minor, angle),
                "sigma_heading": 0.1,
                "frame": "local",
            }
            await dt.js(f"state.poses = []; onMessage({json.dumps(pose)})")
            shown.append(
                await dt.js(
                    "(() => { const c = document.getElementById('plot');"
                    " const labels = drawTrack(c, state.poses, state.fixes);"
                    " const d = c.getContext('2d').getImageData(0, 0, c.width, c.height);"
                    " const tint = []; for (let i = 0; i < d.data.length; i += 4)"
                    "   tint.push(d.data[i + 2] - d.data[i]);"
                    " return {labels, tint, w: c.width, h: c.height, view: drawnView.view,"
                    "  sigma: document.getElementById('s-sigma').textContent,"
                    "  frame: document.getElementById('s-posframe').textContent}; })()"
                )
            )
        return shown


def tinted(got: dict[str, Any], angle_deg: float, along: float, across: float) -> bool:
    """Whether the pixel `along` m on the ellipse's major axis and `across` m on its minor axis
    from the pose (at the origin) is under the ellipse's fill, measured by the axis labels."""
    a = math.radians(angle_deg)
    x, y = along * math.cos(a) - across * math.sin(a), along * math.sin(a) + across * math.cos(a)
    px, py = PlotScale(got["labels"]).px(x, y)
    return got["tint"][round(py) * got["w"] + round(px)] >= TINT  # devicePixelRatio 1


def test_page_draws_the_latest_poses_sigma_ellipse(tmp_path: Path) -> None:
    with ionet_server(tmp_path) as base, chromium(tmp_path) as devtools:
        shown = asyncio.run(ellipses_drawn(devtools, base))
    assert [s["sigma"] for s in shown] == [text for _, text in ELLIPSES]
    assert all(s["frame"] == "local" for s in shown)
    for ((major, minor, angle), _), got in zip(ELLIPSES[:2], shown[:2], strict=True):
        for sign in (1, -1):
            assert tinted(got, angle, 0.85 * sign * major, 0), (angle, sign, "major")
            assert not tinted(got, angle, 1.15 * sign * major, 0), (angle, sign, "major")
            assert tinted(got, angle, 0, 0.85 * sign * minor), (angle, sign, "minor")
            assert not tinted(got, angle, 0, 1.15 * sign * minor), (angle, sign, "minor")
    # The view holds the whole of a large ellipse: sqrt(cxx) along x, sqrt(cyy) along y.
    cxx, _, cyy = cov_of(*ELLIPSES[2][0])
    view = shown[2]["view"]
    assert view["x0"] <= -math.sqrt(cxx) and view["x1"] >= math.sqrt(cxx), view
    assert view["y0"] <= -math.sqrt(cyy) and view["y1"] >= math.sqrt(cyy), view


# Two fixes: one near the origin measured, one far off that the view must grow to hold.
FIXES = [
    {"type": "fix", "t": 2.0, "x": -0.8, "y": 0.8, "sigma_m": 0.6},
    {"type": "fix", "t": 2.0, "x": 4.0, "y": -3.0, "sigma_m": 1.5},
]
RING = 90  # points around a circle


async def fixes_drawn(devtools: str, base: str) -> dict[str, Any]:
    from websockets.asyncio.client import connect

    async with connect(devtools, max_size=None, proxy=None) as ws:
        dt = DevTools(ws)
        await open_page(dt, base, PHONE[0])
        pose = {
            "type": "pose",
            "t": 2.0,
            "x": 0.0,
            "y": 0.0,
            "psi": 0.0,
            "attachment": "handheld",
            "moving": True,
            "cov": [0.01, 0.0, 0.01],
            "sigma_heading": 0.1,
            "frame": "local",
        }
        await dt.js(
            f"resetTrack(); onMessage({json.dumps(pose)}); state.fixes = {json.dumps(FIXES)}"
        )
        labels = await dt.js("drawTrack(document.getElementById('plot'), state.poses, state.fixes)")
        scale = PlotScale(labels)
        cx, cy = scale.px(FIXES[0]["x"], FIXES[0]["y"])
        radius = FIXES[0]["sigma_m"] * scale.sx
        points = {
            "arms": [(cx + dx, cy + dy) for dx in (-4, 4) for dy in (-4, 4)],
            "between": [(cx + 4, cy), (cx - 4, cy), (cx, cy + 4), (cx, cy - 4)],
            **{
                f"ring {k}": [
                    (cx + k * radius * math.cos(a), cy + k * radius * math.sin(a))
                    for a in np.linspace(0, 2 * math.pi, RING, endpoint=False)
                ]
                for k in (0.6, 1.0, 1.5)
            },
        }
        got = {}
        for name, where in points.items():
            pixels = [[round(x), round(y)] for x, y in where]
            got[name] = await dt.js(f"{COLOURS_AT}({json.dumps(pixels)})")
        return {**got, "view": await dt.js("drawnView.view")}


def orange(rgb: list[int], least: int) -> bool:
    """The fix colour (#ff7f0e) over white, red over blue by `least` at least: the more of
    the pixel the anti-aliased line covers, the more (white, the grid: 0 or under)."""
    r, _, b = rgb
    return r >= 230 and r - b >= least


def test_page_draws_each_fix_with_its_sigma_circle(tmp_path: Path) -> None:
    with ionet_server(tmp_path) as base, chromium(tmp_path) as devtools:
        got = asyncio.run(fixes_drawn(devtools, base))
    # A cross: its four arms are the fix colour, the points between them are not.
    assert all(orange(p, 150) for p in got["arms"]), got["arms"]
    assert not any(orange(p, 30) for p in got["between"]), got["between"]
    # A dashed circle (4 px on, 3 off) of sigma_m in the plot's metres, nothing inside or out.
    on = sum(orange(p, 60) for p in got["ring 1.0"])
    assert on >= 0.35 * RING, got["ring 1.0"]
    assert not any(orange(p, 30) for p in got["ring 0.6"] + got["ring 1.5"])
    view = got["view"]
    far = FIXES[1]
    assert view["x1"] >= far["x"] + far["sigma_m"] and view["y0"] <= far["y"] - far["sigma_m"]
    near = FIXES[0]
    assert view["x0"] <= near["x"] - near["sigma_m"] and view["y1"] >= near["y"] + near["sigma_m"]
