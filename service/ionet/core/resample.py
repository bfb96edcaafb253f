"""Resample jittery device-clock IMU samples onto a uniform grid, streamed or in one batch.

Rules (they make streaming bit-identical to batch however the samples are split into chunks):

* Samples are taken in arrival order. A row with a non-finite time or value is dropped; a row
  whose time is not strictly after the last accepted one is dropped as a duplicate (equal time)
  or as out of order (earlier time). Every drop is counted.
* A step between consecutive accepted samples longer than `max_gap_s` starts a new segment:
  no motion is invented across a gap, and callers restart windowing on a new segment id.
* Each segment has its own grid g_k = t0 + k / rate_hz, from an integer k and the segment's
  first sample t0, so no float error accumulates along the grid. Grid points are emitted up to
  the latest accepted sample. A grid point that coincides with a sample takes that sample;
  any other takes the linear interpolation between the samples just before and just after it.
  Both rules look only at samples up to the grid point's right neighbour, which is why the
  result cannot depend on where a chunk boundary fell.

No anti-alias filter is applied to faster (e.g. 200 Hz) input, deliberately: phone IMUs
already low-pass in hardware at a bandwidth tied to their output rate, gait carries almost no
energy above 20 Hz (well below the 50 Hz Nyquist of the grid), and the linear interpolation
itself averages neighbours. A causal IIR filter (sosfilt) would add a group delay and a phase
response that only 200 Hz devices see, so the model would meet differently shaped signals by
device rate; and it is ill-defined on jittery, non-uniform input without a second uniform grid.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ionet.core.recording import Recording

RATE_HZ = 100.0
# Bridging a gap by a straight line replaces real motion. Up to 0.25 s (a few lost packets, at
# most about half a ~1.8 Hz step) the error stays small against a 2 s window; beyond it a new
# segment, costing a window refill, is the better trade. It is 5x the 50 Hz sample period, so
# ordinary jitter never triggers it.
MAX_GAP_S = 0.25
CHANNELS = 6


@dataclass
class Chunk:
    """Grid samples of one segment: times t [M] and values x [M, channels]."""

    segment: int
    t: np.ndarray
    x: np.ndarray


class Resampler:
    """Incremental resampler; `push` returns the grid samples that each chunk completes.

    Counters: `accepted`, `dropped_duplicate`, `dropped_out_of_order`, `dropped_nonfinite`,
    `segments` (segments started; gaps = segments - 1).
    """

    def __init__(
        self, rate_hz: float = RATE_HZ, max_gap_s: float = MAX_GAP_S, channels: int = CHANNELS
    ) -> None:
        if not (np.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz must be positive, got {rate_hz}")
        if not (np.isfinite(max_gap_s) and max_gap_s > 0):
            raise ValueError(f"max_gap_s must be positive, got {max_gap_s}")
        if channels < 1:
            raise ValueError(f"channels must be at least 1, got {channels}")
        self.rate_hz = float(rate_hz)
        self.max_gap_s = float(max_gap_s)
        self.channels = int(channels)
        self.accepted = 0
        self.dropped_duplicate = 0
        self.dropped_out_of_order = 0
        self.dropped_nonfinite = 0
        self.segments = 0
        # Current segment: grid anchor, next grid index to emit, last accepted sample.
        self._t0 = 0.0
        self._k_next = 0
        self._last_t: float | None = None
        self._last_x: np.ndarray = np.zeros(self.channels)

    @property
    def segment(self) -> int:
        """Id of the current segment (-1 before the first accepted sample)."""
        return self.segments - 1

    def push(self, t: np.ndarray, x: np.ndarray) -> list[Chunk]:
        """Take samples t [N], x [N, channels]; return a Chunk per segment given new grid points."""
        t = np.asarray(t, dtype=np.float64).reshape(-1)
        x = np.asarray(x, dtype=np.float64)
        if x.ndim != 2 or x.shape != (len(t), self.channels):
            raise ValueError(f"x must be [{len(t)}, {self.channels}], got {list(x.shape)}")
        finite = np.isfinite(t) & np.isfinite(x).all(axis=1)
        self.dropped_nonfinite += int(np.count_nonzero(~finite))
        t, x = t[finite], x[finite]
        if len(t) == 0:
            return []
        # A row is accepted iff it is later than everything before it: dropped rows never raise
        # the running maximum, so the maximum of all earlier rows is the last accepted time.
        prev = np.maximum.accumulate(np.concatenate([[-np.inf], t[:-1]]))
        if self._last_t is not None:
            prev = np.maximum(prev, self._last_t)
        keep = t > prev
        self.dropped_duplicate += int(np.count_nonzero(t == prev))
        self.dropped_out_of_order += int(np.count_nonzero(t < prev))
        t, x = t[keep], x[keep]
        if len(t) == 0:
            return []
        self.accepted += len(t)

        # Split the accepted rows where a gap opens (including a gap after the previous chunk).
        before = np.concatenate([[np.nan if self._last_t is None else self._last_t], t[:-1]])
        starts = np.flatnonzero(~(t - before <= self.max_gap_s))
        new_segment = set(starts.tolist())
        bounds = [0, *starts[starts > 0].tolist(), len(t)]
        chunks: list[Chunk] = []
        for lo, hi in itertools.pairwise(bounds):
            if lo in new_segment:
                self.segments += 1
                self._t0, self._k_next = float(t[lo]), 0
                ts, xs = t[lo:hi], x[lo:hi]
            else:  # continues the open segment: its last sample brackets the first new points
                ts = np.concatenate([[self._last_t], t[lo:hi]])
                xs = np.vstack([self._last_x, x[lo:hi]])
            chunk = self._emit(ts, xs)
            if chunk is not None:
                chunks.append(chunk)
            self._last_t, self._last_x = float(ts[-1]), xs[-1].copy()
        return chunks

    def _emit(self, ts: np.ndarray, xs: np.ndarray) -> Chunk | None:
        """Grid points from `_k_next` up to ts[-1], interpolated within ts (increasing)."""
        # Estimate how many grid points ts[-1] reaches, one spare for rounding; the exact grid
        # formula, not the estimate, decides which are emitted.
        first = self._t0 + self._k_next / self.rate_hz
        n = max(int(np.floor((ts[-1] - first) * self.rate_hz)) + 2, 0)
        k = np.arange(self._k_next, self._k_next + n, dtype=np.int64)
        g = self._t0 + k.astype(np.float64) / self.rate_hz
        g = g[g <= ts[-1]]
        if len(g) == 0:
            return None
        self._k_next += len(g)
        hi = np.searchsorted(ts, g, side="left")  # first sample at or after each grid point
        lo = np.maximum(hi - 1, 0)
        exact = ts[hi] == g
        span = np.where(exact, 1.0, ts[hi] - ts[lo])
        w = np.where(exact, 0.0, (g - ts[lo]) / span)[:, None]
        out = xs[lo] + w * (xs[hi] - xs[lo])
        out[exact] = xs[hi[exact]]
        return Chunk(segment=self.segment, t=g, x=out)

    def state_dict(self) -> dict[str, Any]:
        """Plain JSON-able state; `from_state` of it continues bit-identically."""
        return {
            "rate_hz": self.rate_hz,
            "max_gap_s": self.max_gap_s,
            "channels": self.channels,
            "accepted": self.accepted,
            "dropped_duplicate": self.dropped_duplicate,
            "dropped_out_of_order": self.dropped_out_of_order,
            "dropped_nonfinite": self.dropped_nonfinite,
            "segments": self.segments,
            "t0": self._t0,
            "k_next": self._k_next,
            "last_t": self._last_t,
            "last_x": [float(v) for v in self._last_x],
        }

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> Resampler:
        r = cls(state["rate_hz"], state["max_gap_s"], state["channels"])
        r.accepted = int(state["accepted"])
        r.dropped_duplicate = int(state["dropped_duplicate"])
        r.dropped_out_of_order = int(state["dropped_out_of_order"])
        r.dropped_nonfinite = int(state["dropped_nonfinite"])
        r.segments = int(state["segments"])
        r._t0 = float(state["t0"])
        r._k_next = int(state["k_next"])
        r._last_t = None if state["last_t"] is None else float(state["last_t"])
        r._last_x = np.array(state["last_x"], dtype=np.float64).reshape(r.channels)
        return r


def resample(
    t: np.ndarray, x: np.ndarray, rate_hz: float = RATE_HZ, max_gap_s: float = MAX_GAP_S
) -> list[Chunk]:
    """Batch form of `Resampler`: one Chunk per segment, identical to any streamed split."""
    x = np.asarray(x, dtype=np.float64)
    channels = x.shape[1] if x.ndim == 2 else CHANNELS
    return Resampler(rate_hz, max_gap_s, channels).push(t, x)


def resample_recording_segments(
    rec: Recording, rate_hz: float = RATE_HZ, max_gap_s: float = MAX_GAP_S
) -> list[Recording]:
    """One grid Recording per segment; each keeps `rec.gt` as is (it carries its own times)."""
    chunks = resample(rec.t, rec.imu, rate_hz, max_gap_s)
    many = len(chunks) > 1
    return [
        replace(
            rec,
            name=f"{rec.name}#{c.segment}" if many else rec.name,
            t=c.t,
            acc=c.x[:, :3],
            gyro=c.x[:, 3:],
            meta=dict(rec.meta),
        )
        for c in chunks
    ]


def resample_recording(
    rec: Recording, rate_hz: float = RATE_HZ, max_gap_s: float = MAX_GAP_S
) -> Recording:
    """`rec` on the uniform grid; raises ValueError if it has gaps (use the `_segments` form)."""
    segments = resample_recording_segments(rec, rate_hz, max_gap_s)
    if len(segments) != 1:
        raise ValueError(
            f"{rec.name}: {len(segments)} segments after resampling (gaps over {max_gap_s} s "
            "or no usable samples); use resample_recording_segments"
        )
    return segments[0]
