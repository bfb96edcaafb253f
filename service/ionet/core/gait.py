"""After a rest, the model sees the walk's own gait where its window still holds the rest.

A window is 2 s: for that long after a phone sets off again, most of what the model sees is
the rest, and its length lags the walker's (in cross-validation a walk lost about 0.2 m at
each set-off, more than the stop itself cost). A walker who stops and goes on in the same hold
walks on in about the gait of before, so while the window still reaches back into the rest,
the rows before the set-off are the walk's last rows before the stop (the motion detector's
quiet strides left out). Only where the phone is held as before: a rest whose attitude (the
specific force's direction) is more than `MAX_TILT_DEG` from the walk's is a phone put down or
put away, and its set-off is left as it is.

Advanced window by window in stream order, so any chunking of the samples gives the same
windows as one batch; its state is the gait's rows and a count.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ionet.core.packed import pack, unpack

MIN_GAIT = 100  # grid samples of walk before a stop, at least, to stand for the gait (1 s)
WALK_ATTITUDE = 100  # grid samples of the walk's end whose mean gives its attitude
REST_ATTITUDE = 30  # grid samples of rest before the set-off whose mean gives the rest's
MAX_TILT_DEG = 15.0


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    c = float(a @ b) / max(float(np.linalg.norm(a) * np.linalg.norm(b)), 1e-12)
    return math.degrees(math.acos(min(max(c, -1.0), 1.0)))


@dataclass
class GaitSplice:
    window: int
    stride: int
    gait: np.ndarray | None = None  # the walk's rows before the current or last rest
    resumed: int = 0  # rows walked since the set-off while the gait is spliced in (0: not)

    def restart(self) -> None:
        """A new segment: the walk before a gap is not this one's."""
        self.gait, self.resumed = None, 0

    def stopped(self, win: np.ndarray, own: int, settled: int) -> None:
        """A stop was just seen in window `win` [window, 6], whose last `own` rows are its
        segment's; its last stride and the detector's `settled` samples before it were quiet."""
        win = self._spliced(win)
        end = self.window - settled - self.stride
        start = self.window - min(own, self.window)
        self.gait = win[start:end].copy() if end - start >= MIN_GAIT else None
        self.resumed = 0

    def set_off(self, win: np.ndarray) -> None:
        """The first moving stride after a rest, window `win`: splice the gait in from here
        where the phone is held as it was on the walk."""
        if self.gait is None:
            return
        rest = win[self.window - self.stride - REST_ATTITUDE : self.window - self.stride, :3]
        walk = self.gait[-WALK_ATTITUDE:, :3]
        if _angle_deg(rest.mean(axis=0), walk.mean(axis=0)) <= MAX_TILT_DEG:
            self.resumed = self.stride
        else:
            self.gait = None

    def apply(self, win: np.ndarray) -> np.ndarray:
        """The window the model sees for a moving stride after `set_off`; `win` itself once
        the rest has left the window."""
        out = self._spliced(win)
        if self.resumed:
            self.resumed += self.stride
            if self.resumed >= self.window:
                self.gait, self.resumed = None, 0
        return out

    def _spliced(self, win: np.ndarray) -> np.ndarray:
        if not self.resumed or self.gait is None:
            return win
        need = self.window - self.resumed
        gait = self.gait[-need:]
        if len(gait) < need:  # a short walk before the stop: padded as a segment's start is
            gait = np.vstack([np.repeat(gait[:1], need - len(gait), axis=0), gait])
        return np.vstack([gait, win[-self.resumed :]])

    def state_dict(self) -> dict[str, Any]:
        gait = None if self.gait is None else pack(self.gait)
        return {"gait": gait, "resumed": self.resumed}

    def load(self, state: dict[str, Any]) -> None:
        self.gait = None if state["gait"] is None else unpack(state["gait"], 6)
        self.resumed = int(state["resumed"])
