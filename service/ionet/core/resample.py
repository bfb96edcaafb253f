"""Resample jittery device-clock IMU samples onto a uniform grid, streamed or in one batch.

Rules (they make streaming bit-identical to batch however the samples are split into chunks):

* Samples are taken in arrival order. A row with a non-finite time or value is dropped; a row
  whose time is not strictly after the last accepted one is dropped as a duplicate (equal time)
  or as out of order (earlier time). Every drop is counted.
* A step between consecutive accepted samples longer than `max_gap_s` starts a new segment:
  no motion is invented across a gap, and callers restart windowing on a new segment id.
* A step that would create more grid points than the grid credit holds starts a new segment
  too (a *sparse gap*). Each accepted sample earns `per_sample` = ceil(rate_hz / min_rate_hz)
  grid points of credit, held up to `burst` = floor(max_gap_s * rate_hz) + 1 (the most grid
  points a step of max_gap_s can make); each grid point costs one, a segment's first point
  included. So no push of N samples creates more than `burst` + `per_sample` * N grid points,
  whatever their times: samples 0.24 s apart no longer make 24 grid points each. Input at
  min_rate_hz or faster is always bridged, a rested credit bridges any step the seconds rule
  does, and real recordings (dropouts up to max_gap_s now and then) never run short.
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

import bisect
import itertools
import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ionet.core.recording import Recording
from ionet.core.windows import RATE_HZ  # the grid the windows are cut from

# Bridging a gap by a straight line replaces real motion. Up to 0.25 s (a few lost packets, at
# most about half a ~1.8 Hz step) the error stays small against a 2 s window; beyond it a new
# segment, costing a window refill, is the better trade. It is 5x the 50 Hz sample period, so
# ordinary jitter never triggers it.
MAX_GAP_S = 0.25
CHANNELS = 6
# Slowest sustained input always bridged: each sample earns 100 / 20 = 5 grid points of
# credit. Phones deliver 50-200 Hz; 20 Hz leaves room for a device that batches or drops.
MIN_RATE_HZ = 20.0
# Runs of samples (and frames) shorter than this are walked in Python floats: numpy's per-call
# cost is larger.
_VECTOR_RUN = 32


@dataclass
class Chunk:
    """Grid samples of one segment: times t [M] and values x [M, channels]."""

    segment: int
    t: np.ndarray
    x: np.ndarray


class Resampler:
    """Incremental resampler; `push` returns the grid samples that each chunk completes.

    Counters: `accepted`, `dropped_duplicate`, `dropped_out_of_order`, `dropped_nonfinite`,
    `segments` (segments started; gaps = segments - 1), `gaps_sparse` (of those gaps, the ones
    started for lack of grid credit).
    """

    def __init__(
        self,
        rate_hz: float = RATE_HZ,
        max_gap_s: float = MAX_GAP_S,
        channels: int = CHANNELS,
        min_rate_hz: float = MIN_RATE_HZ,
    ) -> None:
        if not (np.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz must be positive, got {rate_hz}")
        if not (np.isfinite(max_gap_s) and max_gap_s > 0):
            raise ValueError(f"max_gap_s must be positive, got {max_gap_s}")
        if channels < 1:
            raise ValueError(f"channels must be at least 1, got {channels}")
        if not (np.isfinite(min_rate_hz) and 0 < min_rate_hz <= rate_hz):
            raise ValueError(f"min_rate_hz must be in (0, rate_hz], got {min_rate_hz}")
        self.rate_hz = float(rate_hz)
        self.max_gap_s = float(max_gap_s)
        self.channels = int(channels)
        self.min_rate_hz = float(min_rate_hz)
        self.per_sample = math.ceil(self.rate_hz / self.min_rate_hz)
        self.burst = max(math.floor(self.max_gap_s * self.rate_hz) + 1, self.per_sample)
        self.accepted = 0
        self.dropped_duplicate = 0
        self.dropped_out_of_order = 0
        self.dropped_nonfinite = 0
        self.segments = 0
        self.gaps_sparse = 0
        self._credit = self.burst  # grid points the next steps may still create
        # Current segment: grid anchor, next grid index to emit, last accepted sample.
        self._t0 = 0.0
        self._k_next = 0
        self._last_t: float | None = None
        self._last_x: np.ndarray = np.zeros(self.channels)

    @property
    def last_t(self) -> float | None:
        """Time of the last sample taken (None before the first or after `break_segment`)."""
        return self._last_t

    def break_segment(self) -> None:
        """The next sample starts a new segment, whatever its time."""
        self._last_t = None

    @property
    def segment(self) -> int:
        """Id of the current segment (-1 before the first accepted sample)."""
        return self.segments - 1

    def push(self, t: np.ndarray, x: np.ndarray) -> list[Chunk]:
        """Take samples t [N], x [N, channels]; return a Chunk per segment given new grid points."""
        t, x = self._accept(t, x)
        if len(t) == 0:
            return []
        starts, ends = self._plan(t)
        new_segment = set(starts)
        bounds = [0, *(i for i in starts if i > 0), len(t)]
        chunks: list[Chunk] = []
        for lo, hi in itertools.pairwise(bounds):
            if lo in new_segment:
                self.segments += 1
                self._t0, self._k_next = float(t[lo]), 0
                chunk = self._emit(None, t[lo:hi], x[lo:hi], ends[hi - 1])
            else:  # continues the open segment: its last sample brackets the first new points
                assert self._last_t is not None  # a segment is open
                last = (self._last_t, self._last_x)
                chunk = self._emit(last, t[lo:hi], x[lo:hi], ends[hi - 1])
            if chunk is not None:
                chunks.append(chunk)
            self._last_t, self._last_x = float(t[hi - 1]), x[hi - 1].copy()
        return chunks

    def _accept(self, t: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The rows to use, in order; the others counted as drops."""
        t = np.asarray(t, dtype=np.float64).reshape(-1)
        x = np.asarray(x, dtype=np.float64)
        if x.ndim != 2 or x.shape != (len(t), self.channels):
            raise ValueError(f"x must be [{len(t)}, {self.channels}], got {list(x.shape)}")
        # The usual frame: finite, in order and after the last sample (a few calls only).
        if (
            len(t)
            and math.isfinite(t[0])
            and math.isfinite(t[-1])  # with the order checked below: every t is finite
            and (self._last_t is None or t[0] > self._last_t)
            and (len(t) == 1 or bool((t[1:] > t[:-1]).all()))
            and bool(np.isfinite(x).all())
        ):
            self.accepted += len(t)
            return t, x
        finite = np.isfinite(t) & np.isfinite(x).all(axis=1)
        self.dropped_nonfinite += int(np.count_nonzero(~finite))
        t, x = t[finite], x[finite]
        # A row is accepted iff it is later than everything before it: dropped rows never raise
        # the running maximum, so the maximum of all earlier rows is the last accepted time.
        prev = np.maximum.accumulate(np.concatenate([[-np.inf], t[:-1]]))
        if self._last_t is not None:
            prev = np.maximum(prev, self._last_t)
        keep = t > prev
        self.dropped_duplicate += int(np.count_nonzero(t == prev))
        self.dropped_out_of_order += int(np.count_nonzero(t < prev))
        t, x = t[keep], x[keep]
        self.accepted += len(t)
        return t, x

    def _plan(self, t: np.ndarray) -> tuple[list[int], list[int]]:
        """Where segments start among accepted times t (increasing, after `_last_t`), and the
        grid count of each sample's segment up to it; spends and earns the credit, counts
        sparse gaps.

        Sample by sample: credit a = min(credit + per_sample, burst); a segment start costs 1,
        a step that creates n grid points costs n, and n > a makes it a segment start. A step
        short enough that n <= per_sample <= a cannot be a gap, so long runs of such steps
        are taken at once: credit_j = min(credit_{j-1} + per_sample, burst) - n_j composes to
        S_m + min(credit, min_j(burst - n_j - S_j)), S_j the running sum of per_sample - n_j.
        """
        per, burst, rate, max_gap = self.per_sample, self.burst, self.rate_hz, self.max_gap_s
        n_all = len(t)
        ends = [0] * n_all
        first = np.nan if self._last_t is None else self._last_t
        # A step may create more than `per` grid points (or opens a time gap, or has no
        # predecessor). A frame's few steps are cheaper in Python floats than in numpy calls;
        # both are the same IEEE arithmetic.
        if n_all < _VECTOR_RUN:
            tl = t.tolist()
            dt = [a - b for a, b in zip(tl, [first, *tl[:-1]], strict=True)]
            special = [not d * rate <= per - 0.5 or d > max_gap for d in dt]
        else:
            dt_arr = t - np.concatenate([[first], t[:-1]])
            special_arr = ~(dt_arr * rate <= per - 0.5) | (dt_arr > max_gap)
            tl, dt, special = t.tolist(), dt_arr.tolist(), special_arr.tolist()
        starts: list[int] = []
        t0, k, credit = self._t0, self._k_next, self._credit
        i = 0
        while i < n_all:
            if not special[i]:  # a run of short steps, all bridged
                j = i + 1
                while j < n_all and not special[j] and j - i < _VECTOR_RUN:
                    j += 1
                if j - i == _VECTOR_RUN:  # long: find its end and take it at once
                    nxt = np.flatnonzero(special_arr[j:])
                    j = j + int(nxt[0]) if len(nxt) else n_all
                    counts = _grid_counts(t0, t[i:j], rate)
                    steps = np.diff(counts, prepend=k)
                    s = np.cumsum(per - steps)
                    credit = int(s[-1] + min(credit, int((burst - steps - s).min())))
                    ends[i:j] = counts.tolist()
                    k = int(counts[-1])
                else:
                    for q in range(i, j):
                        kq = _grid_count(t0, tl[q], rate)
                        credit = min(credit + per, burst) - (kq - k)
                        ends[q] = k = kq
                i = j
                continue
            ti = tl[i]
            credit = min(credit + per, burst)
            gap = not dt[i] <= max_gap  # NaN (no predecessor) is a gap
            if not gap:
                ki = _grid_count(t0, ti, rate)
                if ki - k > credit:
                    gap = True
                    self.gaps_sparse += 1
                else:
                    credit -= ki - k
                    k = ki
            if gap:
                starts.append(i)
                t0, k = ti, 1
                credit -= 1
            ends[i] = k
            i += 1
        self._credit = credit
        return starts, ends

    def _emit(
        self, last: tuple[float, np.ndarray] | None, t: np.ndarray, x: np.ndarray, k_end: int
    ) -> Chunk | None:
        """Grid points `_k_next` .. k_end - 1 (those up to t[-1]), interpolated within the
        samples t, x, after the segment's `last` sample where it continues one."""
        k0 = self._k_next
        if k_end <= k0:
            return None
        self._k_next = k_end
        if len(t) < _VECTOR_RUN and k_end - k0 < _VECTOR_RUN:
            return self._emit_few(last, t, x, k0, k_end)
        if last is not None:
            t, x = np.concatenate([[last[0]], t]), np.vstack([last[1], x])
        g = self._t0 + np.arange(k0, k_end, dtype=np.int64).astype(np.float64) / self.rate_hz
        hi = np.searchsorted(t, g, side="left")  # first sample at or after each grid point
        lo = np.maximum(hi - 1, 0)
        exact = t[hi] == g
        span = np.where(exact, 1.0, t[hi] - t[lo])
        w = np.where(exact, 0.0, (g - t[lo]) / span)[:, None]
        out = x[lo] + w * (x[hi] - x[lo])
        out[exact] = x[hi[exact]]
        return Chunk(segment=self.segment, t=g, x=out)

    def _emit_few(
        self, last: tuple[float, np.ndarray] | None, t: np.ndarray, x: np.ndarray, k0: int, k1: int
    ) -> Chunk:
        """`_emit` of a frame, in Python floats: the same operations in the same order as the
        numpy path (so bit-identical to it), without the cost of a dozen numpy calls."""
        tl, xl = t.tolist(), x.tolist()
        if last is not None:
            tl, xl = [last[0], *tl], [last[1].tolist(), *xl]
        t0, rate = self._t0, self.rate_hz
        g = [t0 + k / rate for k in range(k0, k1)]
        rows: list[list[float]] = []
        hi = 0
        for gk in g:
            hi = bisect.bisect_left(tl, gk, hi)  # first sample at or after the grid point
            if tl[hi] == gk:
                rows.append(xl[hi])
                continue
            lo = max(hi - 1, 0)
            w = (gk - tl[lo]) / (tl[hi] - tl[lo])
            rows.append([a + w * (b - a) for a, b in zip(xl[lo], xl[hi], strict=True)])
        return Chunk(segment=self.segment, t=np.array(g), x=np.array(rows))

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
            "gaps_sparse": self.gaps_sparse,
            "min_rate_hz": self.min_rate_hz,
            "credit": self._credit,
            "t0": self._t0,
            "k_next": self._k_next,
            "last_t": self._last_t,
            "last_x": [float(v) for v in self._last_x],
        }

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> Resampler:
        # Checkpoints from before the grid credit: today's rule, starting with full credit.
        min_rate = state.get("min_rate_hz", MIN_RATE_HZ)
        r = cls(state["rate_hz"], state["max_gap_s"], state["channels"], min_rate)
        r.accepted = int(state["accepted"])
        r.dropped_duplicate = int(state["dropped_duplicate"])
        r.dropped_out_of_order = int(state["dropped_out_of_order"])
        r.dropped_nonfinite = int(state["dropped_nonfinite"])
        r.segments = int(state["segments"])
        r.gaps_sparse = int(state.get("gaps_sparse", 0))
        r._credit = int(state.get("credit", r.burst))
        r._t0 = float(state["t0"])
        r._k_next = int(state["k_next"])
        r._last_t = None if state["last_t"] is None else float(state["last_t"])
        r._last_x = np.array(state["last_x"], dtype=np.float64).reshape(r.channels)
        return r


