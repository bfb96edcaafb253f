"""Resampler: stream == batch bit for bit, a uniform per-segment grid, counted drops, accuracy."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ionet.core.readers.discover import find_recordings
from ionet.core.recording import GroundTruth, Recording
from ionet.core.resample import (
    MAX_GAP_S,
    MIN_RATE_HZ,
    Chunk,
    Resampler,
    grid_samples,
    resample,
    resample_recording,
    resample_recording_segments,
)

FAST = settings(max_examples=75, deadline=None)


def messy_stream(
    seed: int, n: int, rate: float, jitter: float, t_start: float, p_bad: float
) -> tuple[np.ndarray, np.ndarray]:
    """A device stream with jitter, gaps, duplicates, out-of-order and non-finite rows."""
    rng = np.random.default_rng(seed)
    dt = rng.uniform(1 - jitter, 1 + jitter, n) / rate
    gaps = rng.random(n) < p_bad / 4
    dt[gaps] += rng.uniform(0.5 * MAX_GAP_S, 3 * MAX_GAP_S, int(gaps.sum()))
    t = t_start + np.cumsum(dt)
    x = rng.normal(size=(n, 6))
    dup = np.flatnonzero(rng.random(n) < p_bad)
    t[dup[dup > 0]] = t[dup[dup > 0] - 1]
    back = np.flatnonzero(rng.random(n) < p_bad)
    t[back] -= rng.uniform(0, 0.1, len(back))
    x[rng.random((n, 6)) < p_bad / 10] = np.nan
    t[rng.random(n) < p_bad / 10] = np.inf
    return t, x


streams = st.builds(
    messy_stream,
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 600),
    # Phone rates, and rates sparse enough to run out of grid credit.
    rate=st.one_of(st.floats(50, 200), st.floats(3, 30)),
    jitter=st.floats(0, 0.4),
    t_start=st.sampled_from([0.0, 12345.678, 1.7e9]),
    p_bad=st.sampled_from([0.0, 0.02, 0.2]),
)


def push_in_chunks(r: Resampler, t: np.ndarray, x: np.ndarray, cuts: list[int]) -> list[Chunk]:
    bounds = [0, *sorted(c % (len(t) + 1) for c in cuts), len(t)]
    out: list[Chunk] = []
    for lo, hi in itertools.pairwise(bounds):
        out += r.push(t[lo:hi], x[lo:hi])
    return out


def by_segment(chunks: list[Chunk]) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    segs: dict[int, tuple[list[np.ndarray], list[np.ndarray]]] = {}
    for c in chunks:
        ts, xs = segs.setdefault(c.segment, ([], []))
        ts.append(c.t)
        xs.append(c.x)
    return {k: (np.concatenate(ts), np.concatenate(xs)) for k, (ts, xs) in segs.items()}


def counters(r: Resampler) -> tuple[int, ...]:
    return (
        r.accepted,
        r.dropped_duplicate,
        r.dropped_out_of_order,
        r.dropped_nonfinite,
        r.segments,
        r.gaps_sparse,
    )


def reference_starts(accepted: np.ndarray, rate: float) -> list[int]:
    """Segment starts by the documented rules, one sample and one grid point at a time."""
    per = math.ceil(rate / MIN_RATE_HZ)
    burst = max(math.floor(MAX_GAP_S * rate) + 1, per)
    credit, starts, t0, k = burst, [], 0.0, 0
    for i, ti in enumerate(accepted.tolist()):
        credit = min(credit + per, burst)
        if i > 0 and ti - accepted[i - 1] <= MAX_GAP_S:
            n = 0
            while t0 + (k + n) / rate <= ti:
                n += 1
            if n <= credit:
                credit, k = credit - n, k + n
                continue
        starts.append(i)
        t0, k, credit = ti, 1, credit - 1
    return starts


@FAST
@given(stream=streams, cuts=st.lists(st.integers(0, 10_000), max_size=40))
def test_stream_equals_batch_bit_for_bit(
    stream: tuple[np.ndarray, np.ndarray], cuts: list[int]
) -> None:
    t, x = stream
    batch = resample(t, x)
    r = Resampler()
    streamed = by_segment(push_in_chunks(r, t, x, cuts))
    assert [c.segment for c in batch] == sorted(streamed) == list(range(r.segments))
    for c in batch:
        st_t, st_x = streamed[c.segment]
        assert np.array_equal(c.t, st_t) and np.array_equal(c.x, st_x)
        assert np.isfinite(c.x).all()
    assert sum(counters(r)[:4]) == len(t)
    assert grid_samples(t, x) == sum(len(c.t) for c in batch)  # the cost, known beforehand
    one = Resampler()
    one.push(t, x)
    assert counters(one) == counters(r)
    assert one.state_dict() == r.state_dict()  # the grid credit included


@FAST
@given(stream=streams, cut=st.integers(0, 10_000), rest=st.lists(st.integers(0, 10_000)))
def test_state_round_trip_continues_identically(
    stream: tuple[np.ndarray, np.ndarray], cut: int, rest: list[int]
) -> None:
    t, x = stream
    cut %= len(t) + 1
    live = Resampler()
    head = live.push(t[:cut], x[:cut])
    resumed = Resampler.from_state(json.loads(json.dumps(live.state_dict())))
    assert resumed.state_dict() == live.state_dict()
    tail_live = push_in_chunks(live, t[cut:], x[cut:], rest)
    tail_resumed = push_in_chunks(resumed, t[cut:], x[cut:], rest)
    assert len(tail_live) == len(tail_resumed)
    for a, b in zip(tail_live, tail_resumed, strict=True):
        assert a.segment == b.segment
        assert np.array_equal(a.t, b.t) and np.array_equal(a.x, b.x)
    whole = by_segment(resample(t, x))
    got = by_segment(head + tail_resumed)
    assert whole.keys() == got.keys()
    assert all(np.array_equal(whole[k][1], got[k][1]) for k in whole)


@FAST
@given(stream=streams, rate=st.sampled_from([50.0, 100.0, 200.0]))
def test_grid_is_exactly_uniform_and_anchored_within_each_segment(
    stream: tuple[np.ndarray, np.ndarray], rate: float
) -> None:
    t, x = stream
    chunks = resample(t, x, rate_hz=rate)
    ok = t[np.isfinite(t) & np.isfinite(x).all(axis=1)]
    accepted = ok[ok > np.maximum.accumulate(np.concatenate([[-np.inf], ok[:-1]]))]
    breaks = [i for i in reference_starts(accepted, rate) if i > 0]
    segments = np.split(accepted, breaks) if len(accepted) else []
    assert len(chunks) == len(segments)
    for c, seg in zip(chunks, segments, strict=True):
        k = np.arange(len(c.t) + 1)
        grid = seg[0] + k / rate
        assert np.array_equal(c.t, grid[:-1])
        # The grid runs exactly up to the segment's last sample, not into the gap after it.
        assert c.t[-1] <= seg[-1] < grid[-1]


def test_gaps_start_new_segments_anchored_after_the_gap() -> None:
    t = np.concatenate([np.arange(0, 1.0, 0.01), 1.5 + np.arange(0, 1.0, 0.01), [3.0]])
    x = np.tile(t[:, None], (1, 6))
    r = Resampler()
    chunks = r.push(t, x)
    assert [c.segment for c in chunks] == [0, 1, 2] and r.segments == 3
    assert [c.t[0] for c in chunks] == [0.0, 1.5, 3.0]
    assert chunks[0].t[-1] <= 0.99 and chunks[1].t[-1] <= 2.49 and len(chunks[2].t) == 1
    # Within a segment the input is linear in t, so interpolation must reproduce t.
    for c in chunks:
        np.testing.assert_allclose(c.x[:, 0], c.t, atol=1e-12)


def test_a_gap_of_exactly_max_gap_is_bridged_and_one_just_over_is_not() -> None:
    assert len(resample(np.array([0.0, 0.25]), np.zeros((2, 6)), max_gap_s=0.25)) == 1
    assert len(resample(np.array([0.0, 0.2501]), np.zeros((2, 6)), max_gap_s=0.25)) == 2


def test_duplicates_out_of_order_and_nonfinite_rows_are_dropped_and_counted() -> None:
    t = np.array([0.0, 0.01, 0.01, 0.005, 0.02, np.nan, 0.03, 0.015, 0.04, 0.04])
    x = np.tile(t[:, None], (1, 6))
    x[6, 2] = np.inf
    x[[2, 9]] = 99.0  # values of dropped duplicates must not leak into the output
    r = Resampler()
    ((seg_t, seg_x),) = by_segment(push_in_chunks(r, t, x, [3, 7])).values()
    assert (r.accepted, r.dropped_duplicate, r.dropped_out_of_order, r.dropped_nonfinite) == (
        4,
        2,
        2,
        2,
    )
    np.testing.assert_allclose(seg_t, [0.0, 0.01, 0.02, 0.03, 0.04])
    np.testing.assert_allclose(seg_x[:, 0], seg_t, atol=1e-15)


def test_input_already_on_the_grid_passes_through_unchanged() -> None:
    t = 7.0 + np.arange(500) / 100.0
    x = np.random.default_rng(1).normal(size=(500, 6))
    (chunk,) = resample(t, x)
    assert np.array_equal(chunk.t, t) and np.array_equal(chunk.x, x)


@pytest.mark.parametrize(
    ("rate", "freq", "tol"), [(50.0, 2.0, 0.015), (200.0, 2.0, 1e-3), (200.0, 8.0, 0.015)]
)
def test_jittered_sinusoids_resample_to_the_true_signal(
    rate: float, freq: float, tol: float
) -> None:
    # Linear interpolation errs by at most h^2/8 * max|x''| = h^2/8 * (2 pi f)^2 per unit
    # amplitude; with 20% jitter, h <= 1.2/rate, and tol is that bound rounded up.
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(0.8, 1.2, int(30 * rate)) / rate)
    phase = rng.uniform(0, 2 * np.pi, 6)
    x = np.sin(2 * np.pi * freq * t[:, None] + phase)
    (chunk,) = resample(t, x)
    truth = np.sin(2 * np.pi * freq * chunk.t[:, None] + phase)
    h = np.diff(t).max()
    assert np.abs(chunk.x - truth).max() <= h**2 / 8 * (2 * np.pi * freq) ** 2 <= tol
    assert np.all(np.diff(chunk.t) == pytest.approx(0.01, abs=1e-9))


def test_resample_recording_keeps_ground_truth_and_refuses_gaps() -> None:
    t = np.cumsum(np.full(300, 0.0123))
    gt = GroundTruth(t=t[::10], xy=np.zeros((30, 2)))
    rec = Recording("r", t, np.ones((300, 3)), np.zeros((300, 3)), attachment="pocket", gt=gt)
    out = resample_recording(rec)
    assert out.gt is gt and out.attachment == "pocket" and out.name == "r"
    assert np.array_equal(out.t, t[0] + np.arange(len(out.t)) / 100.0)
    assert out.t[-1] <= t[-1] < out.t[-1] + 0.01
    np.testing.assert_allclose(out.acc, 1.0)

    rec.t[150:] += 1.0
    with pytest.raises(ValueError, match="2 segments"):
        resample_recording(rec)
    parts = resample_recording_segments(rec)
    assert [p.name for p in parts] == ["r#0", "r#1"] and all(p.gt is gt for p in parts)
    assert parts[1].t[0] == rec.t[150]


def test_invalid_arguments_are_refused() -> None:
    with pytest.raises(ValueError, match="rate_hz"):
        Resampler(rate_hz=0)
    with pytest.raises(ValueError, match="max_gap_s"):
        Resampler(max_gap_s=float("nan"))
    with pytest.raises(ValueError, match=r"\[3, 6\]"):
        Resampler().push(np.zeros(3), np.zeros((3, 5)))
    assert Resampler().push(np.zeros(0), np.zeros((0, 6))) == []


def grid_points(chunks: list[Chunk]) -> int:
    return sum(len(c.t) for c in chunks)


@FAST
@given(
    steps=st.lists(st.floats(0.001, MAX_GAP_S), min_size=1, max_size=400),
    cuts=st.lists(st.integers(0, 10_000), max_size=20),
)
def test_grid_points_per_sample_are_bounded_however_the_steps_are_spaced(
    steps: list[float], cuts: list[int]
) -> None:
    t = 100.0 + np.cumsum(steps)
    x = np.zeros((len(t), 6))
    r = Resampler()
    bound = r.burst + r.per_sample * len(t)
    bounds = [0, *sorted(c % (len(t) + 1) for c in cuts), len(t)]
    made = 0
    for lo, hi in itertools.pairwise(bounds):
        n = grid_points(r.push(t[lo:hi], x[lo:hi]))
        assert n <= r.burst + r.per_sample * (hi - lo)  # per push (a frame, a request)
        made += n
    assert made <= bound
    assert r.segments == len(reference_starts(t, 100.0))
    assert grid_points(resample(t, x)) == grid_samples(t, x) == made


def test_the_amplifying_frame_no_longer_amplifies() -> None:
    # 1000 samples 0.24 s apart: under the seconds rule alone, 24 grid points each.
    t = np.arange(1000) * 0.24
    r = Resampler()
    made = grid_points(r.push(t, np.zeros((1000, 6))))
    assert r.per_sample == 5 and r.burst == 26
    assert made <= 26 + 5 * 1000 < 24 * 999
    assert r.gaps_sparse > 700 and r.segments == r.gaps_sparse + 1


@pytest.mark.parametrize(("rate", "sparse"), [(20.0, False), (25.0, False), (19.0, True)])
def test_input_at_the_minimum_rate_is_always_bridged(rate: float, sparse: bool) -> None:
    t = np.arange(1200) / rate
    r = Resampler()
    chunks = r.push(t, np.zeros((1200, 6)))
    assert (r.gaps_sparse > 0) == sparse
    if not sparse:
        assert r.segments == 1 and chunks[0].t[-1] == pytest.approx(t[-1], abs=0.01)


def test_credit_is_capped_in_long_regular_runs() -> None:
    # 2 s at 100 Hz then two 0.2 s steps: the first is bridged from the capped credit, which
    # leaves too little for the second, however the samples are split.
    t = np.concatenate([np.arange(200) / 100.0, 1.99 + np.array([0.2, 0.4])])
    x = np.tile(t[:, None], (1, 6))
    batch = Resampler()
    whole = by_segment(batch.push(t, x))
    assert (batch.segments, batch.gaps_sparse) == (2, 1)
    assert reference_starts(t, 100.0) == [0, 201]
    one_by_one = Resampler()
    streamed = by_segment(push_in_chunks(one_by_one, t, x, list(range(len(t)))))
    assert whole.keys() == streamed.keys()
    assert all(np.array_equal(whole[k][1], streamed[k][1]) for k in whole)
    assert one_by_one.state_dict() == batch.state_dict()


def test_checkpoints_from_before_the_credit_load_with_full_credit() -> None:
    r = Resampler()
    r.push(np.arange(50) / 100.0, np.zeros((50, 6)))
    old = r.state_dict()
    for key in ("gaps_sparse", "min_rate_hz", "credit"):
        del old[key]
    resumed = Resampler.from_state(old)
    assert resumed.state_dict() == {**r.state_dict(), "credit": r.burst}
    assert grid_points(resumed.push(np.array([0.49 + MAX_GAP_S]), np.zeros((1, 6)))) == 25


def test_real_recordings_are_untouched_by_the_grid_credit(data_root: Path) -> None:
    """Every recording of every dataset, as `ionet evaluate` reads it: the same grid and
    segments with the credit rule as without it (a minimum rate too low ever to bind)."""
    datasets = sorted(p for p in data_root.iterdir() if p.is_dir())
    assert datasets
    for root in datasets:
        recordings = find_recordings(root)
        assert recordings, root
        for rec in recordings:
            ruled, free = Resampler(), Resampler(min_rate_hz=1e-9)
            a, b = ruled.push(rec.t, rec.imu), free.push(rec.t, rec.imu)
            assert ruled.gaps_sparse == 0 and ruled.segments == free.segments, rec.name
            assert [c.segment for c in a] == [c.segment for c in b], rec.name
            for p, q in zip(a, b, strict=True):
                assert np.array_equal(p.t, q.t) and np.array_equal(p.x, q.x), rec.name
