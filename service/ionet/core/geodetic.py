"""Geodetic fixes (WGS84 latitude, longitude) into the metric world frame of `core.filter`.

A session (or REST request) whose fixes are geodetic has for its world frame the local
east-north plane of its first geodetic fix, the anchor, at height 0: every fix becomes metres
east (x) and north (y) of it (pymap3d.geodetic2enu: on the ellipsoid, no flat-Earth
approximation). A session takes one kind of fix, the kind of its first: how an app's metric
frame lies on the Earth is unknown here, so the two kinds cannot share a frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import pymap3d

from ionet.core.filter import Fix

Kind = Literal["metric", "geodetic"]


@dataclass(frozen=True)
class GeoFix:
    """A position in degrees (WGS84) at device time t, with its 1-sigma radius (m);
    optionally a heading (rad CCW from east) and its sigma, as `Fix` has."""

    t: float
    lat: float
    lon: float
    sigma_m: float
    heading: float | None = None
    sigma_heading: float | None = None


class MixedFixes(ValueError):
    """A fix of the other kind than the session's first (metric or geodetic)."""


def _kind(fix: Fix | GeoFix) -> Kind:
    return "geodetic" if isinstance(fix, GeoFix) else "metric"


def _pair(kind: Kind) -> str:
    return "lat, lon" if kind == "geodetic" else "x, y"


@dataclass
class FixFrame:
    """The kind of a session's fixes (its first fix's) and, for geodetic ones, the anchor
    [lat, lon] (a list: the tracker's state is plain JSON)."""

    kind: Kind | None = None
    anchor: list[float] | None = None

    def metric(self, fix: Fix | GeoFix) -> Fix:
        """`fix` in the world frame: a geodetic fix east, north of the anchor (the first one
        sets it). Raises MixedFixes for a fix of the other kind than the first."""
        kind = _kind(fix)
        if self.kind is not None and kind != self.kind:
            raise MixedFixes(
                f"the fix at t={fix.t:g} s is {kind} ({_pair(kind)}) but the first was "
                f"{self.kind} ({_pair(self.kind)}): one kind of fix per session or request"
            )
        self.kind = kind
        if not isinstance(fix, GeoFix):
            return fix
        if self.anchor is None:
            self.anchor = [fix.lat, fix.lon]
        lat0, lon0 = self.anchor
        east, north, _ = pymap3d.geodetic2enu(fix.lat, fix.lon, 0.0, lat0, lon0, 0.0)
        return Fix(fix.t, float(east), float(north), fix.sigma_m, fix.heading, fix.sigma_heading)