def _grid_count(t0: float, t: float, rate_hz: float) -> int:
    """How many grid points t0 + k / rate_hz (k >= 0) are at or before t (t >= t0)."""
    n = math.floor((t - t0) * rate_hz) + 1  # an estimate; the grid formula itself decides
    if t0 + n / rate_hz <= t:
        n += 1
    elif t0 + (n - 1) / rate_hz > t:
        n -= 1
    return n


def _grid_counts(t0: float, t: np.ndarray, rate_hz: float) -> np.ndarray:
    """`_grid_count` of every t (int64), in the same float arithmetic."""
    n = np.floor((t - t0) * rate_hz).astype(np.int64) + 1
    n += t0 + n / rate_hz <= t
    n -= t0 + (n - 1) / rate_hz > t
    return n


def grid_samples(
    t: np.ndarray, x: np.ndarray, rate_hz: float = RATE_HZ, max_gap_s: float = MAX_GAP_S
) -> int:
    """How many grid samples `resample(t, x)` makes, without making them: what a request
    costs, known before any window is cut (at most `burst` + `per_sample` * len(t))."""
    x = np.asarray(x, dtype=np.float64)
    r = Resampler(rate_hz, max_gap_s, x.shape[1] if x.ndim == 2 else CHANNELS)
    t, _ = r._accept(t, x)
    if len(t) == 0:
        return 0
    starts, ends = r._plan(t)
    last = [i - 1 for i in starts[1:]] + [len(t) - 1]  # each segment's last sample
    return sum(ends[i] for i in last)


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
