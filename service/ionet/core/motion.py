"""Is the phone moving? A stationary detector on every window, with hysteresis.

The zero-velocity detectors of foot-mounted inertial navigation (Skog et al., "Zero-velocity
detection: an algorithm evaluation", IEEE TBME 2010) test the recent samples' acceleration
moving variance and angular-rate energy against thresholds; this one does the same on the last
`span` grid samples of each window (0.3 s):

* the root of the summed per-axis variances of the specific force (steps, handling),
* the same of the angular rate (tremor, swinging),
* the magnitude of the mean angular rate (a smooth turn is not rest; phone gyro biases stay
  well under it).

A phone becomes still after `enter` consecutive quiet strides (all three under their quiet
thresholds; one alone holds a few walking strides: docs/motion.md), or at once when its last
`hush_span` samples are hushed (half the tolerance over half the span), and moving again at
the first loud stride (acceleration or rotation over the higher loud thresholds in those
last samples, or turning). The gap between quiet and loud is the hysteresis: a hand's tremor
or a pause at a door neither flickers the state nor ends a rest, and the first step ends it
within a stride. The thresholds sit under every walking stride of the train and val
recordings of OxIOD, ADVIO and RIDI (0 of 41,000 strides moving faster than 0.3 m/s by the
ground truth were held still; docs/motion.md).

While still the tracker holds the position and the heading (no length, no turn), keeps the
attachment from before the stop, and takes the gyro's bias from those strides (core.bias).
When a stop is seen, the samples before it that were quiet all along (the longest tail of the
last `lookback` samples that passes the quiet test) were still too: the tracker takes
back what the strides over them walked, a share of the stride the stop began in included.
The state is a few numbers, advanced window by window in stream order, so any chunking of the
samples gives the same states as one batch.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class MotionParams:
    span: int = 30  # grid samples each test looks back (0.3 s)
    enter: int = 2  # consecutive quiet strides before the phone is still
    acc_quiet: float = 0.10  # m/s^2, root of the summed per-axis variances
    gyro_quiet: float = 0.05  # rad/s, the same for the gyro
    acc_loud: float = 0.15  # m/s^2: over it a still phone is moving again
    gyro_loud: float = 0.08  # rad/s
    max_rate: float = 0.10  # rad/s, |mean angular rate|: above it the phone turns
    hush_span: int = 15  # grid samples of the hushed and loud tests
    acc_hush: float = 0.05  # m/s^2: under it (and gyro_hush) still at once
    gyro_hush: float = 0.03  # rad/s
    lookback: int = 100  # grid samples a stop searches back for the start of its quiet

    def max_settle(self, stride: int) -> int:
        """The most whole strides a stop can take back (see MotionDetector.settled)."""
        return (self.lookback - stride) // stride

    def quiet(self, recent: np.ndarray) -> bool:
        """The quiet test: grid samples [n, 6] with little shaking, no tremor and no turn."""
        return self.quiet_at(*quietness(recent))

    def quiet_at(self, acc: float, gyro: float, rate: float) -> bool:
        """The quiet test of a `quietness`."""
        return acc < self.acc_quiet and gyro < self.gyro_quiet and rate < self.max_rate


def quiet_tail(recent: np.ndarray, p: MotionParams) -> int:
    """How many of the last samples of `recent` [n, 6] were quiet all along: the longest tail
    that passes the quiet test (a walking sample in it raises its spread well over the
    threshold), at least `hush_span`."""
    x = recent[::-1].astype(np.float64)
    k = np.arange(1, len(x) + 1)[:, None]
    mean = np.cumsum(x, axis=0) / k
    var = np.maximum(np.cumsum(x * x, axis=0) / k - mean * mean, 0.0)
    acc = np.sqrt(var[:, :3].sum(axis=1))
    gyro = np.sqrt(var[:, 3:6].sum(axis=1))
    rate = np.sqrt((mean[:, 3:6] ** 2).sum(axis=1))
    ok = (acc < p.acc_quiet) & (gyro < p.gyro_quiet) & (rate < p.max_rate)
    passing = np.flatnonzero(ok[p.hush_span - 1 :])
    return p.hush_span + int(passing[-1]) if len(passing) else min(p.hush_span, len(x))


def quietness(recent: np.ndarray) -> tuple[float, float, float]:
    """(acc spread m/s^2, gyro spread rad/s, |mean rate| rad/s) of grid samples [n, 6]."""
    return _spreads(*_moments(recent), len(recent))


def _moments(x: np.ndarray) -> tuple[list[float], list[float]]:
    """Per channel, the sum of the samples x [n, 6] and of their squares."""
    return x.sum(axis=0).tolist(), np.einsum("ij,ij->j", x, x).tolist()


def _spreads(s: list[float], q: list[float], n: int) -> tuple[float, float, float]:
    """`quietness` from n samples' moments, in Python floats: a stride's tests are a few
    dozen operations, cheaper so than as numpy calls on six numbers."""
    mean = [a / n for a in s]
    var = [max(b / n - a * a, 0.0) for a, b in zip(mean, q, strict=True)]
    rate = mean[3] * mean[3] + mean[4] * mean[4] + mean[5] * mean[5]
    return math.sqrt(var[0] + var[1] + var[2]), math.sqrt(var[3] + var[4] + var[5]), math.sqrt(rate)


@dataclass
class MotionDetector:
    params: MotionParams = field(default_factory=MotionParams)
    still: bool = False
    quiet: int = 0  # consecutive quiet strides while moving (see restart)
    run: int = 0  # strides since the phone became still (0 while moving)
    still_strides: int = 0  # strides held still so far
    settled: int = 0  # grid samples before this stride that a stop just seen takes back

    def restart(self) -> None:
        """A new segment (a stream's start, a gap): no state to keep, so its first quiet stride
        is enough; a phone put down before the stream starts is still from its first pose."""
        self.still, self.quiet, self.run = False, self.params.enter - 1, 0

    def update(self, recent: np.ndarray, stride: int) -> bool:
        """Whether the phone moves in the stride whose window ends with `recent`: its last
        `lookback` grid samples, or as many as its segment has (at least a stride's), `stride`
        of them new. Where this stride ends a walk, `settled` says how many samples before it
        were quiet all along (`quiet_tail`): they were still too, and the tracker takes back
        what their strides walked (the detector needs up to two strides to be sure)."""
        p = self.params
        self.settled = 0
        tested = recent[-p.span :]
        # The loud and hushed tests look at the last samples only, so the walk before a stop
        # does not end the rest the hushed test began.
        last = tested[-p.hush_span :]
        s_last, q_last = _moments(last)
        h_acc, h_gyro, h_rate = _spreads(s_last, q_last, len(last))
        if self.still:
            if h_acc > p.acc_loud or h_gyro > p.gyro_loud or h_rate > p.max_rate:
                self.still, self.quiet = False, 0
        else:
            hushed = h_acc < p.acc_hush and h_gyro < p.gyro_hush and h_rate < p.max_rate
            # The quiet test over the whole span, from the last samples' moments and the rest's.
            s_first, q_first = _moments(tested[: len(tested) - len(last)])
            whole = _spreads(
                [a + b for a, b in zip(s_first, s_last, strict=True)],
                [a + b for a, b in zip(q_first, q_last, strict=True)],
                len(tested),
            )
            self.quiet = self.quiet + 1 if p.quiet_at(*whole) else 0
            self.still = hushed or self.quiet >= p.enter
            if self.still:
                self.settled = max(quiet_tail(recent[-p.lookback :], p) - stride, 0)
        self.run = self.run + 1 if self.still else 0
        self.still_strides += self.still
        return not self.still

    def state_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> MotionDetector:
        # "calm": the quiet samples' count of states saved before `quiet_tail` found them.
        kept = {k: v for k, v in state.items() if k != "calm"}
        return cls(**{**kept, "params": MotionParams(**state["params"])})
