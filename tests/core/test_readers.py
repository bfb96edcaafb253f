"""The readers' unit and sign conventions, proved on the real files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ionet.core.heading import yaw_rate
from ionet.core.labels import positions_at
from ionet.core.readers import find_recordings, load_recording
from ionet.core.recording import GRAVITY, Recording

# Row counts and paths from each dataset's SOURCE.md table.
OXIOD_ROWS = {
    "oxiod/handheld/data1/2": 23446,
    "oxiod/handheld/data1/3": 18850,
    "oxiod/handheld/data1/4": 21641,
    "oxiod/multi users/user2/4": 21781,
    "oxiod/multi users/user2/5": 31148,
    "oxiod/multi users/user2/6": 25564,
    "oxiod/pocket/data1/5": 19236,
    "oxiod/trolley/data1/7": 27379,
    "oxiod/trolley/data2/1": 15616,
    "oxiod/trolley/data2/2": 16837,
    "oxiod/trolley/data2/3": 16075,
    "oxiod/trolley/data2/4": 16313,
    "oxiod/trolley/data2/5": 21696,
}
RIDI_ROWS = {
    "ridi/dan_handheld1": 6451,
    "ridi/dan_handheld2": 6611,
    "ridi/dan_body1": 5558,
    "ridi/ma_body1": 6363,
    "ridi/hang_bag_speed1": 15691,
    "ridi/hang_bag_speed2": 14728,
}
ADVIO_PATH_M = {"advio/advio-01": 238, "advio/advio-09": 84, "advio/advio-21": 476}


@pytest.fixture(scope="module")
def recordings(data_root: Path) -> dict[str, Recording]:
    return {r.name: r for r in find_recordings(data_root)}


def still_rows(rec: Recording, seconds: float = 0.5) -> np.ndarray:
    """Rows of the calmest stretch: least gyro activity over `seconds`."""
    n = int(seconds * 100)
    energy = np.convolve(np.linalg.norm(rec.gyro, axis=1), np.ones(n), "valid")
    i = int(np.argmin(energy))
    return np.arange(i, i + n)


def test_finds_all_sequences(recordings: dict[str, Recording]) -> None:
    assert {n for n in recordings if n.startswith("oxiod")} == set(OXIOD_ROWS)
    assert {n for n in recordings if n.startswith("ridi")} == set(RIDI_ROWS)
    assert len([n for n in recordings if n.startswith("advio")]) == 18


def test_row_counts(recordings: dict[str, Recording]) -> None:
    for name, rows in {**OXIOD_ROWS, **RIDI_ROWS}.items():
        assert len(recordings[name].t) == rows, name


def test_uniform_clock_for_100hz_sets(recordings: dict[str, Recording]) -> None:
    for name in (*OXIOD_ROWS, *RIDI_ROWS):
        dt = np.diff(recordings[name].t)
        assert np.allclose(dt, 0.01, atol=1e-6), name


def test_gravity_points_up_with_g_magnitude_at_rest(recordings: dict[str, Recording]) -> None:
    for name, rec in recordings.items():
        rows = still_rows(rec)
        acc = rec.acc[rows].mean(axis=0)
        assert abs(np.linalg.norm(acc) - GRAVITY) < 0.5, name
        # Trolley phones lie face up: specific force +9.8 on +z (Android convention, not iOS).
        if rec.attachment == "trolley":
            assert acc[2] > 9.0, name


def test_advio_upright_rig_reads_plus_g_on_y(recordings: dict[str, Recording]) -> None:
    for name, rec in recordings.items():
        if name.startswith("advio"):
            assert rec.acc[:, 1].mean() > 8.0, name


def test_paths_match_source_tables(recordings: dict[str, Recording]) -> None:
    assert recordings["oxiod/handheld/data1/2"].path_length() == pytest.approx(176, rel=0.02)
    assert recordings["ridi/hang_bag_speed1"].path_length() == pytest.approx(153, rel=0.02)
    for name, path in ADVIO_PATH_M.items():
        assert recordings[name].path_length() == pytest.approx(path, rel=0.02), name


def test_vicon_jumps_flagged(recordings: dict[str, Recording]) -> None:
    # SOURCE.md counts 11 jump steps in handheld data1 seq 3 and none in seq 4.
    assert (~recordings["oxiod/handheld/data1/3"].gt.valid).sum() >= 11
    assert recordings["oxiod/handheld/data1/4"].gt.valid.all()


def turn_agreement(rec: Recording) -> float:
    """Correlation of 1 s gyro yaw change with 1 s travel-direction change while walking."""
    yaw = np.cumsum(yaw_rate(rec.acc, rec.gyro) * np.gradient(rec.t))
    times = np.arange(rec.t[0] + 1, rec.t[-1] - 1, 1.0)
    p, _ = positions_at(rec.gt, times)
    d = np.diff(p, axis=0)
    moving = np.linalg.norm(d, axis=1) > 0.5
    both = moving[1:] & moving[:-1]
    travel = np.diff(np.unwrap(np.arctan2(d[:, 1], d[:, 0])))[both]
    gyro = np.diff(np.interp(times, rec.t, yaw))[1:][both]
    return float(np.corrcoef(travel, gyro)[0, 1])


def test_gyro_yaw_rate_turns_with_ground_truth_heading(recordings: dict[str, Recording]) -> None:
    # Same sign convention in every reader: counter-clockwise positive about the up axis.
    for name, rec in recordings.items():
        if name == "advio/advio-07":  # an elevator ride: 9 m of travel, no turns to compare
            continue
        assert turn_agreement(rec) > 0.2, name


def test_ridi_gravity_added_back(recordings: dict[str, Recording]) -> None:
    rec = recordings["ridi/dan_body1"]
    assert np.linalg.norm(rec.acc, axis=1).mean() == pytest.approx(GRAVITY, abs=0.3)
    assert rec.meta["placement"] == "body"


def test_load_single_recording(data_root: Path) -> None:
    rec = load_recording(data_root / "advio" / "advio-15")
    assert rec.name == "advio/advio-15"
    assert rec.gt is not None and len(rec.gt.t) == 5206
