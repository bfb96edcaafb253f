"""The phone page's plot as a test reads it: the tick labels `drawTrack` returns (each
{text, x0, y0, x1, y1} in CSS px) give each axis's metres-to-pixels line, so a test can say
where a point in metres is drawn, or which metres a pixel is, without the page's code; and
the canvas's colours at given pixels."""

from __future__ import annotations

from typing import Any

import numpy as np

TITLES = ("x (m)", "y (m)")
FIX_RGB = (0xFF, 0x7F, 0x0E)  # track.js's FIX_COLOR
# JavaScript: a function of [[x, y], ...] (CSS px, devicePixelRatio 1) giving each [r, g, b].
COLOURS_AT = (
    "((points) => { const g = document.getElementById('plot').getContext('2d');"
    " return points.map(([x, y]) => [...g.getImageData(x, y, 1, 1).data.slice(0, 3)]); })"
)


def ticks_by_axis(labels: list[dict[str, Any]]) -> list[tuple[np.ndarray, np.ndarray]]:
    """(values, centres in px) of the tick labels along x (the bottom row), then along y."""
    ticks = [b for b in labels if b["text"] not in TITLES]
    bottom = max(b["y0"] for b in ticks)
    out = []
    for along_x in (True, False):
        row = [b for b in ticks if (b["y0"] == bottom) == along_x]
        value = np.array([float(b["text"]) for b in row])
        centre = np.array([(b["x0"] + b["x1"] if along_x else b["y0"] + b["y1"]) / 2 for b in row])
        out.append((value, centre))
    return out


class PlotScale:
    """Metres <-> canvas CSS px, fitted to the tick labels (each is centred on its value)."""

    def __init__(self, labels: list[dict[str, Any]]) -> None:
        (vx, cx), (vy, cy) = ticks_by_axis(labels)
        self.sx, self.ox = np.polyfit(vx, cx, 1)
        self.sy, self.oy = np.polyfit(vy, cy, 1)

    def px(self, x: float, y: float) -> tuple[float, float]:
        return float(self.sx * x + self.ox), float(self.sy * y + self.oy)

    def metres(self, px: float, py: float) -> tuple[float, float]:
        return float((px - self.ox) / self.sx), float((py - self.oy) / self.sy)
