"""Geodetic fixes: WGS84 degrees -> metres east, north of the first one (core.geodetic)."""

from __future__ import annotations

import json
import math

import pymap3d
import pytest

from ionet.core.filter import Fix
from ionet.core.geodetic import FixFrame, GeoFix, MixedFixes
from ionet.core.registry import ModelRegistry
from ionet.core.synthetic import synthesize
from ionet.core.tracker import Tracker, classes_of, run_jobs, track

LAT0, LON0 = 51.7520, -1.2577  # Oxford, where OxIOD was recorded
A, E2 = 6378137.0, 6.69437999014e-3  # WGS84: semi-major axis (m), first eccentricity squared


def _radii(lat: float) -> tuple[float, float]:
    """The ellipsoid's meridian and prime-vertical radii of curvature at `lat` (m)."""
    w = 1.0 - E2 * math.sin(math.radians(lat)) ** 2
    return A * (1.0 - E2) / w**1.5, A / math.sqrt(w)


def test_the_first_fix_is_the_origin_and_others_lie_where_pymap3d_puts_them() -> None:
    frame = FixFrame()
    first = frame.metric(GeoFix(1.0, LAT0, LON0, 3.0, heading=0.5, sigma_heading=0.1))
    assert (first.x, first.y, first.sigma_m, first.heading, first.sigma_heading) == (
        0.0,
        0.0,
        3.0,
        0.5,
        0.1,
    )
    assert frame.anchor == [LAT0, LON0] and frame.kind == "geodetic"
    lat, lon = 51.7611, -1.2402  # about 1 km north, 1.2 km east
    east, north, _ = pymap3d.geodetic2enu(lat, lon, 0.0, LAT0, LON0, 0.0)
    fix = frame.metric(GeoFix(2.0, lat, lon, 5.0))
    assert (fix.t, fix.x, fix.y, fix.sigma_m) == (2.0, float(east), float(north), 5.0)
    assert 1100 < fix.x < 1300 and 950 < fix.y < 1050
    assert frame.anchor == [LAT0, LON0]  # the first fix's, whatever comes later


def test_a_fix_100_m_north_or_east_is_100_m_along_that_axis() -> None:
    """Independent of pymap3d: 100 m along the meridian (or the parallel) is 100 / M degrees
    of latitude (100 / (N cos lat) of longitude), M and N the ellipsoid's radii there."""
    m, n = _radii(LAT0)
    frame = FixFrame()
    frame.metric(GeoFix(0.0, LAT0, LON0, 3.0))
    north = frame.metric(GeoFix(1.0, LAT0 + math.degrees(100.0 / m), LON0, 3.0))
    assert abs(north.y - 100.0) < 1e-3 and abs(north.x) < 1e-9
    east_lon = LON0 + math.degrees(100.0 / (n * math.cos(math.radians(LAT0))))
    east = frame.metric(GeoFix(2.0, LAT0, east_lon, 3.0))
    assert abs(east.x - 100.0) < 1e-3 and abs(east.y) < 0.01  # the parallel curves north


@pytest.mark.parametrize("first", ["metric", "geodetic"])
def test_one_kind_of_fix_per_session(first: str) -> None:
    metric, geodetic = Fix(1.0, 2.0, 3.0, 4.0), GeoFix(1.0, LAT0, LON0, 4.0)
    frame = FixFrame()
    frame.metric(metric if first == "metric" else geodetic)
    with pytest.raises(MixedFixes, match=f"the first was {first}"):
        frame.metric(geodetic if first == "metric" else metric)
    assert frame.kind == first


@pytest.fixture(scope="module")
def registry() -> ModelRegistry:
    return ModelRegistry.load()


def test_geodetic_fixes_give_the_poses_of_their_metric_twins(registry: ModelRegistry) -> None:
    walk = synthesize("handheld", duration_s=20.0, seed=4)
    geo = [GeoFix(2.0, LAT0, LON0, 3.0), GeoFix(12.0, 51.75205, -1.25765, 3.0)]
    east, north, _ = pymap3d.geodetic2enu(51.75205, -1.25765, 0.0, LAT0, LON0, 0.0)
    metric = [Fix(2.0, 0.0, 0.0, 3.0), Fix(12.0, float(east), float(north), 3.0)]
    got = track(registry, walk.t, walk.imu, fixes=geo)
    want = track(registry, walk.t, walk.imu, fixes=metric)
    assert got.poses == want.poses and got.counters["fixes_used"] == 2
    assert got.anchor == (LAT0, LON0) and want.anchor is None
    assert {p.frame for p in got.poses if p.t >= 2.0} == {"world"}


def test_the_anchor_and_the_kind_resume(registry: ModelRegistry) -> None:
    walk = synthesize("handheld", duration_s=6.0, seed=5)
    tracker = Tracker(registry)
    tracker.add_fix(GeoFix(1.0, LAT0, LON0, 3.0))
    jobs = tracker.push(walk.t[:300], walk.imu[:300])
    tracker.complete(jobs, run_jobs(registry, jobs), classes_of(registry, jobs))
    resumed = Tracker.from_state(json.loads(json.dumps(tracker.state_dict())), registry)
    assert resumed.anchor == (LAT0, LON0)
    with pytest.raises(MixedFixes):
        resumed.add_fix(Fix(4.0, 1.0, 1.0, 3.0))
    resumed.add_fix(GeoFix(4.0, LAT0, LON0, 3.0))
    assert resumed._fixes == [Fix(4.0, 0.0, 0.0, 3.0)]  # east, north of the anchor kept


def test_states_from_before_geodetic_fixes_took_metric_ones(registry: ModelRegistry) -> None:
    tracker = Tracker(registry)
    tracker.add_fix(Fix(1.0, 2.0, 3.0, 4.0))
    state = tracker.state_dict()
    del state["fix_frame"]
    with pytest.raises(MixedFixes):
        Tracker.from_state(state, registry).add_fix(GeoFix(2.0, LAT0, LON0, 3.0))
    del state["fixes"][:]
    Tracker.from_state(state, registry).add_fix(GeoFix(2.0, LAT0, LON0, 3.0))  # none yet
