"""Sensor Logger's `location` entries -> geodetic fixes (core.geodetic), pushed or exported.

An entry's values hold `latitude`, `longitude` (degrees, WGS84) and `horizontalAccuracy` (m),
besides altitude, speed and bearing (unused); its time is in ns since the epoch, as every
sensor's. The accuracy becomes the fix's `sigma_m` as it is: Android's is the radius of 68 %
confidence (iOS's alike), 1.5 per-axis sigmas of a circular Gaussian, so a fix counts a little
less than it could, as phones' often optimistic accuracies between buildings warrant. An
entry that cannot be a fix (an accuracy missing, <= 0 as iOS says "invalid", or beyond 10 km;
a position or time that is not a number in range) is skipped and counted, never a reason to
refuse the push's samples.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

from ionet.api.wire.protocol import T_MAX
from ionet.core.geodetic import GeoFix

LOCATION = "location"
MAX_SIGMA_M = 1e4  # as a fix message allows


def _number(value: object) -> float | None:
    """A finite number (or its text), else None."""
    if isinstance(value, bool) or not isinstance(value, int | float | str):
        return None
    try:
        number = float(value)
    except ValueError:
        return None
    return number if math.isfinite(number) else None


def _seconds(ns: object) -> float | None:
    """An integer time in ns (or its text), as the sensors' entries have, in seconds within
    the samples' range; else None."""
    try:
        t = int(ns) / 1e9  # type: ignore[call-overload]
    except (TypeError, ValueError, OverflowError):
        return None
    return t if abs(t) <= T_MAX else None


def location_fix(time: object, values: Mapping[str, object]) -> GeoFix | None:
    """The fix of one entry (`time` in ns; `values` by name, in any case: an export's CSV
    header is read in lower case), or None to skip it."""
    by_name = {k.lower(): v for k, v in values.items()}
    t, sigma = _seconds(time), _number(by_name.get("horizontalaccuracy"))
    lat, lon = _number(by_name.get("latitude")), _number(by_name.get("longitude"))
    if t is None or lat is None or lon is None or sigma is None:
        return None
    if not (abs(lat) <= 90.0 and abs(lon) <= 180.0 and 0.0 < sigma <= MAX_SIGMA_M):
        return None
    return GeoFix(t, lat, lon, sigma)


@dataclass
class Located:
    """The fixes of a push's or an export's location entries, by time, and those skipped."""

    fixes: list[GeoFix] = field(default_factory=list)
    skipped: int = 0


def located(entries: Iterable[tuple[object, Mapping[str, object]]]) -> Located:
    """Fixes of (time, values) location entries."""
    out = Located()
    for time, values in entries:
        fix = location_fix(time, values)
        if fix is None:
            out.skipped += 1
        else:
            out.fixes.append(fix)
    out.fixes.sort(key=lambda f: f.t)
    return out
