"""Heading drift elimination: corrects a drifting straight walk, leaves others alone, streams."""

from __future__ import annotations

import math
from dataclasses import asdict

import numpy as np

from ionet.core.drift import DriftEliminator, DriftParams
from ionet.core.integrate import running_sum


def corridor_walk(bias_per_stride: float, legs: int = 6, stride_m: float = 0.13) -> tuple:
    """Straight 20 s legs along a square grid, turning 90 deg between them, with a gyro
    bias and gait sway on every stride: (dl, dpsi, true heading)."""
    rng = np.random.default_rng(0)
    true_dpsi = []
    for leg in range(legs):
        true_dpsi += [0.0] * 200
        if leg < legs - 1:
            true_dpsi += [math.pi / 2 / 10] * 10  # a 1 s turn
    true_dpsi = np.array(true_dpsi)
    sway = 0.02 * np.sin(np.arange(len(true_dpsi)) * 2 * math.pi / 10)
    dpsi = (
        true_dpsi
        + np.diff(sway, prepend=0.0)
        + bias_per_stride
        + rng.normal(0, 1e-3, len(true_dpsi))
    )
    dl = np.full(len(dpsi), stride_m)
    return dl, dpsi, np.cumsum(true_dpsi)


def final_heading_error(dl, dpsi, truth, active=True) -> float:
    d = DriftEliminator()
    out = d.step(dl, dpsi, np.full(len(dl), active))
    return abs(float(np.cumsum(out)[-1] - truth[-1]))


def test_drift_along_corridors_is_taken_out() -> None:
    dl, dpsi, truth = corridor_walk(bias_per_stride=0.001)  # 0.01 rad/s, 10 deg over 17 s
    raw = abs(float(np.cumsum(dpsi)[-1] - truth[-1]))
    assert raw > math.radians(40)
    assert final_heading_error(dl, dpsi, truth) < 0.25 * raw


def test_inactive_strides_pass_unchanged() -> None:
    dl, dpsi, _ = corridor_walk(0.001)
    out = DriftEliminator().step(dl, dpsi, np.zeros(len(dl), bool))
    assert np.array_equal(out, dpsi)


def test_straight_walks_off_the_grid_are_left_alone() -> None:
    # First leg anchors the grid; the second runs at 45 deg to it, outside the capture band.
    dpsi = np.concatenate([np.zeros(200), np.full(10, math.pi / 4 / 10), np.zeros(300)])
    dl = np.full(len(dpsi), 0.13)
    d = DriftEliminator()
    out = d.step(dl, dpsi, np.ones(len(dl), bool))
    # Once the 3 s span has left the turn, nothing is corrected any more.
    assert np.array_equal(out[240:], dpsi[240:])
    assert d.anchor is not None
    assert abs(float(np.sum(out[200:] - dpsi[200:]))) < math.radians(1)


def test_standing_still_is_not_a_straight_walk() -> None:
    dpsi = np.full(500, 0.001)
    out = DriftEliminator().step(np.zeros(500), dpsi, np.ones(500, bool))
    assert np.array_equal(out, dpsi)


def test_chunked_stream_is_bit_identical_and_state_round_trips() -> None:
    dl, dpsi, _ = corridor_walk(0.0015)
    active = np.ones(len(dl), bool)
    batch = DriftEliminator(DriftParams(gain=0.1)).step(dl, dpsi, active)
    d = DriftEliminator(DriftParams(gain=0.1))
    parts, lo = [], 0
    rng = np.random.default_rng(3)
    while lo < len(dl):
        hi = min(len(dl), lo + int(rng.integers(1, 40)))
        parts.append(d.step(dl[lo:hi], dpsi[lo:hi], active[lo:hi]))
        d = DriftEliminator.from_state(d.state_dict())  # as a resumed session would
        lo = hi
        assert d.state_dict() == asdict(d)  # every field, however the dict is built
    stream = np.concatenate(parts)
    assert np.array_equal(stream, batch)
    assert d.corrections > 0
    assert np.array_equal(running_sum(0.0, stream), running_sum(0.0, batch))
