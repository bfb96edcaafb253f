"""The motion detector: still at rest in any attitude, moving at the first step, thresholds
that no real walking stride crosses."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ionet.core.labels import positions_at
from ionet.core.motion import MotionDetector
from ionet.core.readers import find_recordings
from ionet.core.recording import GRAVITY
from ionet.core.resample import resample_recording_segments
from ionet.core.split import select
from ionet.core.synthetic import synthesize


def rest(n: int, up: tuple[float, float, float], seed: int = 0, noise: float = 0.02) -> np.ndarray:
    rng = np.random.default_rng(seed)
    u = np.asarray(up) / np.linalg.norm(up)
    acc = GRAVITY * u + rng.normal(scale=noise, size=(n, 3))
    gyro = 0.01 + rng.normal(scale=3e-3, size=(n, 3))
    return np.hstack([acc, gyro])


def strides(x: np.ndarray, det: MotionDetector, stride: int = 10) -> list[bool]:
    span = det.params.span
    det.restart()
    return [
        det.update(x[max(e + 1 - span, 0) : e + 1], stride) for e in range(stride, len(x), stride)
    ]


def test_a_phone_at_rest_is_still_from_its_first_stride_in_any_attitude() -> None:
    for up in ((0, 0, 1), (0, 1, 0), (0.3, 0.5, 0.8), (0, 0, -1)):
        moving = strides(rest(3000, up), MotionDetector())
        assert not any(moving), up


def test_a_walk_moves_and_a_stop_is_seen_within_half_a_second() -> None:
    walk = synthesize("handheld", duration_s=20.0, seed=1)
    x = np.vstack([walk.imu, rest(1000, tuple(walk.imu[-50:, :3].mean(axis=0)))])
    moving = strides(x, MotionDetector())
    assert walk.gt is not None
    ends = np.arange(10, len(walk.t), 10)
    speed = np.hypot(*np.gradient(positions_at(walk.gt, walk.t[ends])[0], 0.1, axis=0).T)
    assert all(m for m, v in zip(moving, speed, strict=False) if v > 0.3)  # every walking one
    stop = len(ends)  # strides of the rest appended after the walk
    assert not any(moving[stop + 5 :])  # still from at most 0.5 s after the stop
    det = MotionDetector()
    strides(x[-500:], det)
    assert det.still and det.update(walk.imu[400:430], 10) is True  # the first loud stride ends it


def test_a_smooth_turn_is_not_rest() -> None:
    x = rest(500, (0, 0, 1))
    x[:, 5] = 0.3  # a trolley turning at 17 deg/s: no shaking, but a real rotation
    assert all(strides(x, MotionDetector()))


def test_a_tremor_between_the_thresholds_neither_ends_nor_starts_a_rest() -> None:
    det = MotionDetector()
    strides(rest(300, (0, 0, 1)), det)
    assert det.still
    shaky = rest(300, (0, 0, 1), seed=2)
    shaky[:, 3:6] += np.random.default_rng(3).normal(scale=0.036, size=(300, 3))  # ~0.06 rad/s
    assert not any(det.update(shaky[e - 30 : e], 10) for e in range(30, 300, 10))
    assert all(strides(shaky, MotionDetector(quiet=0)))  # too loud to start one


def test_state_round_trip() -> None:
    det = MotionDetector()
    strides(rest(100, (0, 0, 1)), det)
    assert MotionDetector.from_state(json.loads(json.dumps(det.state_dict()))) == det


def test_no_real_walking_stride_is_taken_as_still(data_root: Path) -> None:
    """Over the train and val recordings (the thresholds were chosen there), no stride moving
    over 0.3 m/s by the ground truth is held still or taken back by a stop; a share of the
    standing ones are."""
    held_moving = held_still = n_still = n_back = 0
    recs = find_recordings(data_root)
    for rec in select(recs, "train") + select(recs, "val"):
        for seg in resample_recording_segments(rec):
            assert seg.gt is not None
            det = MotionDetector()
            det.restart()
            ends = np.arange(10, len(seg.t), 10)
            moving = np.ones(len(ends), dtype=bool)
            for k, e in enumerate(ends):
                moving[k] = det.update(seg.imu[max(e - 99, 0) : e + 1], 10)
                back = det.settled // 10  # the whole strides a stop takes back
                moving[k - back : k] = False
                n_back += back
            p0, ok0 = positions_at(seg.gt, seg.t[np.maximum(ends - 50, 0)])
            p1, ok1 = positions_at(seg.gt, seg.t[ends])
            speed = np.linalg.norm(p1 - p0, axis=1) / 0.5
            ok = ok0 & ok1 & (ends >= 50)
            held_moving += int(np.sum(ok & (speed > 0.3) & ~moving))
            n_still += int(np.sum(ok & (speed < 0.05)))
            held_still += int(np.sum(ok & (speed < 0.05) & ~moving))
    assert held_moving == 0
    assert n_still and held_still > 0.1 * n_still and n_back > 50


def test_a_stop_takes_back_the_strides_its_tests_found_quiet() -> None:
    walk = synthesize("handheld", duration_s=20.0, seed=1)
    # A rest quiet but not hushed (acc spread ~0.07 m/s^2): seen after two quiet strides.
    x = np.vstack([walk.imu, rest(1000, tuple(walk.imu[-50:, :3].mean(axis=0)), noise=0.04)])
    det = MotionDetector()
    det.restart()
    for e in range(10, len(x), 10):
        moving = det.update(x[max(e - 99, 0) : e + 1], 10)
        if e > len(walk.imu) and not moving:  # the walk itself pauses too: its rest first
            break
    assert e > len(walk.imu) and 10 <= det.settled <= 10 * det.params.max_settle(10)
    first = e - 9 - det.settled  # the first sample taken back
    assert len(walk.imu) <= first <= len(walk.imu) + 2  # the rest's start, give or take
    assert det.update(x[e - 89 : e + 11], 10) is False and det.settled == 0  # once per stop
